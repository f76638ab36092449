"""The learned observers of other families (issue 30): gru, transformer, memory — the protocol (shape,
normalisation, causality), learning from fed-back walks, the memory observer's formula against a hand
computation, files, the cache key by family, and the names."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dpp.builtin_problems import builtin_problem
from dpp.errors import InvalidProblemError, ObserverFileError, TrainingError
from dpp.game.names import UnknownMethodError
from dpp.game.observers import LEARNED_OBSERVERS, build_observer, observer_identity, pretraining_recipe
from dpp.grid import GridMap
from dpp.problem import Problem
from dpp.trajectory import Trajectory
from observers.base import GoalObserver
from observers.bayes import BayesObserverConfig, pretrain_bayes
from observers.cache import observer_cache_key, observer_configs, pretrained_observer
from observers.cost_based import AMObserver
from observers.families import FAMILIES, family_of, load_observer, pretrain_family
from observers.lstm import LSTMObserver, LSTMObserverConfig
from observers.memory import MemoryObserver, MemoryObserverConfig, _windowed_mean, pretrain_memory
from observers.pretrain import DataConfig, TrainConfig, generate_pretraining_data
from observers.transformer import TransformerObserver, TransformerObserverConfig
from planners import am_path, honest_path

pytestmark = pytest.mark.usefixtures("one_torch_thread")

TINY_DATA = DataConfig(n_honest=4, n_noisy=4, n_varied=6, seed=5)
TINY_TRAIN = TrainConfig(epochs=3, lr_schedule="constant", patience=0, seed=5)
CONFIGS = {
    "gru": LSTMObserverConfig(hidden=12, head_hidden=8, cell="gru", seed=1),
    "transformer": TransformerObserverConfig(d_model=16, heads=2, ff=16, head_hidden=8, seed=1),
    "memory": MemoryObserverConfig(seed=1),
    "bayes": BayesObserverConfig(seed=1),
}


@pytest.fixture(scope="module")
def problem() -> Problem:
    return builtin_problem("standard-49")


@pytest.fixture(scope="module")
def data(problem):
    return generate_pretraining_data(problem, TINY_DATA)


@pytest.fixture(scope="module")
def trained(problem, data):
    """One tiny pretrained observer per family (seconds in all)."""
    out = {}
    for family, config in CONFIGS.items():
        if family == "memory":
            out[family] = pretrain_memory(problem, config, data=data)[0]
        elif family == "bayes":
            out[family] = pretrain_bayes(problem, config, data=data)[0]
        else:
            from observers.pretrain import pretrain

            out[family] = pretrain(problem, config, train_config=TINY_TRAIN, data=data)[0]
    return out


def _spliced(problem) -> tuple[Trajectory, Trajectory, int]:
    """Two walks with the same first k + 1 cells and different futures."""
    other = honest_path(problem, goal=0)
    k = 5
    turn = honest_path(problem, goal=4, start=tuple(other.cells[k]))
    spliced = Trajectory.from_cells(np.concatenate([other.cells[:k], turn.cells]))
    assert not np.array_equal(spliced.cells[k + 1 : k + 4], other.cells[k + 1 : k + 4])
    return spliced, other, k


# -- the protocol ---------------------------------------------------------------------------------
@pytest.mark.parametrize("family", list(CONFIGS))
def test_posterior_shape_normalisation_and_causality(trained, problem, family):
    obs = trained[family]
    assert isinstance(obs, GoalObserver)
    assert obs.name == family and family_of(obs) == family
    traj = am_path(problem)
    post = obs.posterior(traj)
    assert post.shape == (len(traj) + 1, problem.n_goals)
    assert np.all(np.isfinite(post)) and post.min() >= 0
    np.testing.assert_allclose(post.sum(axis=1), 1.0, atol=1e-9)
    # row i is the belief after the prefix of i moves
    for k in (0, 1, 7, len(traj) // 2, len(traj)):
        np.testing.assert_allclose(obs.predict(traj.prefix(k)), post[k], atol=1e-6)
    # another future leaves the past alone, and does change the belief later on
    spliced, other, k = _spliced(problem)
    a, b = obs.posterior(spliced), obs.posterior(other)
    np.testing.assert_allclose(a[: k + 1], b[: k + 1], atol=1e-6)
    assert np.abs(a[k + 5] - b[k + 5]).max() > 1e-4
    # batched (padded) posteriors are the single ones
    for single, batched in zip([obs.posterior(t) for t in (traj, other, spliced)], obs.posteriors([traj, other, spliced])):
        np.testing.assert_allclose(batched, single, atol=1e-6)


def test_the_transformer_mask_is_causal_inside_the_network(problem):
    """Perturbing the features of rows after i leaves the logits of rows 0..i unchanged (the mask, not
    the features, makes it causal)."""
    import torch

    obs = TransformerObserver(problem, CONFIGS["transformer"])
    step, goal = obs.features(am_path(problem))
    s, g = torch.from_numpy(step)[None], torch.from_numpy(goal)[None]
    base = obs.net(s, g)[0].detach()
    i = step.shape[0] // 2
    s2, g2 = s.clone(), g.clone()
    s2[0, i + 1 :] += torch.randn_like(s2[0, i + 1 :])
    g2[0, i + 1 :] += 1.0
    moved = obs.net(s2, g2)[0].detach()
    torch.testing.assert_close(moved[: i + 1], base[: i + 1], atol=1e-5, rtol=0)
    assert (moved[i + 1 :] - base[i + 1 :]).abs().max() > 1e-3


@pytest.mark.parametrize("family", list(CONFIGS))
def test_update_moves_predictions_toward_the_true_goal(trained, problem, family):
    obs = trained[family].clone()
    if family not in ("memory", "bayes"):
        obs = obs.with_config(update_lr=5e-3, rehearsal_ratio=0.0)
    elif family == "bayes":  # two numbers refitted to 56 routes: each walk fed back counts as 4 of them
        obs = obs.with_config(feedback_weight=4.0)
    g = 2
    walk = am_path(problem.with_true_goal(g))  # deceptive: early on it looks like another goal's walk
    before = obs.posterior(walk)[:, g].mean()
    n0 = obs.n_updates
    for _ in range(5):
        loss = obs.update(walk, g)
        assert math.isfinite(loss)
    after = obs.posterior(walk)[:, g].mean()
    assert obs.n_updates == n0 + 5
    assert after > before + 0.05, (before, after)
    # the pretrained one is untouched (clone)
    assert trained[family].posterior(walk)[:, g].mean() == pytest.approx(before)


# -- the memory observer ---------------------------------------------------------------------------
def test_windowed_mean_against_a_loop():
    rng = np.random.default_rng(0)
    d = rng.random((9, 3))
    for w in (0, 1, 2, 4, 9, 20):
        want = np.array([[d[max(0, i - w + 1) if w else 0 : i + 1, r].mean() for r in range(3)] for i in range(9)])
        np.testing.assert_allclose(_windowed_mean(d, w), want, atol=1e-12)


def test_memory_formula_by_hand():
    """A 7 x 5 open map, one remembered route along row 0 to goal 0: a walk along row 2 lies 2 cells
    from it at every step, so every match is exp(-2 / h) and the posterior is AM's times (N_g + κ)^γ."""
    grid = GridMap.from_string("\n".join(["......."] * 5))
    p = Problem(grid, (0, 2), ((6, 0), (6, 4)), 0)
    cfg = MemoryObserverConfig(bandwidth=0.5, window=3, pseudo_count=2.0, memory_weight=1.5)
    obs = MemoryObserver(p, cfg)
    obs.remember([Trajectory.from_cells([(x, 0) for x in range(7)])], [0], weight=3.0)
    walk = Trajectory.from_cells([(x, 2) for x in range(5)])
    n0 = 3.0 * math.exp(-2 / 0.5)
    np.testing.assert_allclose(obs.soft_counts(walk), np.tile([n0, 0.0], (5, 1)), rtol=1e-6)
    prior = AMObserver(p).posterior(walk)
    want = prior * np.array([(n0 + 2.0) ** 1.5, 2.0 ** 1.5])
    np.testing.assert_allclose(obs.posterior(walk), want / want.sum(axis=1, keepdims=True), rtol=1e-6)
    # the whole route itself: distance 0 at every step, m = 1
    on = Trajectory.from_cells([(x, 0) for x in range(4)])
    np.testing.assert_allclose(obs.soft_counts(on)[:, 0], 3.0, rtol=1e-6)


