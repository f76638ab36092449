"""Cost-based observers: hand-computed cases and the literature's formulas."""

import math

import numpy as np
import pytest

from dpp import GridMap, Problem, Trajectory, builtin_problem
from observers import AMObserver, DEAMObserver
from planners import honest_path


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
