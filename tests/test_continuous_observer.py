"""The learned LSTM observer on continuous prefixes: features, pretraining data, the rational check, files."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from dpp.continuous import PointTrajectory
from dpp.errors import ObserverFileError
from dpp.builtin_problems import builtin_problem
from planners.continuous.features import continuous_trajectory_features, ContinuousTables
from observers.lstm import LSTMObserver, LSTMObserverConfig
from observers.pretrain import DataConfig, TrainConfig, TrajectorySet, generate_pretraining_data, pretrain
from observers.rational import rational_check, trajectory_suite
from planners import am_path, honest_path

ROOT = Path(__file__).resolve().parents[1]
CFG = LSTMObserverConfig(hidden=32, head_hidden=16)
DATA = DataConfig(n_honest=10, n_noisy=10, n_varied=30, seed=11)
TRAIN = TrainConfig(epochs=25, lr=5e-3, patience=5, seed=11, threads=1)

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def problem():
    return builtin_problem("drl-13-c")


@pytest.fixture(scope="module")
def data(problem):
    return generate_pretraining_data(problem, DATA)


@pytest.fixture(scope="module")
def learned(problem, data):
    return pretrain(problem, CFG, train_config=TRAIN, data=data)[0]


def test_features_are_causal_and_measure_the_plane(problem):
    t = am_path(problem)
    tables = ContinuousTables(problem, False)
    step, goal = continuous_trajectory_features(problem, t, CFG.features, tables)
    assert step.shape == (len(t) + 1, 2 + 2 + 2 * 5 + 5 + 5) and goal.shape == (len(t) + 1, 5, 5)
    k = 17
    s2, g2 = continuous_trajectory_features(problem, t.prefix(k), CFG.features, tables)
    assert np.array_equal(s2, step[: k + 1]) and np.array_equal(g2, goal[: k + 1])
    # the move group is the step vector / step length; progress is the distance decrease per unit moved
    assert np.allclose(step[1:, 2:4], np.diff(t.points, axis=0) / problem.step, atol=1e-6)
    prog = step[1:, -5:]
    assert np.all(np.abs(prog) <= 1.0 + 1e-6)
    d = np.hypot(*(np.asarray(problem.goals)[None] - t.points[:, None]).transpose(2, 0, 1))
    want = (d[:-1] - d[1:]) / t.step_lengths[:, None]
    assert np.allclose(prog, want, atol=1e-5)


def test_pretraining_data_kinds_and_split(problem, data):
    train, held = data
    kinds = set(train.kinds) | set(held.kinds)
    assert kinds == {"honest", "noisy", "varied-honest", "varied-noisy", "detour"}
    for t in list(train.trajectories[:20]) + list(held.trajectories[:20]):
        assert isinstance(t, PointTrajectory)
        t.validate(problem.world, problem.step)
    seen = {(t.points.tobytes(), int(lab)) for t, lab in zip(train.trajectories, train.labels)}
    assert not any((t.points.tobytes(), int(lab)) in seen for t, lab in zip(held.trajectories, held.labels))
    for t, lab in zip(train.trajectories, train.labels):
        assert t.end == problem.goals[int(lab)]


def test_the_learned_observer_passes_the_check_and_the_shuffled_control_fails(problem, learned, data):
    suite = trajectory_suite(problem, seed=0)
    assert "ds3, ds4 (they do not carry over to the continuous domain)" in suite[1]
    kinds = {k for k, _, _ in suite[0]}
    assert kinds == {"honest", "noisy", "am", "deam", "ds1", "ds2"}
    rep = rational_check(learned, problem, suite=suite[0])
    assert rep.passed, rep.summary()
    assert rep.accuracy[0.7]["learned"] >= 0.8
    rng = np.random.default_rng(0)
    train, held = data
    bad = (TrajectorySet(train.trajectories, rng.permutation(train.labels), train.kinds),
           TrajectorySet(held.trajectories, rng.permutation(held.labels), held.kinds))
    shuffled = pretrain(problem, CFG, train_config=TRAIN, data=bad)[0]
    assert not rational_check(shuffled, problem, suite=suite[0], heldout=held).passed


def test_prefix_rows_updates_and_files(problem, learned, tmp_path):
    t = am_path(problem)
    post = learned.posterior(t)
    assert np.allclose(post.sum(axis=1), 1.0)
    for k in (0, 5, len(t) // 2):
        assert np.allclose(learned.predict(t.prefix(k)), post[k], atol=1e-6)
    path = tmp_path / "obs.pt"
    learned.save(path)
    back = LSTMObserver.load(path, problem)
    assert np.allclose(back.posterior(t), post, atol=1e-7)
    trajs, labels = back.rehearsal_trajectories()
    assert isinstance(trajs[0], PointTrajectory) and len(trajs) == learned.n_rehearsal
    with pytest.raises(ObserverFileError, match="grid problem|continuous problem"):
        LSTMObserver.load(path, builtin_problem("drl-13"))
    clone = learned.with_config(rehearsal_ratio=2.0)
    loss = clone.update(t, problem.true_goal)
    assert np.isfinite(loss) and not np.allclose(clone.posterior(t), post)
    assert np.allclose(learned.posterior(t), post)  # the clone learned, the original did not


# slow (5-7 s, a subprocess): out of the default run to keep it under 5 minutes; CI runs it with -m slow
@pytest.mark.slow
def test_observer_check_on_the_command_line(problem, learned, tmp_path):
    path = tmp_path / "obs.pt"
    learned.save(path)
    out = subprocess.run(
        [sys.executable, "-m", "dpp", "observer", "check", "--observer", str(path), "--scenario", "drl-13-c", "--json"],
        capture_output=True, text=True, cwd=ROOT,
    )
    assert out.returncode == 0, out.stderr
    rep = json.loads(out.stdout)
    assert rep["passed"] and set(rep["argmax_agreement_by_kind"]) == {"honest", "noisy", "am", "deam", "ds1", "ds2"}
    wrong = subprocess.run(
        [sys.executable, "-m", "dpp", "observer", "check", "--observer", str(path), "--scenario", "drl-13"],
        capture_output=True, text=True, cwd=ROOT,
    )
    assert wrong.returncode == 2 and "continuous" in wrong.stderr


def test_near_optimal_honest_walks_are_distinct_free_and_nearly_optimal(problem):
    from planners.continuous.pretraining import near_optimal_walk
    from planners.continuous.honest import continuous_honest_path

    rng = np.random.default_rng(5)
    for g in range(problem.n_goals):
        honest = continuous_honest_path(problem, g)
        walks = [near_optimal_walk(problem, g, honest, 2.0, rng) for _ in range(8)]
        for w in walks:
            w.validate(problem.world, problem.step)
            assert w.start == problem.start and w.end == problem.goals[g]
            # never shorter than the shortest walk; through a point at most 2 off it, at most 2 x 2
            # longer (triangle inequality: out to the point and back to the walk)
            assert honest.cost() - 1e-9 <= w.cost() <= honest.cost() + 4.0 + 1e-9
        assert len({w.points.tobytes() for w in walks}) >= 6
    h0 = continuous_honest_path(problem, 0)
    one, two = (near_optimal_walk(problem, 0, h0, 2.0, np.random.default_rng(9)).points for _ in range(2))
    assert np.array_equal(one, two)  # the same seed, the same walk


def test_honest_spread_gives_distinct_honest_walks_and_only_keys_continuous_observers(problem):
    from dataclasses import replace

    from observers.cache import observer_cache_key, observer_configs

    cfg = DataConfig(n_honest=6, n_noisy=1, n_varied=3, seed=2)
    for spread, at_least in ((0.0, 1), (2.0, 4)):
        train, held = generate_pretraining_data(problem, replace(cfg, honest_spread=spread))
        for g in range(problem.n_goals):
            honest = {t.points.tobytes() for s in (train, held) for t, lab, k in zip(s.trajectories, s.labels, s.kinds)
                      if k == "honest" and int(lab) == g}
            assert (len(honest) == 1) if spread == 0 else (len(honest) >= at_least)
    oc, dc, tc = observer_configs(0)
    grid = builtin_problem("drl-13")
    assert observer_cache_key(grid, oc, replace(dc, honest_spread=3.0), tc, 0) == observer_cache_key(grid, oc, dc, tc, 0)
    assert observer_cache_key(problem, oc, replace(dc, honest_spread=3.0), tc, 0) != observer_cache_key(problem, oc, dc, tc, 0)
    from dpp.errors import TrainingError
    for bad in (-1.0, float("nan")):
        with pytest.raises(TrainingError, match="honest_spread"):
            DataConfig(honest_spread=bad)
