"""Shared pieces of the continuous planners: Q-differences, honest steps, polylines cut into steps.

Values follow the grid's convention (:mod:`planners.fields`) with the geodesic cost-to-go ``d_g`` of
:mod:`dpp.continuous.geodesic`: ``V_g(p) = -d_g(p)``, ``Q_g(p, a) = -|a| - d_g(p + a)``, so the
Q-difference of a step ``p -> p'`` is ``|p' - p| + d_g(p') - d_g(p) >= 0`` (the triangle inequality),
exactly 0 on a shortest path.  It is snapped to multiples of 1e-6 (the grid's ``SNAP``): the corners
sit ~1e-6 off the obstacles, so smaller differences are not meaningful, and AM's rule branches on
exact zeros.
"""

from __future__ import annotations

import math

import numpy as np

from dpp.continuous import ContinuousProblem, PointTrajectory, problem_cost_to_go
from dpp.errors import InvalidProblemError, InvalidTrajectoryError

__all__ = [
    "SNAP",
    "snap",
    "q_differences",
    "cut_polyline",
    "honest_polyline",
    "honest_step_count",
    "honest_step",
    "honest_next",
    "honest_targets",
    "headings",
    "check_trajectory",
]

#: Grid of the snapped Q-differences (map units).
SNAP = 1e-6


def snap(x):
    """Round to a multiple of :data:`SNAP`, elementwise; negative noise becomes 0."""
    return np.maximum(np.rint(np.asarray(x, dtype=np.float64) / SNAP) * SNAP, 0.0)


def check_trajectory(problem: ContinuousProblem, trajectory, from_start: bool = True) -> PointTrajectory:
    """The trajectory, validated: a :class:`PointTrajectory` legal in the problem's world, starting at
    its start (``from_start``; the Q-difference observers also read walks from other starts, as on the grid).

    Raises
    ------
    InvalidTrajectoryError
        Not a point trajectory, another start, or an illegal point or step.
    """
    if not isinstance(trajectory, PointTrajectory):
        raise InvalidTrajectoryError(
            f"a continuous problem takes a PointTrajectory, got {type(trajectory).__name__}; grid paths belong "
            f"to grid problems"
        )
    if from_start and np.hypot(*(trajectory.points[0] - np.asarray(problem.start))) > 1e-9:
        raise InvalidTrajectoryError(
            f"the trajectory starts at {trajectory.start} but the problem's start is {problem.start}; "
            f"observe trajectories of this problem only"
        )
    return trajectory.validate(problem.world, problem.step)


def q_differences(problem: ContinuousProblem, trajectory: PointTrajectory) -> np.ndarray:
    """Snapped Q-differences ``|p_{t+1} - p_t| + d_g(p_{t+1}) - d_g(p_t)`` along a trajectory, (T, G).

    ``inf`` for a goal unreachable from a point (never on the ``drl-N-c`` maps, whose free space is
    connected where their problems live).

    Raises
    ------
    InvalidTrajectoryError
        Not a point trajectory, or an illegal point or step (any start is accepted).
    """
    check_trajectory(problem, trajectory, from_start=False)
    d = trajectory.distances(problem_cost_to_go(problem))  # (T + 1, G); remembered by the planner that walked it
    with np.errstate(invalid="ignore"):
        qd = trajectory.step_lengths[:, None] + d[1:] - d[:-1]
    qd = np.where(np.isfinite(d[1:]), qd, np.inf)
    return snap(qd)


def cut_polyline(vertices, step: float) -> np.ndarray:
    """Cut a polyline into steps of at most ``step``: each leg into ``ceil(length / step)`` equal
    steps, every vertex kept (a step across a vertex that bends around a corner would cut it).

    Returns
    -------
    ndarray, shape (T + 1, 2)
    """
    v = np.asarray(vertices, dtype=np.float64)
    out = [v[:1]]
    for a, b in zip(v[:-1], v[1:]):
        length = math.hypot(*(b - a))
        if length <= 0:
            continue
        k = max(1, math.ceil(length / step - 1e-12))
        t = np.arange(1, k + 1)[:, None] / k
        seg = a + t * (b - a)
        seg[-1] = b  # the vertex exactly
        out.append(seg)
    return np.vstack(out)


