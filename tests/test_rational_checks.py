"""Rational-observer checks: the figures against independent oracles, and checks that can pass and fail."""

from __future__ import annotations

import importlib.util
import json

import numpy as np
import pytest
from scipy import stats

from dpp.builtin_problems import builtin_problem
from observers.cost_based import AMObserver
from observers.lstm import LSTMObserverConfig
from observers.pretrain import DataConfig, TrainConfig, TrajectorySet, generate_pretraining_data, pretrain
from observers.rational import (
    RationalThresholds,
    _agreement,
    expected_calibration_error,
    rational_check,
    trajectory_suite,
    weighted_kendall,
    weighted_spearman,
)

CFG = LSTMObserverConfig(hidden=32, head_hidden=16)
DATA = DataConfig(n_honest=10, n_noisy=10, n_varied=30, seed=11)
TRAIN = TrainConfig(epochs=25, lr=5e-3, patience=5, seed=11, threads=1)


pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def problem():
    return builtin_problem("standard-49")


@pytest.fixture(scope="module")
def data(problem):
    return generate_pretraining_data(problem, DATA)


@pytest.fixture(scope="module")
def suite(problem):
    return trajectory_suite(problem, seed=0)


@pytest.fixture(scope="module")
def learned(problem, data):
    return pretrain(problem, CFG, train_config=TRAIN, data=data)[0]


@pytest.fixture(scope="module")
def shuffled(problem, data):
    """The negative control: the same data and training, with the goal labels permuted."""
    rng = np.random.default_rng(0)
    train, held = data
    bad = (TrajectorySet(train.trajectories, rng.permutation(train.labels), train.kinds),
           TrajectorySet(held.trajectories, rng.permutation(held.labels), held.kinds))
    return pretrain(problem, CFG, train_config=TRAIN, data=bad)[0]


# -- the figures --------------------------------------------------------------------------------
def test_weighted_rank_correlations_match_scipy_and_duplication():
    rng = np.random.default_rng(4)
    x = rng.integers(0, 15, 300).astype(float)
    y = x + rng.normal(0, 4, 300)
    y[:40] = 2.0  # ties in both variables
    assert weighted_spearman(x, y) == pytest.approx(stats.spearmanr(x, y).statistic, abs=1e-12)
    assert weighted_kendall(x, y, chunk=37) == pytest.approx(stats.kendalltau(x, y).statistic, abs=1e-12)
    # integer weights = repeating observations
    w = rng.integers(1, 4, 300).astype(float)
    xr, yr = np.repeat(x, w.astype(int)), np.repeat(y, w.astype(int))
    assert weighted_spearman(x, y, w) == pytest.approx(stats.spearmanr(xr, yr).statistic, abs=1e-12)
    # Kendall with pair weights w_i w_j: repetition adds the (tied) pairs within a copy group, which count
    # in neither numerator nor denominator, so it matches too
    assert weighted_kendall(x, y, w) == pytest.approx(stats.kendalltau(xr, yr).statistic, abs=1e-12)
    assert weighted_spearman(x, np.ones_like(x)) == 0.0 and weighted_kendall(x, np.ones_like(x)) == 0.0


def test_ece_by_hand():
    post = [np.array([[0.95, 0.05], [0.05, 0.95]]), np.array([[0.55, 0.45], [0.35, 0.65]])]
    labels = [0, 1]
    # bin [0.9, 1): confidences 0.95, 0.95, one right one wrong -> |1 - 1.9|
    # bin [0.5, 0.6): 0.55 wrong -> |0 - 0.55|;  bin [0.6, 0.7): 0.65 right -> |1 - 0.65|
    expected = (0.9 + 0.55 + 0.35) / 4
    assert expected_calibration_error(post, labels) == pytest.approx(expected)
    assert expected_calibration_error([np.array([[1.0, 0.0]])], [0]) == pytest.approx(0.0)


