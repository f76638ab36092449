"""Observer quality: the tie rule of the checks, agreement per path kind, the learning-rate schedule of
pretraining, and the check report cached beside the pretrained observer."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from dpp.errors import TrainingError
from dpp.grid import GridMap
from dpp.problem import Problem
from dpp.builtin_problems import builtin_problem
from observers.base import TIE_RTOL, tied_maxima
from observers.cache import CHECK_VERSION, checked_observer, pretrained_observer
from observers.cost_based import AMObserver, divergence
from observers.lstm import LSTMObserverConfig
from observers.pretrain import DataConfig, TrainConfig, _epoch_lr, accuracy_at_fractions, pretrain
from observers.rational import RationalThresholds, _agreement, rational_check, trajectory_suite
from planners.am import am_path

pytestmark = pytest.mark.usefixtures("one_torch_thread")


# -- ties -------------------------------------------------------------------------------------------
def test_goals_tied_in_exact_arithmetic_stay_tied_after_snapping():
    """On standard-49 with true goal 3, AM's path makes one diagonal detour that costs goals 2, 3 and 4
    the same sqrt 2 in exact arithmetic; summed from Q-differences snapped to 1e-6 the three
    divergences differ by 1e-6, and so do the posteriors.  They must count as tied."""
    p = builtin_problem("standard-49").with_true_goal(3)
    path = am_path(p)
    row = AMObserver(p).posterior(path)[4]
    d = divergence(p, path)[4]
    assert np.allclose(d[2:], -math.sqrt(2), atol=1e-5) and np.ptp(d[2:]) > 0  # tied, but not bit for bit
    assert row[2:].max() - row[2:].min() > 1e-9  # the former 1e-9 tolerance split them
    assert tied_maxima(row).tolist() == [False, False, True, True, True]
    learned = np.array([[0.001, 0.001, 0.2, 0.5, 0.298]])
    assert _agreement(learned, row[None]).tolist() == [True]
    # a real difference is no tie: 0.34 against 0.33
    assert tied_maxima(np.array([0.34, 0.33, 0.33])).tolist() == [True, False, False]
    assert 0 < TIE_RTOL < 1e-3


def test_accuracy_shares_credit_among_snapped_ties():
    row = np.array([[0.2, 0.4, 0.4 - 3e-7]])
    assert accuracy_at_fractions([row], [1], fractions=(1.0,))[1.0] == pytest.approx(0.5)
    assert accuracy_at_fractions([row], [0], fractions=(1.0,))[1.0] == 0.0


# -- agreement per path kind -----------------------------------------------------------------------------
class _WrongOnSome:
    """AM's posterior, except on the listed paths, where the argmax moves to the next goal."""

    name = "wrong-on-some"

    def __init__(self, problem, bad_paths):
        self.problem = problem
        self.am = AMObserver(problem)
        self.bad = {t.cells.tobytes() for t in bad_paths}

    def posterior(self, t):
        post = self.am.posterior(t)
        if t.cells.tobytes() in self.bad:
            # all the mass on a goal the cost-based posterior does not rank first
            top = post.argmax(axis=1)
            post = np.full_like(post, 1e-3)
            post[np.arange(post.shape[0]), (top + 1) % post.shape[1]] = 1.0
            post /= post.sum(axis=1, keepdims=True)
        return post


@pytest.fixture(scope="module")
def small_problem() -> Problem:
    grid = GridMap.from_string("\n".join([
        "............",
        "............",
        "...@@@@.....",
        "......@.....",
        "......@.....",
        "............",
        "..@.........",
        "..@.........",
        "............",
        "............",
    ]), "small")
    return Problem(grid, (0, 9), ((11, 0), (5, 0), (11, 9)), true_goal=0)


def test_agreement_per_kind_is_reported_and_checked(small_problem):
    suite, _ = trajectory_suite(small_problem, kinds=("honest", "noisy", "am"), seed=0)
    am_paths = [t for k, t, _ in suite if k == "am"]
    obs = _WrongOnSome(small_problem, am_paths)
    rep = rational_check(obs, small_problem, suite=suite, seed=0)
    by = rep.argmax_agreement_by_kind
    assert set(by) == {"honest", "noisy", "am"}
    # moved off the cost-based argmax everywhere except where several goals tie (the start, for one)
    assert by["honest"] == 1.0 and by["noisy"] == 1.0 and by["am"] < 0.2
    assert by == {k: v["argmax_agreement"] for k, v in rep.by_kind.items()}
    # every path weighs the same: 3 of 15 paths are wrong, overall agreement > 0.8 passes, the AM kind does not
    n_am = len(am_paths)
    assert rep.argmax_agreement == pytest.approx((len(suite) - n_am + n_am * by["am"]) / len(suite))
    assert rep.checks["argmax_agreement"] and not rep.checks["argmax_agreement_by_kind"] and not rep.passed
    assert "worst kind (am)" in rep.summary()
    d = json.loads(json.dumps(rep.to_dict()))
    assert d["argmax_agreement_by_kind"]["am"] == by["am"] and "by_kind" in d and "argmax_agreement" in d
    lax = rational_check(obs, small_problem, suite=suite, seed=0,
                         thresholds=RationalThresholds(min_kind_argmax_agreement=0.0))
    assert lax.checks["argmax_agreement_by_kind"]
    # the cost-based observer against itself agrees on every kind
    same = rational_check(AMObserver(small_problem), small_problem, suite=suite, seed=0)
    assert all(v == 1.0 for v in same.argmax_agreement_by_kind.values())


