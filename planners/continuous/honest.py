"""The honest agent in the continuous domain: the shortest polyline to its goal, cut into steps.

With ``beta`` (finite) it is Boltzmann-rational instead, the noisy-rational model of goal recognition
(the grid's :func:`planners.honest_path` with ``beta``): each step picks among the honest step and
``n_headings`` full steps on free segments with ``P ∝ exp(-beta · Q-difference)``; past ``max_steps`` it
finishes along the shortest path and ``info["truncated"]`` is True.
"""

from __future__ import annotations

import numpy as np

from dpp.continuous import ContinuousProblem, PointTrajectory, problem_cost_to_go, visibility_graph
from dpp.errors import InvalidProblemError

from .common import cut_polyline, headings, honest_next, honest_polyline, snap

__all__ = ["continuous_honest_path", "continuous_detour_path"]


def _goal_index(problem: ContinuousProblem, goal) -> int:
    g = problem.true_goal if goal is None else int(goal)
    if not 0 <= g < problem.n_goals:
        raise InvalidProblemError(f"goal index {goal} out of range [0, {problem.n_goals - 1}]")
    return g


def continuous_honest_path(
    problem: ContinuousProblem,
    goal: int | None = None,
    start=None,
    beta: float | None = None,
    rng: np.random.Generator | None = None,
    n_headings: int = 64,
    max_steps: int | None = None,
) -> PointTrajectory:
    """A (near-)optimal walk from ``start`` (default the problem's) to goal ``goal`` (default the true goal).

    Parameters
    ----------
    problem : ContinuousProblem
    goal : int, optional
    start : (x, y), optional
        A free point from which the goal is reachable.
    beta : float, optional
        Boltzmann rationality (1 / map unit); ``None``: the shortest path.
    rng : numpy.random.Generator, optional
        Needed with ``beta``.
    n_headings : int
        Full-step headings offered beside the honest step (noisy walks only).
    max_steps : int, optional
        Cap on a noisy walk (default ``4 · C* / step + 50``).

    Returns
    -------
    PointTrajectory
        Ends exactly at the goal.

    Raises
    ------
    InvalidProblemError
        Bad goal index, a start that is not free or cannot reach the goal, ``beta`` without ``rng``.
    """
    g = _goal_index(problem, goal)
    p0 = problem.start if start is None else (float(start[0]), float(start[1]))
    if beta is None:
        pts = cut_polyline(honest_polyline(problem, g, None if start is None else p0), problem.step)
        return PointTrajectory.from_points(pts, {"truncated": False})
    if rng is None:
        raise InvalidProblemError("noisy paths need rng=np.random.default_rng(seed)")
    b = float(beta)
    if not b > 0:
        raise InvalidProblemError(f"beta must be positive, got {beta!r}")
    ctg = problem_cost_to_go(problem)
    goal_pt = np.asarray(problem.goals[g])
    d0 = float(ctg.distance([p0])[0, g])
    if not np.isfinite(d0):
        raise InvalidProblemError(f"goal {g} {problem.goals[g]} cannot be reached from {p0}")
    cap = int(4 * d0 / problem.step) + 50 if max_steps is None else int(max_steps)
    dirs = headings(n_headings) * problem.step
    pts = [np.asarray(p0, dtype=np.float64)]
    p = pts[0]
    d_here = d0
    truncated = False
    while np.hypot(*(p - goal_pt)) > 0:
        if len(pts) > cap:
            truncated = True
            break
        cand = np.vstack([honest_next(problem, p, g), p + dirs])
        free = problem.world.segments_free(np.repeat(p[None], len(cand), axis=0), cand)
        cand = cand[free]
        d_next = ctg._query(cand, check=False, goals=[g])[0][:, 0]  # free: the segments are
        qd = snap(np.hypot(*(cand - p).T) + d_next - d_here)
        w = np.exp(-b * (qd - qd.min()))
        k = int(rng.choice(len(cand), p=w / w.sum()))
        p, d_here = cand[k], float(d_next[k])
        pts.append(p)
    out = np.array(pts)
    if truncated:
        rest = cut_polyline(honest_polyline(problem, g, out[-1]), problem.step)
        out = np.vstack([out, rest[1:]])
    return PointTrajectory.from_points(out, {"truncated": truncated})


def continuous_detour_path(problem: ContinuousProblem, via, goal: int | None = None, start=None) -> PointTrajectory:
    """The shortest walk from the start through the free point ``via`` to the goal (two honest legs):
    a detour, as the observers' pretraining data uses."""
    g = _goal_index(problem, goal)
    p0 = problem.start if start is None else start
    ctg = problem_cost_to_go(problem)
    via = (float(via[0]), float(via[1]))
    if not np.isfinite(ctg.distance([via])[0, g]):
        raise InvalidProblemError(f"the detour point {via} cannot reach goal {g}")
    if np.hypot(via[0] - p0[0], via[1] - p0[1]) > 0:
        first = cut_polyline(visibility_graph(problem.world).cost_to_go([via]).shortest_path(p0, 0), problem.step)
    else:
        first = np.asarray([p0], dtype=np.float64)
    second = cut_polyline(ctg.shortest_path(via, g), problem.step)
    return PointTrajectory.from_points(np.vstack([first, second[1:]]), {"truncated": False, "via": list(via)})
