"""Cost-based observers: hand-computed cases and the literature's formulas."""

import math

import numpy as np
import pytest

from dpp import GridMap, Problem, Trajectory, builtin_problem
from observers import AMObserver, DEAMObserver
from planners import am_path, honest_path


def _corridor_problem():
    # 1 x 5 corridor, start in the middle, goals at both ends.
    return Problem(GridMap.from_string("....."), (2, 0), [(0, 0), (4, 0)], true_goal=1)


def test_am_observer_hand_computed_corridor():
    p = _corridor_problem()
    t = Trajectory.from_cells([(2, 0), (3, 0), (4, 0)])
    post = AMObserver(p).posterior(t)
    # Each step east is optimal for goal 1 and costs 2 extra for goal 0 (c + d(s') - d(s) = 1 + 1 = 2).
    e = math.exp(-2.0)
    expected = np.array([[0.5, 0.5], [e / (1 + e), 1 / (1 + e)], [e**2 / (1 + e**2), 1 / (1 + e**2)]])
    np.testing.assert_allclose(post, expected, rtol=1e-12)


def test_am_observer_beta_and_prior():
    p = _corridor_problem()
    t = Trajectory.from_cells([(2, 0), (3, 0)])
    post = AMObserver(p, beta=0.5, prior=[0.8, 0.2]).posterior(t)
    w = np.array([0.8 * math.exp(-0.5 * 2), 0.2])
    np.testing.assert_allclose(post[1], w / w.sum(), rtol=1e-12)
    np.testing.assert_allclose(post[0], [0.8, 0.2])


def test_deam_observer_normalised_divergence():
    p = _corridor_problem()
    t = Trajectory.from_cells([(2, 0), (3, 0), (4, 0)])
    post = DEAMObserver(p).posterior(t)
    # |Δ| = (4, 0) after two steps: d~ = -(|Δ| - min|Δ|) = (-4, 0)
    np.testing.assert_allclose(post[-1], [math.exp(-4) / (1 + math.exp(-4)), 1 / (1 + math.exp(-4))])
    np.testing.assert_allclose(DEAMObserver(p, temperature=2.0).posterior(t)[-1],
                               [math.exp(-2) / (1 + math.exp(-2)), 1 / (1 + math.exp(-2))])


def test_honest_paths_are_recognised_at_the_end():
    p = builtin_problem("standard-49")
    for g in range(p.n_goals):
        path = honest_path(p, goal=g)
        for obs in (AMObserver(p), DEAMObserver(p)):
            post = obs.posterior(path)
            assert post.shape == (len(path) + 1, p.n_goals)
            np.testing.assert_allclose(post.sum(axis=1), 1.0)
            assert int(post[-1].argmax()) == g
            assert obs.predict(path) == pytest.approx(post[-1])


@pytest.mark.parametrize("name", ["drl-13", "drl-21", "drl-13-c"])
def test_deams_observer_is_ams_at_beta_one_over_t(name):
    # Δ ≤ 0 makes −(|Δ| − min|Δ|) = Δ − max Δ: the same softmax as AM's βΔ with β = 1/T, uniform prior
    from planners import am_path

    p = builtin_problem(name)
    for t in (am_path(p), honest_path(p)):
        for temp in (1.0, 0.5, 3.0):
            np.testing.assert_allclose(DEAMObserver(p, temperature=temp).posterior(t),
                                       AMObserver(p, beta=1.0 / temp).posterior(t), atol=1e-12)
        assert np.abs(DEAMObserver(p).posterior(t) - AMObserver(p, beta=2.0).posterior(t)).max() > 1e-3


def test_cost_observers_take_their_rationality_in_the_name():
    from dpp.game.experiment import ExperimentConfig
    from dpp.game.registry import UnknownMethodError, cost_observer_settings, is_cost_observer, make_cost_observer
    from observers.masters_sardina import MastersSardinaObserver

    p = builtin_problem("drl-13")
    t = am_path(p)
    sharp = make_cost_observer("ms-minimal:beta=1", p)
    assert sharp.name == "ms-minimal:beta=1" and sharp.beta == 1.0
    assert np.allclose(sharp.posterior(t), MastersSardinaObserver(p, form="minimal", beta=1.0).posterior(t))
    assert not np.allclose(sharp.posterior(t), make_cost_observer("ms-minimal", p).posterior(t))
    assert np.allclose(make_cost_observer("am:beta=2", p).posterior(t), AMObserver(p, beta=2.0).posterior(t))
    assert np.allclose(make_cost_observer("deam:T=0.5", p).posterior(t), DEAMObserver(p, temperature=0.5).posterior(t))
    assert make_cost_observer("am", p).name == "am"
    assert cost_observer_settings("am") == ("am", {}) and is_cost_observer("ms-simple:beta=0.5")
    for bad, why in (("am:T=1", "takes beta"), ("deam:beta=1", "takes T"), ("am:beta=0", "positive"),
                     ("am:beta=nan", "positive"), ("ms-foo", "unknown observer"), ("am:beta", "KEY=VALUE")):
        with pytest.raises(UnknownMethodError, match=why):
            cost_observer_settings(bad)
        assert not is_cost_observer(bad)
    assert ExperimentConfig(observer="ms-minimal:beta=1").observer == "ms-minimal:beta=1"
    from dpp.errors import DPPError
    with pytest.raises(DPPError, match="unknown observer"):
        ExperimentConfig(observer="am:T=1")