# -- the learning-rate schedule ------------------------------------------------------------------------
def test_cosine_schedule_by_hand():
    tc = TrainConfig(epochs=5, lr=1e-2, min_lr=1e-4, lr_schedule="cosine")
    lrs = [_epoch_lr(tc, e) for e in range(1, 6)]
    # min + (max - min)(1 + cos(pi t)) / 2 at t = 0, 1/4, 1/2, 3/4, 1
    half = 0.5 * (1e-2 - 1e-4)
    expected = [1e-4 + half * (1 + math.cos(math.pi * k / 4)) for k in range(5)]
    assert lrs == pytest.approx(expected, rel=1e-12)
    assert lrs[0] == pytest.approx(1e-2) and lrs[-1] == pytest.approx(1e-4)
    assert [_epoch_lr(TrainConfig(lr_schedule="constant", lr=2e-3), e) for e in (1, 30)] == [2e-3, 2e-3]
    assert TrainConfig().lr_schedule == "cosine"
    for bad in ({"lr_schedule": "step"}, {"min_lr": 0.0}, {"min_lr": 1.0}, {"min_delta": -1.0}):
        with pytest.raises(TrainingError):
            TrainConfig(**bad)


def test_pretraining_follows_the_schedule_and_records_it(small_problem):
    tc = TrainConfig(epochs=4, lr=5e-3, min_lr=5e-4, patience=0, seed=1, threads=1)
    _, rep = pretrain(small_problem, LSTMObserverConfig(hidden=8, head_hidden=8),
                      DataConfig(n_honest=3, n_noisy=3, n_varied=4, seed=1), tc)
    assert rep.epochs_run == 4 and rep.stopped == "max-epochs"
    assert rep.lr == pytest.approx([_epoch_lr(tc, e) for e in range(1, 5)])
    assert rep.to_dict()["lr"] == rep.lr


# -- the check cached beside the observer --------------------------------------------------------------
def test_checked_observer_caches_its_report(small_problem, tmp_path):
    logs: list[str] = []
    obs, key, rep = checked_observer(small_problem, 3, quick=True, cache_dir=tmp_path, log=logs.append)
    path = tmp_path / "observers" / f"{key}.check.json"
    assert path.is_file() and (tmp_path / "observers" / f"{key}.pt").is_file()
    assert rep["observer_hash"] == key and rep["check_version"] == CHECK_VERSION and rep["check_seed"] == 0
    assert isinstance(rep["passed"], bool) and set(rep["argmax_agreement_by_kind"]) >= {"honest", "am"}
    # the same figures as checking the observer directly
    direct = rational_check(obs, small_problem, seed=0)
    assert rep["argmax_agreement"] == pytest.approx(direct.argmax_agreement)
    assert rep["tv_distance"] == pytest.approx(direct.tv_distance)
    assert pretrained_observer(small_problem, 3, quick=True, cache_dir=tmp_path)[1] == key  # same key

    logs.clear()
    _, key2, again = checked_observer(small_problem, 3, quick=True, cache_dir=tmp_path, log=logs.append)
    assert key2 == key and again == rep and any("loaded the rational-observer check" in m for m in logs)

    # a report of an older check version, or an unreadable one, is computed again and rewritten
    path.write_text(json.dumps({**rep, "check_version": CHECK_VERSION - 1}))
    logs.clear()
    _, _, redone = checked_observer(small_problem, 3, quick=True, cache_dir=tmp_path, log=logs.append)
    assert not any("loaded the rational-observer check" in m for m in logs)
    assert json.loads(path.read_text())["check_version"] == CHECK_VERSION
    path.write_text("{ not json")
    _, _, redone = checked_observer(small_problem, 3, quick=True, cache_dir=tmp_path)
    assert redone["argmax_agreement"] == pytest.approx(rep["argmax_agreement"])
    # another check seed is another report
    _, _, other = checked_observer(small_problem, 3, quick=True, cache_dir=tmp_path, check_seed=1)
    assert other["check_seed"] == 1

    fresh_dir = tmp_path / "none"
    _, _, uncached = checked_observer(small_problem, 3, quick=True, cache_dir=fresh_dir, use_cache=False)
    assert not fresh_dir.exists() and uncached["argmax_agreement"] == pytest.approx(rep["argmax_agreement"])
