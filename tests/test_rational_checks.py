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
    fit_temperature,
    rational_check,
    tempered,
    trajectory_suite,
    true_goal_rank_agreement,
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


def test_tempering_is_ams_rationality_and_the_fit_recovers_it(problem, suite):
    trajs = [t for _, t, _ in suite[0][::7]]
    one = [AMObserver(problem).posterior(t) for t in trajs]
    three = [AMObserver(problem, beta=3.0).posterior(t) for t in trajs]
    for a, b in zip(one, three):  # uniform prior: P^β normalised is AM's observer at rationality β
        np.testing.assert_allclose(tempered(a, 3.0), b, atol=1e-12)
    assert fit_temperature(one, three) == pytest.approx(3.0, rel=1e-3)
    assert fit_temperature(one, one) == pytest.approx(1.0, rel=1e-3)  # KL(P || P_β) is 0 at β = 1 only


def test_the_label_fit_maximises_the_likelihood():
    # oracle: the log-likelihood on a fine grid of β, computed with scipy's log_softmax
    from scipy.special import log_softmax

    rng = np.random.default_rng(3)
    refs = [np.exp(log_softmax(rng.normal(0, 1, (n, 4)), axis=1)) for n in (5, 9, 14)]
    labels = [0, 2, 1]
    beta = fit_temperature(refs, labels)

    def loglik(b):
        return np.mean([log_softmax(b * np.log(r), axis=1)[:, g].mean() for r, g in zip(refs, labels)])

    grid = np.exp(np.linspace(np.log(0.01), np.log(100), 4001))
    best = grid[np.argmax([loglik(b) for b in grid])]
    assert beta == pytest.approx(best, rel=5e-3)
    assert loglik(beta) >= loglik(best) - 1e-9


def test_true_goal_rank_agreement_by_hand():
    cost = np.array([[0.5, 0.3, 0.2], [0.4, 0.4, 0.2], [0.2, 0.3, 0.5], [0.6, 0.3, 0.1]])
    learned = np.array([[0.2, 0.7, 0.1], [0.6, 0.3, 0.1], [0.5, 0.3, 0.2], [0.1, 0.8, 0.1]])
    # true goal 1: cost ranks 1, {0, 1} (tied with goal 0), 1, 1; learned ranks 0, 1, 1, 0
    assert true_goal_rank_agreement(learned, cost, 1).tolist() == [False, True, True, False]
    # a uniform row ranks nothing: mid-rank 1 of 3 agrees only where the cost-based rank allows 1
    flat = np.full((4, 3), 1 / 3)
    assert true_goal_rank_agreement(flat, cost, 1).tolist() == [True, True, True, True]
    assert true_goal_rank_agreement(flat, cost, 0).tolist() == [False, True, False, False]
    # tempering keeps the order: the same with the reference at β = 5
    np.testing.assert_array_equal(true_goal_rank_agreement(learned, tempered(cost, 5.0), 1),
                                  true_goal_rank_agreement(learned, cost, 1))


def test_the_reference_is_tempered_to_the_held_out_goals_not_to_the_observer(problem, suite, data):
    """β is the reference's maximum-likelihood temperature on the held-out goals: the same for every
    observer under test (a flat observer cannot flatten its reference), the figures at AM's own β = 1
    stay in ``unfitted``, and the temperature-free figures do not depend on the fit."""
    held = data[1]
    beta = fit_temperature([AMObserver(problem).posterior(t) for t in held.trajectories], list(held.labels))
    for obs in (AMObserver(problem, beta=6.0), AMObserver(problem, beta=0.2)):
        rep = rational_check(obs, problem, cost_observer=AMObserver(problem), suite=suite[0], heldout=held)
        assert rep.beta == pytest.approx(beta) and not rep.beta_at_bound
        assert rep.argmax_agreement == 1.0 and rep.true_goal_rank_agreement == 1.0  # a tempered AM observer
        own = rational_check(obs, problem, cost_observer=AMObserver(problem), suite=suite[0], heldout=held,
                             fit_beta=False)
        assert own.beta is None and own.tv_distance == pytest.approx(rep.unfitted["tv_distance"])
        assert own.argmax_agreement == rep.argmax_agreement and own.ece == rep.ece
        assert own.true_goal_rank_agreement == rep.true_goal_rank_agreement
        assert rep.log_loss["cost_based_fitted"] <= rep.log_loss["cost_based"] + 1e-12
    # the observer at exactly the fitted β: identical to the tempered reference
    same = rational_check(AMObserver(problem, beta=beta), problem, cost_observer=AMObserver(problem), suite=suite[0],
                          heldout=held)
    assert same.tv_distance == pytest.approx(0.0, abs=1e-9) and same.passed
    assert same.beta_to_learned == pytest.approx(beta, rel=1e-3)  # fitted to it, the reference finds it too
    assert f"beta = {beta:.3g}" in same.summary()


