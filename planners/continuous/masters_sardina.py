"""Masters & Sardina's deceptive strategies in the continuous domain: ds1 and ds2 carry over, ds3 and ds4 do not.

With the exact geodesic cost-to-go as ``optc`` (:mod:`planners.masters_sardina` for the grid):

* ``g*``: the fake goal nearest the real goal (smallest ``optc(g, rg)``, first on ties);
* rmp ``= (optc(g*, rg) + optc(s, rg) − optc(s, g*)) / 2``;
* ``costdif(g, n) = optc(n, g) − optc(s, g)`` (rounded to 3 decimals, halves away from zero); a point
  ``n`` is *truthful* iff it is not within the goal radius of a fake goal and
  ``costdif(g, n) > costdif(rg, n)`` for every fake ``g``;
* target ``t``: the point of the shortest path ``g* → rg`` at arc length ``optc(g*, rg) − rmp``, then
  stepped back along the path by the step length while it is truthful (the grid steps back a cell);
* **ds1** ``s → g* → rg`` and **ds2** ``s → t → rg``, each leg a shortest polyline cut into steps.

**ds3** (A* with the octile heuristic ×1.5 where the real goal is nearer) and **ds4** (A* that never
expands a truthful cell) are defined by the behaviour of a grid search, not by a path property: in the
plane ds3 has no search to bias, and ds4's "shortest path avoiding the truthful region" is bounded by
curves of equal cost difference, not by obstacle corners, so no visibility graph holds it.  They raise
:class:`~dpp.errors.PlanningError` on a continuous problem.
"""

from __future__ import annotations

import numpy as np

from dpp.continuous import ContinuousProblem, PointTrajectory, problem_cost_to_go
from dpp.errors import InvalidProblemError, PlanningError

from .am import GOAL_RADIUS
from .common import check_trajectory, cut_polyline

__all__ = ["continuous_ds_path", "continuous_cost_differences", "continuous_truthful_mask", "continuous_target", "CONTINUOUS_STRATEGIES"]

#: The strategies that carry over to the continuous domain.
CONTINUOUS_STRATEGIES = (1, 2)


def _round3(x):
    a = np.asarray(x, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        return np.sign(a) * np.floor(np.abs(a) * 1000.0 + 0.5) / 1000.0


def continuous_truthful_mask(problem: ContinuousProblem, points) -> np.ndarray:
    """Whether each point is truthful (see the module docstring), bool (n,)."""
    pts = np.atleast_2d(np.asarray(points, dtype=np.float64))
    ctg = problem_cost_to_go(problem)
    d = ctg.distance(pts)
    d0 = ctg.distance([problem.start])[0]
    cd = _round3(d - d0[None, :])
    rg = problem.true_goal
    fakes = [g for g in range(problem.n_goals) if g != rg]
    out = np.all(cd[:, fakes] > cd[:, [rg]], axis=1)
    goals = np.asarray(problem.goals)
    near_fake = np.zeros(len(pts), dtype=bool)
    for g in fakes:
        near_fake |= np.hypot(*(pts - goals[g]).T) <= GOAL_RADIUS
    return out & ~near_fake


def _nearest_fake(problem: ContinuousProblem) -> int:
    ctg = problem_cost_to_go(problem)
    rg = problem.true_goal
    d = ctg.distance(np.asarray(problem.goals))[:, rg]
    fakes = [g for g in range(problem.n_goals) if g != rg]
    return min(fakes, key=lambda g: (d[g], g))


def continuous_target(problem: ContinuousProblem) -> np.ndarray:
    """The last deceptive point ``t`` (see the module docstring), (2,)."""
    ctg = problem_cost_to_go(problem)
    rg = problem.true_goal
    gs = _nearest_fake(problem)
    goals = np.asarray(problem.goals)
    d_start = ctg.distance([problem.start])[0]
    d_gs_rg = float(ctg.distance(goals[gs][None])[0, rg])
    rmp = (d_gs_rg + d_start[rg] - d_start[gs]) / 2.0
    path = ctg.shortest_path(goals[gs], rg)
    seg = np.hypot(*np.diff(path, axis=0).T)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    want = min(max(d_gs_rg - rmp, 0.0), arc[-1])

    def at(s):
        k = int(np.clip(np.searchsorted(arc, s, side="right") - 1, 0, len(seg) - 1))
        f = 0.0 if seg[k] == 0 else (s - arc[k]) / seg[k]
        return path[k] + min(max(f, 0.0), 1.0) * (path[k + 1] - path[k])

    s = want
    t = at(s)
    while s > 0 and continuous_truthful_mask(problem, t[None])[0]:
        s = max(0.0, s - problem.step)
        t = at(s)
    return t


def continuous_ds_path(problem: ContinuousProblem, strategy: int) -> PointTrajectory:
    """ds1 or ds2 in the continuous domain (ds3 and ds4 raise: see the module docstring).

    Raises
    ------
    PlanningError
        ``strategy`` 3 or 4 (they do not carry over), or anything else than 1–4.
    """
    if strategy not in CONTINUOUS_STRATEGIES:
        raise PlanningError(
            f"Masters & Sardina ds{strategy} does not carry over to the continuous domain (ds3 biases a grid "
            f"A*, ds4 prunes truthful grid cells); use ds1 or ds2 on continuous problems"
        )
    ctg = problem_cost_to_go(problem)
    rg = problem.true_goal
    via = np.asarray(problem.goals[_nearest_fake(problem)]) if strategy == 1 else continuous_target(problem)
    from dpp.continuous import visibility_graph

    first = visibility_graph(problem.world).cost_to_go([via]).shortest_path(problem.start, 0)
    second = ctg.shortest_path(via, rg)
    pts = np.vstack([cut_polyline(first, problem.step), cut_polyline(second, problem.step)[1:]])
    return PointTrajectory.from_points(pts, {"truncated": False, "via": via.tolist(), "strategy": int(strategy)})


def continuous_cost_differences(problem: ContinuousProblem, trajectory: PointTrajectory | None, form: str) -> np.ndarray:
    """Δ on a continuous problem: ``minimal`` and ``simple`` from point queries of the geodesic
    cost-to-go (the observed walk is its own cheapest path through the observations, as on the grid).
    ``complex`` does not carry over: avoiding one observed point costs nothing in the plane (a point
    has no area), so ``optc(s0, ¬O, g) = optc(s0, g)`` and Ramírez–Geffner's form degenerates."""
    if form == "complex":
        raise InvalidProblemError(
            "the Ramírez–Geffner ('complex') form does not carry over to the continuous domain (avoiding an "
            "observed point is free in the plane); use 'simple' or 'minimal'"
        )
    if trajectory is None:
        return np.zeros((0, problem.n_goals))
    check_trajectory(problem, trajectory)
    d = problem_cost_to_go(problem).distance(trajectory.points)  # (T + 1, G)
    with np.errstate(invalid="ignore"):
        delta = d - d[:1]
        if form == "simple":
            delta = delta + trajectory.arc_length()[:, None]
    return delta