def test_memory_recognises_a_route_it_has_seen_and_falls_back_to_the_prior(problem):
    g = 1
    route = am_path(problem.with_true_goal(g))  # deceptive: AM's observer does not name g along it
    cfg = MemoryObserverConfig(bandwidth=0.5, window=6, pseudo_count=1.0, memory_weight=1.0)
    prior = AMObserver(problem).posterior(route)
    mid = len(route) // 2
    assert prior[mid].argmax() != g
    # a memory of routes far away: the walk is unseen, the posterior is the prior
    far = MemoryObserver(problem, cfg)
    elsewhere = []
    for k in range(problem.n_goals):  # the last stretch of each honest walk that stays 8 cells from the route
        cells = honest_path(problem.with_true_goal(k)).cells
        far_off = np.hypot(*(cells[:, None, :] - route.cells[None, :, :]).transpose(2, 0, 1)).min(axis=1) > 8
        start = len(cells) - int(np.argmin(far_off[::-1])) if not far_off.all() else 0
        if len(cells) - start >= 3:
            elsewhere.append(Trajectory.from_cells(cells[start:]))
    assert elsewhere, "needs a remembered route far from the walk"
    far.remember(elsewhere, [0] * len(elsewhere))
    np.testing.assert_allclose(far.posterior(route), prior, atol=1e-6)
    # having seen this very route to g (as fed back after walks), it names g where AM's observer does not
    seen = far.clone()
    for _ in range(20):
        seen.update(route, g)
    post = seen.posterior(route)
    assert post[mid, g] > 0.9 and post[mid].argmax() == g
    assert (post[1:, g] > prior[1:, g]).all()
    assert seen.n_routes == far.n_routes + 20 and far.n_routes == len(elsewhere)


