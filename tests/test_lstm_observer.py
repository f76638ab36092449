"""The learned LSTM observer: features, causality, pretraining, online updates, persistence."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from dpp.errors import InvalidProblemError, InvalidTrajectoryError, ObserverFileError, TrainingError
from dpp.grid import GridMap
from dpp.problem import Problem
from dpp.builtin_problems import builtin_problem
from dpp.trajectory import Trajectory
from observers.base import GoalObserver
from observers.lstm import FILE_FORMAT, LSTMObserver, LSTMObserverConfig, trajectory_features
from observers.lstm_net import batch_nll
from observers.pretrain import (
    DataConfig,
    TrainConfig,
    accuracy_at_fractions,
    generate_pretraining_data,
    heldout_from_info,
    pretrain,
)
from planners import am_path, honest_path

TINY = LSTMObserverConfig(hidden=32, head_hidden=16)
TINY_DATA = DataConfig(n_honest=10, n_noisy=10, n_varied=30, seed=3)
TINY_TRAIN = TrainConfig(epochs=25, lr=5e-3, patience=5, seed=3, threads=1)


pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def problem() -> Problem:
    return builtin_problem("standard-49")


@pytest.fixture(scope="module")
def data(problem):
    return generate_pretraining_data(problem, TINY_DATA)


@pytest.fixture(scope="module")
def trained(problem, data):
    """A tiny observer pretrained once for the whole module (a few seconds)."""
    return pretrain(problem, TINY, train_config=TINY_TRAIN, data=data)


def _small_problem() -> Problem:
    grid = GridMap.from_string("\n".join(["......", "..TT..", "......", "......"]))
    return Problem(grid, (0, 3), ((5, 0), (0, 0), (5, 3)), 0)


# -- features and the forward pass --------------------------------------------------------------
def test_features_match_a_hand_computation():
    p = _small_problem()  # 6 x 4 map: S = max(6, 4) - 1 = 5
    traj = Trajectory.from_cells([(0, 3), (1, 2), (2, 2)])  # NE (action 2), then E (action 3)
    feats = ("cell", "move", "offsets", "distance", "progress")
    step, goal = trajectory_features(p, traj, feats)
    assert step.shape == (3, 2 + 8 + 6 + 3 + 3) and goal.shape == (3, 3, 5)
    # normalised cell of row 1: x = 1 -> 2 * 1/5 - 1, y = 2 -> 2 * 2/3 - 1
    np.testing.assert_allclose(step[1, :2], [2 / 5 - 1, 4 / 3 - 1], rtol=1e-6)
    # moves: row 0 is the zero move, row 1 NE, row 2 E
    np.testing.assert_array_equal(step[:, 2:10], np.array([[0] * 8, [0, 0, 1, 0, 0, 0, 0, 0], [0, 0, 0, 1, 0, 0, 0, 0]]))
    # offsets of row 2 (cell (2, 2)) to goals (5,0), (0,0), (5,3), divided by 5
    np.testing.assert_allclose(step[2, 10:16], np.array([3, -2, -2, -2, 3, 1]) / 5, rtol=1e-6)
    # octile distances from (2, 2): max + (sqrt2 - 1) min
    r = math.sqrt(2) - 1
    d2 = np.array([3 + 2 * r, 2 + 2 * r, 3 + 1 * r])
    np.testing.assert_allclose(step[2, 16:19], d2 / 5, rtol=1e-6)
    # progress over the E move (cost 1): distance decrease from (1, 2)
    d1 = np.array([4 + 2 * r, 2 + 1 * r, 4 + 1 * r])
    np.testing.assert_allclose(step[2, 19:22], d1 - d2, rtol=1e-5)
    np.testing.assert_allclose(step[0, 19:22], 0.0)
    # head features: goal position, offset, distance
    np.testing.assert_allclose(goal[2, 0], [1.0, -1.0, 3 / 5, -2 / 5, d2[0] / 5], rtol=1e-6)


def test_features_reject_cells_off_the_map():
    p = _small_problem()
    with pytest.raises(InvalidTrajectoryError, match="outside"):
        trajectory_features(p, Trajectory.from_cells([(5, 3), (6, 3)]))
    with pytest.raises(InvalidTrajectoryError, match="blocked"):
        LSTMObserver(p, TINY).posterior(Trajectory.from_cells([(1, 2), (2, 1)]))


def test_posterior_shape_rows_and_causality(problem):
    obs = LSTMObserver(problem, TINY)
    assert isinstance(obs, GoalObserver)
    traj = am_path(problem)
    post = obs.posterior(traj)
    assert post.shape == (len(traj) + 1, problem.n_goals)
    np.testing.assert_allclose(post.sum(axis=1), 1.0, atol=1e-12)
    # row i is the prediction after the prefix of i moves (row 0: the start only)
    for k in (0, 1, 7, len(traj) // 2, len(traj)):
        np.testing.assert_allclose(obs.predict(traj.prefix(k)), post[k], atol=1e-6)
    # changing the future does not change the past
    other = honest_path(problem, goal=0)
    k = 5
    turn = honest_path(problem, goal=4, start=tuple(other.cells[k]))  # same first k moves, another future
    spliced = Trajectory.from_cells(np.concatenate([other.cells[:k], turn.cells]))
    assert not np.array_equal(spliced.cells[k + 1 : k + 4], other.cells[k + 1 : k + 4])
    a, b = obs.posterior(spliced), obs.posterior(other)
    np.testing.assert_allclose(a[: k + 1], b[: k + 1], atol=1e-6)
    assert np.abs(a[k + 5] - b[k + 5]).max() > 1e-4
    # batched posteriors give the same numbers
    batch = obs.posteriors([traj, other])
    np.testing.assert_allclose(batch[0], post, atol=1e-5)
    np.testing.assert_allclose(batch[1], obs.posterior(other), atol=1e-5)


def test_config_validation():
    with pytest.raises(TrainingError, match="cell"):
        LSTMObserverConfig(features=("offsets",))
    with pytest.raises(TrainingError, match="unknown feature"):
        LSTMObserverConfig(features=("cell", "move", "colour"))
    with pytest.raises(TrainingError, match="hidden"):
        LSTMObserverConfig(hidden=0)
    with pytest.raises(TrainingError, match="update_optimizer"):
        LSTMObserverConfig(update_optimizer="rmsprop")
    with pytest.raises(TrainingError, match="rehearsal_ratio"):
        LSTMObserverConfig(rehearsal_ratio=-1)
    cfg = LSTMObserverConfig(hidden=8, features=["cell", "move"])
    assert LSTMObserverConfig.from_dict(cfg.to_dict()) == cfg


# -- pretraining ---------------------------------------------------------------------------------
def test_pretraining_data_is_non_deceptive_split_and_seeded(problem, data):
    train, held = data
    assert len(train) > 0 and len(held) > 0
    seen = {t.cells.tobytes() + bytes([lab]) for t, lab in zip(train.trajectories, train.labels)}
    assert not any(t.cells.tobytes() + bytes([lab]) in seen for t, lab in zip(held.trajectories, held.labels))
    for t, lab, kind in zip(train.trajectories[::7], train.labels[::7], train.kinds[::7]):
        assert t.end == problem.goals[lab]  # every path ends at its label
        if kind in ("honest", "noisy"):
            assert t.start == problem.start
    assert set(train.kinds) == {"honest", "noisy", "varied-honest", "varied-noisy"}
    assert set(train.labels.tolist()) == set(range(problem.n_goals))
    again, _ = generate_pretraining_data(problem, TINY_DATA)
    assert all(np.array_equal(a.cells, b.cells) for a, b in zip(train.trajectories, again.trajectories))


def test_pretraining_reaches_the_stated_accuracy(trained):
    obs, report = trained
    acc = {f: row["learned"] for f, row in report.accuracy.items()}
    # stated accuracy of the tiny observer on standard-49's held-out paths (chance: 20 %)
    assert acc[0.5] >= 0.6
    assert acc[0.7] >= 0.8
    assert acc[1.0] >= 0.85
    # the report's table is the observer's own held-out accuracy, recomputed independently
    held = heldout_from_info(obs)
    recomputed = accuracy_at_fractions([obs.posterior(t) for t in held.trajectories], held.labels)
    for f in recomputed:
        assert recomputed[f] == pytest.approx(acc[f], abs=1e-9)
    assert report.best_epoch >= 1 and len(report.heldout_loss) == report.epochs_run
    assert min(report.heldout_loss) < report.heldout_loss[0]


def test_accuracy_at_fractions_by_hand():
    # T = 4: the fractions 0.1, 0.5, 1.0 read rows 0, 2, 4
    post = np.array([[0.5, 0.5], [0.2, 0.8], [0.9, 0.1], [0.4, 0.6], [0.3, 0.7]])
    acc = accuracy_at_fractions([post], [1], fractions=(0.1, 0.5, 1.0))
    assert acc == {0.1: 0.5, 0.5: 0.0, 1.0: 1.0}  # row 0 is a tie: half credit


def test_pretraining_is_deterministic_on_cpu(problem, data):
    small = (data[0].subset(np.arange(40)), data[1].subset(np.arange(10)))
    cfg = TrainConfig(epochs=2, seed=5, threads=1)
    a, _ = pretrain(problem, TINY, train_config=cfg, data=small)
    b, _ = pretrain(problem, TINY, train_config=cfg, data=small)
    c, _ = pretrain(problem, TINY, train_config=TrainConfig(epochs=2, seed=6, threads=1), data=small)
    sa, sb, sc = a.net.state_dict(), b.net.state_dict(), c.net.state_dict()
    assert all(torch.equal(sa[k], sb[k]) for k in sa)
    assert not all(torch.equal(sa[k], sc[k]) for k in sa)


# -- online updates -------------------------------------------------------------------------------
def _mean_p(obs, trajs, labels) -> float:
    return float(np.mean([obs.posterior(t)[:, lab].mean() for t, lab in zip(trajs, labels)]))


def test_update_raises_p_true_on_its_trajectory_and_clone_is_independent(problem, trained):
    obs = trained[0]
    g = problem.true_goal
    tau = am_path(problem)
    before = obs.posterior(tau)
    learner = obs.clone()
    losses = [learner.update(tau, g) for _ in range(5)]
    after = learner.posterior(tau)
    assert after[:, g].mean() > before[:, g].mean() + 0.05
    assert losses[-1] < losses[0]
    assert losses[0] == pytest.approx(-np.log(before[:, g]).mean(), rel=1e-4)  # the loss before the update
    assert learner.n_updates == 5 and obs.n_updates == 0
    np.testing.assert_array_equal(obs.posterior(tau), before)  # the original did not move


def test_rehearsal_limits_forgetting_of_the_other_goals(problem, trained):
    obs = trained[0]
    g = problem.true_goal
    tau = am_path(problem)
    held = heldout_from_info(obs)
    keep = held.labels != g
    others = [t for t, k in zip(held.trajectories, keep) if k]
    labels = held.labels[keep]
    base_other = _mean_p(obs, others, labels)
    base_tau = obs.posterior(tau)[:, g].mean()
    literal = obs.with_config(rehearsal_ratio=0, update_lr=1e-3)
    rehearsed = obs.with_config(rehearsal_ratio=4, update_lr=1e-3)
    for _ in range(25):
        literal.update(tau, g)
        rehearsed.update(tau, g)
    drop_literal = base_other - _mean_p(literal, others, labels)
    drop_rehearsed = base_other - _mean_p(rehearsed, others, labels)
    # both learn the trajectory ...
    assert literal.posterior(tau)[:, g].mean() > base_tau + 0.2
    assert rehearsed.posterior(tau)[:, g].mean() > base_tau + 0.1
    # ... but without rehearsal the observer drifts towards the constant answer G*
    assert drop_literal > 0.3
    assert drop_rehearsed < 0.1
    acc_literal = accuracy_at_fractions([literal.posterior(t) for t in others], labels)[0.7]
    acc_rehearsed = accuracy_at_fractions([rehearsed.posterior(t) for t in others], labels)[0.7]
    assert acc_rehearsed > acc_literal + 0.3


def test_update_errors(problem, trained):
    fresh = LSTMObserver(problem, LSTMObserverConfig(hidden=8, rehearsal_ratio=2))
    tau = am_path(problem)
    with pytest.raises(TrainingError, match="rehearsal"):
        fresh.update(tau, 0)
    with pytest.raises(InvalidProblemError, match="true_goal"):
        trained[0].clone().update(tau, problem.n_goals)
    with pytest.raises(TrainingError, match="architecture"):
        trained[0].with_config(hidden=16)


def test_sgd_update_is_the_literal_gradient_step(problem):
    obs = LSTMObserver(problem, LSTMObserverConfig(hidden=8, head_hidden=4, update_optimizer="sgd", update_lr=0.1, clip_norm=0))
    tau = honest_path(problem)
    g = 1
    before = {k: v.clone() for k, v in obs.net.named_parameters()}
    # independent gradient of the mean prefix NLL
    step, goal = obs.features(tau)
    logits = obs.net(torch.from_numpy(step)[None], torch.from_numpy(goal)[None])[0]
    nll = -torch.log_softmax(logits, -1)[:, g].mean()
    grads = torch.autograd.grad(nll, list(obs.net.parameters()))
    obs.update(tau, g)
    for (name, p), gr in zip(obs.net.named_parameters(), grads):
        torch.testing.assert_close(p.detach(), before[name] - 0.1 * gr, rtol=1e-5, atol=1e-6)


# -- persistence ----------------------------------------------------------------------------------
def test_save_load_round_trip(tmp_path, problem, trained):
    obs = trained[0].with_config(rehearsal_ratio=1)
    obs.update(am_path(problem), problem.true_goal)  # optimiser state and counters travel too
    path = tmp_path / "obs.pt"
    obs.save(path)
    raw = torch.load(path, weights_only=True)
    assert raw["format"] == FILE_FORMAT
    back = LSTMObserver.load(path, problem.with_true_goal(0))  # the true goal is not part of the identity
    assert back.config == obs.config and back.n_updates == 1 and back.n_rehearsal == obs.n_rehearsal
    for t in (am_path(problem), honest_path(problem, goal=2)):
        np.testing.assert_array_equal(back.posterior(t), obs.posterior(t))
    held_a, held_b = heldout_from_info(obs), heldout_from_info(back)
    assert len(held_a) == len(held_b) and np.array_equal(held_a.labels, held_b.labels)
    # the next online update is identical too
    obs.update(honest_path(problem, goal=1), 1)
    back.update(honest_path(problem, goal=1), 1)
    for (k, v), (_, w) in zip(obs.net.state_dict().items(), back.net.state_dict().items()):
        assert torch.equal(v, w), k


def test_load_rejects_bad_files(tmp_path, problem, trained):
    path = tmp_path / "obs.pt"
    trained[0].save(path)
    with pytest.raises(ObserverFileError, match="not found"):
        LSTMObserver.load(tmp_path / "missing.pt", problem)
    other_goals = Problem(problem.grid, problem.start, problem.goals[::-1], 0, problem.diagonal_cost)
    with pytest.raises(ObserverFileError, match="goals"):
        LSTMObserver.load(path, other_goals)
    with pytest.raises(ObserverFileError, match="map"):
        LSTMObserver.load(path, builtin_problem("standard-100"))
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"not a model at all\n")
    with pytest.raises(ObserverFileError, match="not an observer"):
        LSTMObserver.load(garbage, problem)
    foreign = tmp_path / "foreign.pt"
    torch.save({"weights": torch.zeros(3)}, foreign)
    with pytest.raises(ObserverFileError, match="not a dpp.lstm-observer"):
        LSTMObserver.load(foreign, problem)
    payload = torch.load(path, weights_only=True)
    payload["version"] = 999
    old = tmp_path / "old.pt"
    torch.save(payload, old)
    with pytest.raises(ObserverFileError, match="version"):
        LSTMObserver.load(old, problem)
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    with pytest.raises(ObserverFileError):
        LSTMObserver.load(truncated, problem)


def test_load_refuses_a_map_of_the_same_size_with_other_terrain(tmp_path):
    rows = ["......", "..TT..", "......", "......"]
    a = Problem(GridMap.from_string("\n".join(rows), "a"), (0, 3), ((5, 0), (0, 0), (5, 3)), 0)
    rows[2] = ".@...."  # one more obstacle, same size, same name
    b = Problem(GridMap.from_string("\n".join(rows), "a"), (0, 3), ((5, 0), (0, 0), (5, 3)), 0)
    path = tmp_path / "a.pt"
    LSTMObserver(a, LSTMObserverConfig(hidden=4, head_hidden=4)).save(path)
    with pytest.raises(ObserverFileError, match="terrain differs"):
        LSTMObserver.load(path, b)
    # the identity is the terrain, not the GridMap object or its name
    same = Problem(GridMap.from_string(a.grid.to_string(), "renamed"), (1, 3), a.goals, 1)
    assert LSTMObserver.load(path, same).problem is same


@pytest.mark.parametrize(
    "features", [("cell", "move", "offsets", "distance", "progress"), ("cell", "move", "costs"), ("cell", "move")]
)
def test_load_checks_the_diagonal_cost(tmp_path, features):
    p = _small_problem()
    obs = LSTMObserver(p, LSTMObserverConfig(hidden=4, head_hidden=4, features=features))
    path = tmp_path / "d.pt"
    obs.save(path)
    other = Problem(p.grid, p.start, p.goals, p.true_goal, diagonal_cost=1.5)
    walk = honest_path(other)
    # the same weights give other numbers under another diagonal cost (the head's octile distances)
    clone = LSTMObserver(other, obs.config)
    clone.net.load_state_dict(obs.net.state_dict())
    assert not np.allclose(clone.posterior(walk), obs.posterior(walk))
    with pytest.raises(ObserverFileError, match="diagonal cost 1.41421"):
        LSTMObserver.load(path, other)
    np.testing.assert_array_equal(LSTMObserver.load(path, p).posterior(walk), obs.posterior(walk))


def test_batch_nll_ignores_padding_rows():
    rng = np.random.default_rng(0)
    lengths = [5, 2, 3]
    labels = [2, 0, 1]
    logits = rng.normal(0.0, 3.0, size=(3, 5, 4))
    # by hand: per trajectory, the mean over its own rows of -log softmax(row)[label]; then the mean
    per = []
    for z, n, y in zip(logits, lengths, labels):
        rows = z[:n]
        logp = rows[:, y] - np.log(np.exp(rows).sum(axis=1))
        per.append(-logp.mean())
    got = batch_nll(torch.tensor(logits), torch.tensor(lengths), torch.tensor(labels))
    assert float(got) == pytest.approx(float(np.mean(per)), rel=1e-12)
    # whatever the padding holds
    padded = logits.copy()
    padded[1, 2:] = 50.0 * rng.normal(size=(3, 4))
    padded[2, 3:] = -50.0
    again = batch_nll(torch.tensor(padded), torch.tensor(lengths), torch.tensor(labels))
    assert float(again) == pytest.approx(float(got), rel=1e-12)


def test_an_observer_that_only_predicts_never_imports_torch_dynamo(tmp_path):
    # Building any torch.optim optimiser imports torch._dynamo (seconds); the observer builds its own on
    # the first update, so building, loading (an updated observer, its optimiser state included),
    # predicting and saving in a fresh process import nothing of it; the first update does.
    import subprocess
    import sys
    from pathlib import Path

    code = (
        "import sys\n"
        "from dpp import GridMap, Problem, Trajectory\n"
        "from observers.lstm import LSTMObserver, LSTMObserverConfig\n"
        "p = Problem(GridMap.from_string('.....\\n.....'), (2, 0), [(4, 0), (0, 0)])\n"
        "walk = Trajectory.from_cells([(2, 0), (3, 0), (4, 0)])\n"
        "obs = LSTMObserver(p, LSTMObserverConfig(hidden=4, head_hidden=4, rehearsal_ratio=1))\n"
        "obs.posterior(walk)\n"
        f"obs.save({str(tmp_path / 'fresh.pt')!r})\n"
        f"back = LSTMObserver.load({str(tmp_path / 'updated.pt')!r}, p).with_config(update_lr=1e-3)\n"
        f"again = LSTMObserver.load({str(tmp_path / 'updated.pt')!r}, p)\n"
        "back.posterior(walk); again.clone().predict(walk)\n"
        "print('before the update:', 'torch._dynamo' in sys.modules)\n"
        "again.update(walk, 1)\n"
        "print('after the update:', 'torch._dynamo' in sys.modules)\n"
    )
    two = Problem(GridMap.from_string(".....\n....."), (2, 0), [(4, 0), (0, 0)])
    first = LSTMObserver(two, LSTMObserverConfig(hidden=4, head_hidden=4, rehearsal_ratio=0))
    first.update(Trajectory.from_cells([(2, 0), (3, 0), (4, 0)]), 0)
    first.save(tmp_path / "updated.pt")
    root = Path(__file__).resolve().parents[1]
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=root, check=True,
                         env={**__import__("os").environ, "PYTHONPATH": str(root)}).stdout
    assert "before the update: False" in out and "after the update: True" in out


def test_saved_before_any_update_resumes_like_a_fresh_observer(tmp_path):
    p = _small_problem()
    cfg = LSTMObserverConfig(hidden=4, head_hidden=4)
    obs = LSTMObserver(p, cfg)
    obs.save(tmp_path / "fresh.pt")
    back = LSTMObserver.load(tmp_path / "fresh.pt", p)
    walk = honest_path(p)
    assert obs.update(walk, 0) == back.update(walk, 0)
    for (k, v), (_, w) in zip(obs.net.state_dict().items(), back.net.state_dict().items()):
        assert torch.equal(v, w), k
    # and after an update the Adam moments travel: one more step stays identical
    obs.save(tmp_path / "one.pt")
    again = LSTMObserver.load(tmp_path / "one.pt", p)
    obs.update(walk, 1)
    again.update(walk, 1)
    for (k, v), (_, w) in zip(obs.net.state_dict().items(), again.net.state_dict().items()):
        assert torch.equal(v, w), k


def test_files_with_a_torch_optim_state_load_and_go_on_identically(tmp_path):
    # An observer file holds torch's optimiser state dict (written by torch.optim.Adam, or by the
    # dynamo-free copy of it the project had before); it loads, and the next update continues it exactly.
    p = _small_problem()
    old = LSTMObserver(p, LSTMObserverConfig(hidden=4, head_hidden=4))
    old.optimizer = torch.optim.Adam(old.net.parameters(), lr=old.config.update_lr)  # the old observer
    walk = honest_path(p)
    old.update(walk, 0)
    old.update(am_path(p), 1)
    old.save(tmp_path / "old.pt")
    back = LSTMObserver.load(tmp_path / "old.pt", p)
    assert isinstance(back.optimizer, torch.optim.Adam)
    assert back.optimizer.state_dict()["state"][0]["step"].item() == 2.0
    assert old.update(walk, 1) == back.update(walk, 1)
    for (k, v), (_, w) in zip(old.net.state_dict().items(), back.net.state_dict().items()):
        assert torch.equal(v, w), k
    # and what the observer saves now loads into torch.optim.Adam
    back.save(tmp_path / "new.pt")
    state = torch.load(tmp_path / "new.pt", weights_only=True)["optimizer"]
    torch.optim.Adam(back.net.parameters()).load_state_dict(state)


def test_a_corrupt_optimiser_state_is_an_observer_file_error(tmp_path):
    p = _small_problem()
    obs = LSTMObserver(p, LSTMObserverConfig(hidden=4, head_hidden=4))
    obs.update(honest_path(p), 0)
    obs.save(tmp_path / "o.pt")
    payload = torch.load(tmp_path / "o.pt", weights_only=True)
    payload["optimizer"]["state"][0]["exp_avg"] = torch.zeros(2, 2)
    torch.save(payload, tmp_path / "bad.pt")
    with pytest.raises(ObserverFileError, match="optimiser state does not match"):
        LSTMObserver.load(tmp_path / "bad.pt", p)