def _memoised(store: dict, problem: ContinuousProblem, key: tuple, make):
    """``make()`` memoised in ``store`` under ``key`` for ``problem``'s world (the world object is kept
    beside the value and compared, so a new world with a recycled ``id`` misses)."""
    hit = store.get(key)
    if hit is not None and hit[0] is problem.world:
        return hit[1]
    value = make()
    if len(store) > 1024:
        store.clear()
    store[key] = (problem.world, value)
    return value


def honest_polyline(problem: ContinuousProblem, goal: int, start=None) -> np.ndarray:
    """The shortest polyline from ``start`` (default the problem's) to goal ``goal``, (k, 2), read-only.

    From the problem's own start it is memoised (the repeated game asks for it every episode)."""
    if start is not None:
        return problem_cost_to_go(problem).shortest_path(start, goal)

    def make():
        line = problem_cost_to_go(problem).shortest_path(problem.start, goal)
        line.flags.writeable = False
        return line

    return _memoised(_POLYLINES, problem, (id(problem.world), problem.start, problem.goals, int(goal)), make)


def honest_step_count(problem: ContinuousProblem, goal: int) -> int:
    """The number of steps of the honest walk from the problem's start to goal ``goal``
    (``len(cut_polyline(honest_polyline(problem, goal), problem.step)) - 1``, memoised)."""
    key = (id(problem.world), problem.start, problem.goals, int(goal), float(problem.step))
    return _memoised(_STEP_COUNTS, problem, key,
                     lambda: len(cut_polyline(honest_polyline(problem, goal), problem.step)) - 1)


#: Memos of the honest polylines and step counts from a problem's start (keyed like
#: :data:`planners.continuous.am._PATHS`).
_POLYLINES: dict = {}
_STEP_COUNTS: dict = {}


def honest_step(problem: ContinuousProblem, points, goal: int) -> np.ndarray:
    """The honest step from each point toward goal ``goal``: along the shortest path, at most the step
    length, never past the path's first vertex.  Shape (n, 2) of step vectors."""
    p = np.atleast_2d(np.asarray(points, dtype=np.float64))
    w = problem_cost_to_go(problem).first_waypoint(p, goal)
    delta = w - p
    length = np.hypot(*delta.T)
    scale = np.where(length > problem.step, problem.step / np.where(length > 0, length, 1.0), 1.0)
    return delta * scale[:, None]


def honest_next(problem: ContinuousProblem, point, goal: int) -> np.ndarray:
    """The point one honest step from ``point`` toward goal ``goal``, (2,): the path's first vertex
    itself (bit for bit) when it is within the step length, so that walks end exactly on their goal."""
    p = np.asarray(point, dtype=np.float64)
    w = problem_cost_to_go(problem).first_waypoint(p[None], goal)[0]
    length = math.hypot(*(w - p))
    if length <= problem.step:
        return w
    return p + (w - p) * (problem.step / length)


def honest_targets(problem: ContinuousProblem, point) -> np.ndarray:
    """:func:`honest_next` toward every goal at once, (G, 2) (one cost-to-go query)."""
    p = np.asarray(point, dtype=np.float64)
    w = problem_cost_to_go(problem).waypoints(p)
    delta = w - p
    length = np.hypot(*delta.T)
    far = length > problem.step
    out = w.copy()
    out[far] = p + delta[far] * (problem.step / length[far])[:, None]
    return out


def headings(n: int) -> np.ndarray:
    """``n`` unit vectors at angles ``2 pi k / n``, shape (n, 2) (k = 0: +x, then toward +y)."""
    if int(n) != n or n < 1:
        raise InvalidProblemError(f"the number of headings must be a positive integer, got {n!r}")
    a = 2 * np.pi * np.arange(int(n)) / int(n)
    return np.stack([np.cos(a), np.sin(a)], axis=1)
