"""Per-step features of point trajectories for the learned observer (the continuous domain).

The LSTM observer (:mod:`observers.lstm`) reads these through the continuous domain
(:meth:`dpp.domain.Domain.observer_features`); the feature groups keep their names and meaning:

``cell``      normalised ``(x, y)`` of the point ``p_i`` in [-1, 1] (2 numbers);
``move``      the step vector ``(p_i - p_{i-1}) / ℓ`` (ℓ the step length; 2 numbers, zero in row 0): the
              grid's one-hot of 8 moves becomes the continuous step itself;
``offsets``   ``(g - p_i) / S`` for every candidate goal, ``S = max(W, H)`` (2G);
``distance``  Euclidean distance from ``p_i`` to every goal / S (G);
``progress``  per-goal decrease of that distance over the last step / the step's length, in [-1, 1]
              (G; 0 in row 0 and after a zero-length step): the map-agnostic proxy of the Q-difference;
``costs``     geodesic cost-to-go to every goal / the largest one from the start (G; off by default, it
              hands the network the cost-based observers' own inputs).

The head's per-goal features (T + 1, G, 5) are the goal's normalised position (2), its offset (2) and
its Euclidean distance / S (1).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from dpp.continuous import ContinuousProblem, PointTrajectory, problem_cost_to_go
from dpp.errors import InvalidTrajectoryError, TrainingError

__all__ = ["ContinuousTables", "continuous_trajectory_features", "continuous_step_width"]

#: Width of each feature group per step (G: the number of goals).
_WIDTH = {"cell": 2, "move": 2, "offsets": 2, "distance": 1, "progress": 1, "costs": 1}


class ContinuousTables:
    """Constants of the features of one continuous problem (goals, scales, the cost-to-go scale)."""

    def __init__(self, problem: ContinuousProblem, need_costs: bool) -> None:
        self.problem = problem
        self.width, self.height = problem.world.width, problem.world.height
        self.goals = np.asarray(problem.goals, dtype=np.float64)
        self.scale = float(max(self.width, self.height))
        self.step = float(problem.step)
        self.cost_scale = None
        if need_costs:
            d0 = problem_cost_to_go(problem).distance([problem.start])[0]
            self.cost_scale = float(np.max(d0[np.isfinite(d0)])) or 1.0


def continuous_step_width(features: Sequence[str], n_goals: int) -> int:
    """Width F of the per-step feature rows of a continuous problem."""
    return sum(_WIDTH[f] * (n_goals if f in ("offsets", "distance", "progress", "costs") else 1) for f in features)


def continuous_trajectory_features(
    problem: ContinuousProblem, trajectory: PointTrajectory, features: Sequence[str], tables: ContinuousTables
) -> tuple[np.ndarray, np.ndarray]:
    """Per-step (T + 1, F) and per-goal (T + 1, G, 5) features, float32; row ``i`` uses points ``0..i``.

    Raises
    ------
    InvalidTrajectoryError
        Not a point trajectory, or a point outside the map.
    """
    from dpp.metrics import path_points

    if not isinstance(trajectory, PointTrajectory):
        raise InvalidTrajectoryError(
            f"a continuous problem's observer reads PointTrajectory walks, got {type(trajectory).__name__}"
        )
    xy = path_points(trajectory)
    inside = (xy[:, 0] > 0) & (xy[:, 0] < tables.width) & (xy[:, 1] > 0) & (xy[:, 1] < tables.height)
    if not inside.all():
        i = int(np.flatnonzero(~inside)[0])
        raise InvalidTrajectoryError(f"point {tuple(xy[i])} (index {i}) is outside the {tables.width} x {tables.height} map")
    n = xy.shape[0]
    s = tables.scale
    norm = np.stack([2.0 * xy[:, 0] / tables.width - 1.0, 2.0 * xy[:, 1] / tables.height - 1.0], axis=1)
    off = (tables.goals[None, :, :] - xy[:, None, :]) / s  # (n, G, 2)
    dist = np.hypot(off[..., 0], off[..., 1])  # (n, G), in units of S
    parts = []
    if "cell" in features:
        parts.append(norm)
    if "move" in features:
        mv = np.zeros((n, 2))
        mv[1:] = np.diff(xy, axis=0) / tables.step
        parts.append(mv)
    if "offsets" in features:
        parts.append(off.reshape(n, -1))
    if "distance" in features:
        parts.append(dist)
    if "progress" in features:
        prog = np.zeros_like(dist)
        if n > 1:
            length = np.hypot(*np.diff(xy, axis=0).T)
            ok = length > 0
            prog[1:][ok] = (dist[:-1][ok] - dist[1:][ok]) * s / length[ok, None]
        parts.append(np.clip(prog, -1.0, 1.0))
    if "costs" in features:
        if tables.cost_scale is None:
            raise TrainingError("the 'costs' feature needs the problem's cost-to-go")
        d = problem_cost_to_go(problem).distance(xy)
        parts.append(np.where(np.isfinite(d), d / tables.cost_scale, 1.5))
    step = np.concatenate(parts, axis=1).astype(np.float32)
    gpos = np.stack([2.0 * tables.goals[:, 0] / tables.width - 1.0, 2.0 * tables.goals[:, 1] / tables.height - 1.0], axis=1)
    goal = np.concatenate([np.broadcast_to(gpos[None], off.shape), off, dist[..., None]], axis=2).astype(np.float32)
    return step, goal