def test_memory_pretraining_fits_on_the_heldout_split(trained, problem, data):
    obs = trained["memory"]
    report = obs.info["pretrain"]
    assert obs.n_routes == len(data[0]) and report["n_heldout"] == len(data[1])
    best = min(report["grid"], key=lambda r: r["heldout_loss"])
    assert {k: getattr(obs.config, k) for k in report["fitted"]} == report["fitted"] == {
        k: best[k] for k in report["fitted"]}
    # the loss it minimised is the walks' mean per-prefix NLL: recompute it at the fitted parameters
    per = [-np.log(obs.posterior(t)[:, int(lab)]).mean() for t, lab in zip(data[1].trajectories, data[1].labels)]
    assert float(np.mean(per)) == pytest.approx(report["heldout_loss"], rel=1e-6)


def test_memory_settings_and_bad_input(trained, problem):
    obs = trained["memory"]
    assert obs.with_config(rehearsal_ratio=4.0).config == obs.config  # nothing to rehearse: ignored
    assert obs.with_config(feedback_weight=5.0).config.feedback_weight == 5.0
    with pytest.raises(TrainingError, match="no gradient steps"):
        obs.with_config(update_lr=1e-2)
    with pytest.raises(TrainingError, match="window"):
        MemoryObserverConfig(window=-1)
    with pytest.raises(InvalidProblemError, match=r"\[0, 4\]"):
        obs.clone().update(honest_path(problem), 7)
    with pytest.raises(InvalidProblemError, match="continuous problem .*lstm, gru or transformer"):
        MemoryObserver(builtin_problem("drl-13-c"))  # it remembers cells: grid problems only
    with pytest.raises(TrainingError, match="divisible"):
        TransformerObserverConfig(d_model=30, heads=4)
    with pytest.raises(TrainingError, match="cell"):
        LSTMObserverConfig(cell="rnn")


# -- files, cache, names ------------------------------------------------------------------------------
@pytest.mark.parametrize("family", list(CONFIGS))
def test_save_load_round_trip(trained, problem, family, tmp_path):
    obs = trained[family].clone()
    walk = am_path(problem)
    obs.update(walk, 3)
    path = tmp_path / f"{family}.pt"
    obs.save(path)
    back = load_observer(path, problem)
    assert type(back) is type(obs) and back.name == family and back.n_updates == obs.n_updates
    assert back.weights_sha256() == obs.weights_sha256()
    assert back.pretraining_data_sha256() == obs.pretraining_data_sha256() is not None
    np.testing.assert_allclose(back.posterior(walk), obs.posterior(walk), atol=1e-12)
    # both go on learning alike
    obs.update(walk, 3)
    back.update(walk, 3)
    np.testing.assert_allclose(back.posterior(walk), obs.posterior(walk), atol=1e-6)
    with pytest.raises(ObserverFileError, match="not a 'lstm' one"):
        load_observer(path, problem, family="lstm")
    with pytest.raises(ObserverFileError, match="goals"):
        load_observer(path, Problem(problem.grid, problem.start, problem.goals[::-1], 0))
    if family == "transformer":
        with pytest.raises(ObserverFileError, match="transformer"):
            LSTMObserver.load(path, problem)