def test_agreement_counts_every_tied_cost_based_argmax():
    cost = np.array([[0.4, 0.4, 0.2], [0.1, 0.2, 0.7], [1 / 3, 1 / 3, 1 / 3]])
    learned = np.array([[0.1, 0.8, 0.1], [0.5, 0.3, 0.2], [0.2, 0.2, 0.6]])
    assert _agreement(learned, cost).tolist() == [True, False, True]


def test_suite_holds_every_kind_for_every_goal(problem, suite):
    trajs, skipped = suite
    kinds = {k for k, _, _ in trajs}
    assert {"honest", "noisy", "am"} <= kinds
    if importlib.util.find_spec("planners.masters_sardina") is not None:
        assert {"ds1", "ds2", "ds3", "ds4"} <= kinds
    if importlib.util.find_spec("planners.deam") is not None:
        assert "deam" in kinds
    for kind, traj, goal in trajs:
        assert traj.start == problem.start
        assert traj.end == problem.goals[goal], kind
    assert {g for k, _, g in trajs if k == "am"} == set(range(problem.n_goals))
    assert not [s for s in skipped if "not importable" not in s]


# -- the checks can pass and fail -----------------------------------------------------------------
def test_a_cost_based_observer_passes_against_itself(problem, suite):
    am = AMObserver(problem)
    rep = rational_check(am, problem, cost_observer=AMObserver(problem), suite=suite[0])
    assert rep.argmax_agreement == 1.0 and rep.tv_distance == pytest.approx(0.0, abs=1e-12)
    assert rep.entropy_spearman == pytest.approx(1.0) and rep.entropy_kendall == pytest.approx(1.0)
    assert rep.passed


def test_learned_observer_passes_against_am(problem, learned, suite):
    rep = rational_check(learned, problem, suite=suite[0])
    assert rep.passed, rep.summary()
    assert rep.argmax_agreement >= 0.75
    assert rep.entropy_spearman >= 0.7
    assert rep.accuracy[0.7]["learned"] >= 0.8
    assert rep.n_heldout > 0 and rep.n_trajectories == len(suite[0])
    text = rep.summary()
    assert "PASSED" in text and "argmax agreement" in text
    d = json.loads(json.dumps(rep.to_dict()))
    for key in ("argmax_agreement", "entropy_spearman", "entropy_kendall", "tv_distance", "ece", "passed", "accuracy"):
        assert key in d
    assert set(d["accuracy"]["0.5"]) == {"learned", "cost_based"}


def test_shuffled_label_observer_fails(problem, shuffled, suite, data):
    rep = rational_check(shuffled, problem, suite=suite[0], heldout=data[1])
    assert not rep.passed
    assert not rep.checks["argmax_agreement"] and not rep.checks["entropy_spearman"]
    assert not rep.checks["tv_distance"]
    assert "FAILED" in rep.summary()


def test_thresholds_decide(problem, learned, suite):
    strict = RationalThresholds(min_argmax_agreement=1.01)
    rep = rational_check(learned, problem, suite=suite[0], thresholds=strict)
    assert not rep.passed and rep.checks == {**{k: True for k in rep.checks}, "argmax_agreement": False}


def test_the_ece_criterion_decides(problem, suite, data):
    am = AMObserver(problem)
    held = data[1]
    ece = expected_calibration_error([am.posterior(t) for t in held.trajectories], held.labels)
    assert ece > 0
    loose = rational_check(am, problem, cost_observer=AMObserver(problem), suite=suite[0], heldout=held)
    assert loose.ece == pytest.approx(ece, abs=1e-12) and loose.passed
    # the same observer with an ECE limit below its own ECE: only that check fails, and it decides
    strict = rational_check(am, problem, cost_observer=AMObserver(problem), suite=suite[0], heldout=held,
                            thresholds=RationalThresholds(max_ece=ece / 2))
    assert strict.checks == {**{k: True for k in strict.checks}, "ece": False}
    assert not strict.passed and "FAILED" in strict.summary()
