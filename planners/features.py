"""The learned observer's per-step features of grid trajectories (the grid domain's part of
:meth:`dpp.domain.Domain.observer_features`; pure numpy, so it lives beside the cost fields it reads).

The groups (see :mod:`observers.lstm`): ``cell`` normalised ``(x, y)`` in [-1, 1] (2); ``move`` one-hot of
the 8 moves (8, zero in row 0); ``offsets`` ``(g - s) / S`` per goal, ``S = max(W, H) - 1`` (2G);
``distance`` the octile distance to every goal / S (G); ``progress`` its decrease over the last move / the
move's cost (G); ``costs`` the cost-to-go / its largest finite value (G).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from dpp.errors import InvalidTrajectoryError, TrainingError
from dpp.moves import move_costs
from dpp.problem import Problem
from dpp.trajectory import Trajectory

from .fields import problem_fields

__all__ = ["GridFeatureTables", "grid_trajectory_features", "grid_step_width"]


class GridFeatureTables:
    """Constants of the features of one problem (goal array, scales, normalised cost-to-go)."""

    def __init__(self, problem: Problem, need_costs: bool) -> None:
        g = problem.grid
        self.width, self.height = g.width, g.height
        self.goals = np.asarray(problem.goals, dtype=np.float64)  # (G, 2) of (x, y)
        self.scale = float(max(g.width, g.height) - 1) or 1.0
        self.diag_extra = float(problem.diagonal_cost) - 1.0
        self.step_cost = move_costs(problem.diagonal_cost)
        self.passable = g.passable
        self.costs = None
        if need_costs:
            d = problem_fields(problem).dist
            finite = np.isfinite(d)
            top = float(d[finite].max()) if finite.any() else 1.0
            self.costs = np.where(finite, d / (top or 1.0), 1.5).astype(np.float32)  # (G, N)


def _octile(dx: np.ndarray, dy: np.ndarray, diag_extra: float) -> np.ndarray:
    ax, ay = np.abs(dx), np.abs(dy)
    return np.maximum(ax, ay) + diag_extra * np.minimum(ax, ay)


def _check_cells(tables: GridFeatureTables, cells: np.ndarray, actions: np.ndarray | None = None) -> None:
    if cells.ndim != 2 or cells.shape[1] != 2 or cells.shape[0] < 1:
        raise InvalidTrajectoryError(f"a trajectory's cells must be a non-empty (T + 1, 2) array, got {cells.shape}")
    x, y = cells[:, 0], cells[:, 1]
    inside = (x >= 0) & (x < tables.width) & (y >= 0) & (y < tables.height)
    if not inside.all():
        i = int(np.flatnonzero(~inside)[0])
        raise InvalidTrajectoryError(
            f"cell {tuple(int(v) for v in cells[i])} (index {i}) is outside the {tables.width} x {tables.height} map"
        )
    ok = tables.passable[y, x]
    if not ok.all():
        i = int(np.flatnonzero(~ok)[0])
        raise InvalidTrajectoryError(f"cell {tuple(int(v) for v in cells[i])} (index {i}) is blocked")


def grid_trajectory_features(
    problem: Problem, trajectory: Trajectory, features: Sequence[str], tables: GridFeatureTables
) -> tuple[np.ndarray, np.ndarray]:
    """Per-step and per-goal features of a trajectory.

    Parameters
    ----------
    problem : Problem
        Gives the map size and the candidate goals.
    trajectory : Trajectory
        T moves, T + 1 cells.
    features : sequence of str
        Feature groups (see the module docstring), in any order; the output follows
        :data:`observers.lstm.FEATURE_GROUPS` order.
    tables : GridFeatureTables
        The problem's constants.

    Returns
    -------
    step : ndarray of float32, shape (T + 1, F)
        Row ``i`` depends only on cells ``0..i``.
    goal : ndarray of float32, shape (T + 1, G, 5)
        Per goal: normalised goal position (2), offset from the cell (2), octile distance (1).

    Raises
    ------
    InvalidTrajectoryError
        A cell outside the map or blocked.
    """
    cells = np.asarray(trajectory.cells, dtype=np.int64)
    _check_cells(tables, cells)
    n = cells.shape[0]
    s = tables.scale
    xy = cells.astype(np.float64)
    parts = []
    norm = np.stack(
        [2.0 * xy[:, 0] / max(tables.width - 1, 1) - 1.0, 2.0 * xy[:, 1] / max(tables.height - 1, 1) - 1.0], axis=1
    )
    off = (tables.goals[None, :, :] - xy[:, None, :]) / s  # (n, G, 2)
    dist = _octile(off[..., 0] * s, off[..., 1] * s, tables.diag_extra)  # (n, G) in cost units
    if "cell" in features:
        parts.append(norm)
    if "move" in features:
        mv = np.zeros((n, 8))
        if n > 1:
            mv[np.arange(1, n), np.asarray(trajectory.actions, dtype=np.int64)] = 1.0
        parts.append(mv)
    if "offsets" in features:
        parts.append(off.reshape(n, -1))
    if "distance" in features:
        parts.append(dist / s)
    if "progress" in features:
        prog = np.zeros_like(dist)
        if n > 1:
            c = tables.step_cost[np.asarray(trajectory.actions, dtype=np.int64)]
            prog[1:] = (dist[:-1] - dist[1:]) / c[:, None]
        parts.append(prog)
    if "costs" in features:
        if tables.costs is None:
            raise TrainingError("the 'costs' feature needs the problem's cost fields")
        flat = cells[:, 1] * tables.width + cells[:, 0]
        parts.append(tables.costs[:, flat].T.astype(np.float64))
    step = np.concatenate(parts, axis=1).astype(np.float32)
    gpos = np.stack(
        [2.0 * tables.goals[:, 0] / max(tables.width - 1, 1) - 1.0, 2.0 * tables.goals[:, 1] / max(tables.height - 1, 1) - 1.0],
        axis=1,
    )
    goal = np.concatenate(
        [np.broadcast_to(gpos[None], off.shape), off, (dist / s)[..., None]], axis=2
    ).astype(np.float32)
    return step, goal


def grid_step_width(features: Sequence[str], n_goals: int) -> int:
    """Width F of the per-step feature rows of a grid problem."""
    per = {"cell": 2, "move": 8, "offsets": 2 * n_goals, "distance": n_goals, "progress": n_goals, "costs": n_goals}
    return sum(per[f] for f in features)