# -- the checks can pass and fail -----------------------------------------------------------------
def test_a_cost_based_observer_passes_against_itself(problem, suite):
    am = AMObserver(problem)
    rep = rational_check(am, problem, cost_observer=AMObserver(problem), suite=suite[0], fit_beta=False)
    assert rep.argmax_agreement == 1.0 and rep.tv_distance == pytest.approx(0.0, abs=1e-12)
    assert rep.true_goal_rank_agreement == 1.0
    assert rep.entropy_spearman == pytest.approx(1.0) and rep.entropy_kendall == pytest.approx(1.0)
    assert rep.passed
    # against its own tempered self (β fitted to the held-out goals) it passes too
    assert rational_check(am, problem, cost_observer=AMObserver(problem), suite=suite[0]).passed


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


# -- an open map: the reference is the weaker predictor ---------------------------------------------
@pytest.fixture(scope="module")
def open_problem():
    """The benchmark's empty 49 × 49 map (a wall around it, nothing inside): start at the bottom centre,
    five goals spread over the map (the setting where the check failed a sound observer, issue 16)."""
    from dpp import Problem
    from dpp.builtin_problems import builtin_map

    grid = builtin_map("empty")
    assert grid.passable[1:-1, 1:-1].all()
    return Problem(grid, (24, 47), ((4, 4), (24, 3), (44, 4), (3, 25), (45, 25)), true_goal=1, name="empty-49")


def _open_observer(problem, hidden, head, n_start, n_varied):
    cfg = LSTMObserverConfig(hidden=hidden, head_hidden=head, seed=1)
    data = DataConfig(n_honest=n_start, n_noisy=n_start, n_varied=n_varied, seed=1)
    return pretrain(problem, cfg, train_config=TrainConfig(epochs=30, lr=5e-3, patience=6, seed=1, threads=1),
                    data_config=data)[0]


# slow (10-20 s): kept out of the default run to keep it under 5 minutes; CI runs it with -m slow
@pytest.mark.slow
def test_on_an_open_map_a_sharper_better_observer_passes_and_a_worse_one_fails(open_problem):
    # a sound observer (7 s of training): calibrated, and a better predictor of the held-out goals than
    # AM's observer at any temperature; far from it in TV at β = 1 and at the fitted β alike
    sound = _open_observer(open_problem, 48, 32, 30, 90)
    good = rational_check(sound, open_problem, seed=0)
    assert not good.unfitted["passed"] and not good.unfitted["checks"]["tv_distance"]  # the old check failed it
    assert good.beta is not None and good.tv_distance > 0.3 and not good.closeness["tv_distance"]  # β does not help
    d = good.log_loss["difference"]
    assert d[2] < 0 and good.log_loss["learned"] < good.log_loss["cost_based_fitted"] <= good.log_loss["cost_based"]
    assert good.reference_outperformed and good.ece <= 0.05 and good.checks["tv_distance"]  # waived
    assert good.argmax_agreement >= 0.8 and good.true_goal_rank_agreement >= 0.8
    assert good.passed and "waived: " in good.summary()
    # a weaker one (fewer paths and units): its log loss is not below the reference's, so nearness to
    # the reference is required, and it fails
    weak = rational_check(_open_observer(open_problem, 32, 32, 20, 60), open_problem, seed=0)
    assert not weak.reference_outperformed and weak.log_loss["difference"][2] > 0
    assert not weak.checks["tv_distance"] and not weak.passed
    # without the waiver the good observer fails as well
    strict = rational_check(sound, open_problem, seed=0,
                            thresholds=RationalThresholds(waive_closeness_when_outperformed=False))
    assert not strict.passed and strict.checks == {**good.checks, **good.closeness}