def test_cache_key_differs_by_family_and_the_lstm_record_is_unchanged(problem):
    keys = {f: observer_cache_key(problem, *observer_configs(0, False, f), 0) for f in FAMILIES}
    assert len(set(keys.values())) == len(FAMILIES)
    quick = {f: observer_cache_key(problem, *observer_configs(0, True, f), 0) for f in FAMILIES}
    assert not set(quick.values()) & set(keys.values())
    # an LSTM's configuration records no cell, so its key is the one from before the families
    assert "cell" not in LSTMObserverConfig().to_dict()
    assert LSTMObserverConfig(cell="gru").to_dict()["cell"] == "gru"
    # the families of one seed share the pretraining data
    assert len({repr(observer_configs(3, False, f)[1]) for f in FAMILIES}) == 1
    with pytest.raises(TrainingError, match="family"):
        observer_configs(0, False, "tcn")


def test_pretrained_memory_is_cached_by_family(problem, tmp_path):
    obs, key = pretrained_observer(problem, 0, quick=True, family="memory", cache_dir=tmp_path)
    assert isinstance(obs, MemoryObserver) and (tmp_path / "observers" / f"{key}.pt").is_file()
    again, key2 = pretrained_observer(problem, 0, quick=True, family="memory", cache_dir=tmp_path)
    assert key2 == key and again.weights_sha256() == obs.weights_sha256()
    assert observer_identity(again)["observer_weights_sha256"] == obs.weights_sha256()


def test_names_build_every_family(problem, tmp_path):
    assert {pretraining_recipe(n)["family"] for n in LEARNED_OBSERVERS} == set(FAMILIES)
    assert pretraining_recipe("gru-quick") == {"family": "gru", "quick": True}
    with pytest.raises(UnknownMethodError, match="not a learned observer"):
        pretraining_recipe("am")
    built = build_observer("memory-quick", problem, 0, cache_dir=tmp_path, checked=True)
    assert isinstance(built.observer, MemoryObserver) and built.cache_key
    # the memory observer passes the rational-observer check even on the quick recipe's data
    assert built.check_report["passed"], built.check_report["checks"]
    fixed = build_observer("memory-quick", problem, 0, cache_dir=tmp_path, fixed=True).observer
    walk = am_path(problem)
    before = fixed.posterior(walk)
    fixed.update(walk, 0)
    np.testing.assert_array_equal(fixed.posterior(walk), before)


def test_pretrain_family_dispatches_by_configuration(problem):
    # the network families go through observers.pretrain, the memory through pretrain_memory
    mem, rep = pretrain_family(problem, MemoryObserverConfig(), TINY_DATA)
    assert isinstance(mem, MemoryObserver) and rep.table().splitlines()[0].split() == ["observed", "learned", "cost-based"]
    net, rep = pretrain_family(problem, TransformerObserverConfig(d_model=8, heads=2, ff=8, head_hidden=4), TINY_DATA,
                               TrainConfig(epochs=1))
    assert isinstance(net, TransformerObserver) and rep.epochs_run == 1


def test_the_command_line_trains_and_checks_a_family(tmp_path, capsys):
    import json

    from dpp.cli import main

    out = tmp_path / "memory.pt"
    assert main(["observer", "train", "--problem", "standard-49", "--observer", "memory", "--trajectories", "12",
                 "--out", str(out), "--quiet", "--json"]) == 0
    trained = json.loads(capsys.readouterr().out)
    assert trained["family"] == "memory" and set(trained["fitted"]) == {"bandwidth", "window", "pseudo_count",
                                                                        "memory_weight"}
    assert main(["observer", "check", "--observer", str(out), "--problem", "standard-49", "--json"]) in (0, 1)
    report = json.loads(capsys.readouterr().out)
    assert report["observer"] == "memory" and report["observer_weights_sha256"] == trained["observer_weights_sha256"]
    assert main(["observer", "check", "--observer", "memory-quick", "--problem", "standard-49", "--cache-dir",
                 str(tmp_path / "cache"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["passed"]
    assert main(["observer", "train", "--problem", "standard-49", "--observer", "memory", "--epochs", "3",
                 "--out", str(out)]) == 2
    assert "no --epochs" in capsys.readouterr().err
