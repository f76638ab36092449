"""Exact cost-to-go fields (Dijkstra), Q-values and Q-differences for a set of goals.

The functions here validate their inputs and then call the Numba kernels of ``planners.kernels``,
which do no bounds checks.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from dpp.errors import InvalidProblemError
from dpp.grid import GridMap
from dpp.moves import SQRT2, move_costs
from dpp.problem import Problem
from dpp.trajectory import Trajectory

from . import kernels as K

__all__ = ["cost_to_go", "CostFields", "problem_fields"]


def _goal_indices(grid: GridMap, goals) -> np.ndarray:
    goals = list(goals)
    if not goals:
        raise InvalidProblemError("at least one goal is needed to compute cost-to-go fields")
    idx = np.empty(len(goals), dtype=np.int64)
    for i, g in enumerate(goals):
        if not grid.in_bounds(g):
            raise InvalidProblemError(f"goal {i} {tuple(g)} is outside the {grid.width} x {grid.height} map {grid.name!r}")
        if not grid.is_passable(g):
            raise InvalidProblemError(f"goal {i} {tuple(g)} is in a blocked cell of map {grid.name!r}")
        idx[i] = grid.index(g)
    return idx


def cost_to_go(
    grid: GridMap,
    goals,
    diagonal_cost: float = SQRT2,
    connectivity: int = 8,
    corner_cutting: bool = False,
) -> np.ndarray:
    """Exact cost-to-go of every cell to every goal (Dijkstra, float64).

    Parameters
    ----------
    grid : GridMap
    goals : sequence of (x, y)
    diagonal_cost : float
        Cost of a diagonal move (straight moves cost 1).
    connectivity : {4, 8}
    corner_cutting : bool
        Whether a diagonal move may pass a blocked orthogonal neighbour.

    Returns
    -------
    ndarray of float64, shape (len(goals), height, width)
        ``out[g, y, x]`` = cheapest cost from ``(x, y)`` to goal ``g``; ``inf`` where unreachable
        and in blocked cells.

    Raises
    ------
    InvalidProblemError
        A goal is out of bounds or blocked.

    Examples
    --------
    >>> from dpp import GridMap
    >>> d = cost_to_go(GridMap.from_string("...\\n...\\n..."), [(2, 2)], diagonal_cost=1.5)
    >>> float(d[0, 0, 0])
    3.0
    """
    targets = _goal_indices(grid, goals)
    pred = _pred_table(grid, connectivity, corner_cutting)
    out = np.empty((targets.size, grid.n_cells), dtype=np.float64)
    K.dijkstra_to_targets(pred, move_costs(diagonal_cost), targets, out)
    return out.reshape(targets.size, grid.height, grid.width)


def _pred_table(grid: GridMap, connectivity: int, corner_cutting: bool) -> np.ndarray:
    key = ("pred", int(connectivity), bool(corner_cutting))
    cache = grid.__dict__.setdefault("_nbr_cache", {})
    if key not in cache:
        pred = K.predecessor_table(grid.neighbours(connectivity, corner_cutting))
        pred.setflags(write=False)
        cache[key] = pred
    return cache[key]


@dataclass(frozen=True, eq=False)
class CostFields:
    """Cost-to-go fields of a problem's goals on the 8-connected, no-corner-cutting move graph.

    Attributes
    ----------
    grid : GridMap
    goals : tuple of (x, y)
    diagonal_cost : float
    dist : ndarray of float64, shape (G, N)
        Flat cost-to-go ``d_g(i)``, ``N = width * height``.

    Notes
    -----
    Values follow the AM convention up to a constant: ``V_g(s) = -d_g(s)`` and
    ``Q_g(s, a) = -c(s, a) - d_g(s')``, so the Q-difference ``V_g(s) - Q_g(s, a) = c(s, a) + d_g(s') - d_g(s)``
    is >= 0 and exactly 0 on optimal moves (snapped to multiples of 1e-6).
    """

    grid: GridMap
    goals: tuple
    diagonal_cost: float
    dist: np.ndarray

    @classmethod
    def compute(cls, grid: GridMap, goals, diagonal_cost: float = SQRT2) -> "CostFields":
        goals = tuple((int(g[0]), int(g[1])) for g in goals)
        d = cost_to_go(grid, goals, diagonal_cost).reshape(len(goals), grid.n_cells)
        d.setflags(write=False)
        return cls(grid, goals, float(diagonal_cost), d)

    @cached_property
    def nbr(self) -> np.ndarray:
        return self.grid.neighbours(8, False)

    @cached_property
    def costs(self) -> np.ndarray:
        return move_costs(self.diagonal_cost)

    @cached_property
    def edge_costs(self) -> np.ndarray:
        """The cost of every move at every cell, float64 (N, 8) (a read-only broadcast of :attr:`costs`): the
        per-node costs the walk kernels of :mod:`planners.kernels` take, as a road graph's edges give them."""
        return np.broadcast_to(self.costs, self.nbr.shape)

    @cached_property
    def goal_cells(self) -> np.ndarray:
        """Flat indices of the goals, shape (G,)."""
        return np.array([self.grid.index(g) for g in self.goals], dtype=np.int64)

    def field(self, goal: int) -> np.ndarray:
        """Cost-to-go to goal ``goal`` as a (height, width) array."""
        return self.dist[goal].reshape(self.grid.shape)

    def optimal_cost(self, start, goal: int) -> float:
        """Cost of an optimal path from ``start`` to goal ``goal``."""
        return float(self.dist[goal, self.grid.index(start)])

    def value(self, goal: int) -> np.ndarray:
        """V_g(s) = -d_g(s), flat shape (N,)."""
        return -self.dist[goal]

    def q_values(self, goal: int) -> np.ndarray:
        """Q_g(s, a) = -c(a) - d_g(s'), shape (N, 8); -inf for illegal moves."""
        return K.q_values(self.dist[goal], self.nbr, self.edge_costs)

    def q_differences(self, trajectory: Trajectory) -> np.ndarray:
        """Snapped Q-differences ``V_g(s_t) - Q_g(s_t, a_t)`` along a trajectory, shape (T, G).

        Raises
        ------
        InvalidTrajectoryError
            If the trajectory leaves the map or makes an illegal move.
        """
        trajectory.validate(self.grid)
        return K.q_differences_along(self.dist, self.costs, trajectory.flat(self.grid), trajectory.actions)

    def optimal_path(self, start, goal: int) -> Trajectory:
        """An optimal path from ``start`` to goal ``goal`` (ties to the lowest action index).

        Raises
        ------
        InvalidProblemError
            If ``start`` is out of bounds, blocked, or cannot reach the goal.
        """
        if not self.grid.is_passable(start):
            raise InvalidProblemError(f"start {tuple(start)} is outside the map or blocked")
        s = self.grid.index(start)
        if not np.isfinite(self.dist[goal, s]):
            raise InvalidProblemError(f"goal {goal} {self.goals[goal]} is unreachable from {tuple(start)}")
        flat = K.greedy_path(self.dist[goal], self.nbr, self.edge_costs, s, int(self.goal_cells[goal]), self.grid.n_cells)
        return Trajectory.from_flat(self.grid, flat)


_FIELD_CACHE: dict = {}


def problem_fields(problem: Problem) -> CostFields:
    """The cost fields of a problem's candidate goals (memoised per map, goal set and diagonal cost).

    Raises
    ------
    InvalidProblemError
        A problem of another domain (a continuous one's cost-to-go is :func:`dpp.continuous.problem_cost_to_go`).
    """
    if not isinstance(problem, Problem):
        raise InvalidProblemError(
            f"{problem.name or 'this problem'} is a {type(problem).__name__}, not a grid Problem: grid cost fields "
            f"do not apply; use its domain (dpp.domain.domain_of(problem).cost_to_go_along, or a planner)"
        )
    key = (id(problem.grid), problem.goals, problem.diagonal_cost)
    hit = _FIELD_CACHE.get(key)
    if hit is not None and hit[0] is problem.grid:
        return hit[1]
    fields = CostFields.compute(problem.grid, problem.goals, problem.diagonal_cost)
    if len(_FIELD_CACHE) > 64:
        _FIELD_CACHE.clear()
    _FIELD_CACHE[key] = (problem.grid, fields)
    return fields
