"""What an environment's walk reads at every step, per domain: the moves, their costs, the mask's inputs and
the observation, for a grid problem and for a graph problem.

An environment (:mod:`dpp.envs.rdpp`) opens one :class:`WalkTable` per (start, true goal) and walks on it;
nothing in the environment asks which domain a problem is in.  A table's *position* is an int: a grid
cell's flat index ``y · W + x``, or a graph node's index.

Grid (:class:`GridWalkTable`)
    ``D = 8`` actions, the moves of :data:`dpp.moves.MOVES`; the features are the learned agents'
    (:mod:`learners.features`, ``F = 11 + 10 G``), read from the same tables, so a walk in the environment
    is a walk of the learners' MDP.
Graph (:class:`GraphWalkTable`)
    ``D`` = the graph's largest out-degree, action ``k`` at node ``i`` is its ``k``-th out-edge by head
    index (:attr:`dpp.graphs.RoadGraph.padded`; a slot beyond a node's out-degree is never allowed).  The
    features, ``F = 3 + 2 G + D (G + 1)``, in this order (goal blocks true goal first, then the fake goals
    in index order):

    ===============  =====  ======================================================================
    block            size   value
    ===============  =====  ======================================================================
    position         2      ``(x - x_min) / L``, ``(y - y_min) / L`` of the node's coordinates, ``L``
                            the larger side of their bounding box (:attr:`RoadGraph.scale`); 0, 0 on
                            a graph without coordinates
    cost-to-go       G      ``d_g(s) / d_g(s_0)`` (0 where ``g`` is unreachable)
    Q-differences    D G    ``c(s, a) + d_g(s') - d_g(s)`` of each out-edge slot for each goal,
                            snapped to 1e-6 as the AM observer's, over the graph's mean edge weight
                            ``c̄`` (a detour of one typical edge reads about 1); 0 on an empty slot
    legal moves      D      1 for a slot that exists and keeps the true goal reachable, else 0
    cost walked      1      ``cost so far / C*``
    divergence       G      ``Σ_t [c + d_g(s_{t+1}) - d_g(s_t)] / C*`` along the walk so far
    ===============  =====  ======================================================================

Every feature is bounded on a problem: :meth:`WalkTable.feature_bounds` gives the bounds the observation
space declares (the cell-only blocks: their least and largest value over the map; the cost walked: the
budget, which the action mask enforces; the divergence: the most any walk within the budget and the step
cap can accumulate).
"""

from __future__ import annotations

import math

import numpy as np

from dpp.graphs import GraphProblem
from planners.graph import graph_fields
from planners.kernels import SNAP

__all__ = ["WalkTable", "GridWalkTable", "GraphWalkTable", "WalkTables", "graph_n_features"]


def graph_n_features(n_goals: int, n_actions: int) -> int:
    """Length of a graph state's feature vector: ``3 + 2 G + D (G + 1)``."""
    return 3 + 2 * int(n_goals) + int(n_actions) * (int(n_goals) + 1)


class WalkTable:
    """The interface (see the module docstring); attributes set by the subclasses.

    Attributes
    ----------
    n_actions : int
        ``D``.
    n_features : int
        ``F``.
    start, goal : int
        The walk's start and the true goal's position.
    optimal_cost : float
        ``C* = d_{G*}(s_0)``, in the domain's cost unit.
    dist_true : ndarray of float64, shape (N,)
        The true goal's cost-to-go (``inf`` where unreachable).
    legal : ndarray of bool, shape (N, D)
        The moves that exist and keep the true goal reachable.
    qdiff : ndarray of float64, shape (N, D, G)
        The snapped Q-differences in feature goal order (0 on a move that is not legal).
    """

    n_actions: int
    n_features: int
    start: int
    goal: int
    optimal_cost: float
    dist_true: np.ndarray
    legal: np.ndarray
    qdiff: np.ndarray

    def next_positions(self, s: int) -> np.ndarray:
        """Where each action leads from ``s``, int64 (D,), -1 where there is no move."""
        raise NotImplementedError

    def move_costs(self, s: int) -> np.ndarray:
        """The cost of each action at ``s``, float64 (D,) (0 where there is no move)."""
        raise NotImplementedError

    def state(self, s: int, walked: float, divergence: np.ndarray) -> np.ndarray:
        """The feature vector at ``s`` after walking cost ``walked`` with accumulated Q-differences
        ``divergence`` ((G,), feature order), float32 (F,)."""
        raise NotImplementedError

    def static_rows(self) -> np.ndarray:
        """The cell-only feature blocks of every position, float64 (N, F - 1 - G)."""
        raise NotImplementedError

    def trajectory(self, positions):
        """The domain's trajectory through ``positions`` (ints)."""
        raise NotImplementedError

    def feature_bounds(self, budget: float, step_cap: int) -> tuple[np.ndarray, np.ndarray]:
        """``(low, high)``, float32 (F,): bounds of every feature on any walk the environment allows
        (within ``budget · C*`` and ``step_cap`` moves).

        The cost walked never exceeds the budget (the mask keeps ``walked + c + d_{G*}(s') <= budget ·
        C*``); each divergence is a sum of non-negative snapped Q-differences, at most the largest one
        times the most moves a walk can make (the step cap, and the budget over the cheapest move).  A feature that is constant on the problem gets ``[v, v + 1]``.
        """
        rows = self.static_rows()
        reach = np.isfinite(self.dist_true)
        rows = rows[reach] if reach.any() else rows
        q = self.qdiff.reshape(-1, self.qdiff.shape[-1])
        cheapest = self._cheapest_move()
        moves = min(int(step_cap), int(math.floor(budget * self.optimal_cost / cheapest + 1e-9)) + 1)
        low = np.zeros(self.n_features, dtype=np.float64)
        high = np.empty(self.n_features, dtype=np.float64)
        k = rows.shape[1]
        low[:k] = np.minimum(rows.min(axis=0), 0.0)
        high[:k] = rows.max(axis=0)
        high[k] = budget * (1.0 + 1e-9)
        high[k + 1:] = q.max(axis=0) * moves / self.optimal_cost * (1.0 + 1e-6) + 1e-6
        # a feature that is constant on this problem (e.g. a slot no node has) gets [v, v + 1], a valid bound
        # that is not degenerate (Gymnasium warns of a box whose low equals its high)
        high = np.where(high > low, high, low + 1.0)
        # float32 casts are monotone, so a feature cast from a float64 <= high stays <= high
        return low.astype(np.float32), high.astype(np.float32)

    def _cheapest_move(self) -> float:
        """The least cost of any move (the divergence bound counts moves by it)."""
        raise NotImplementedError


class GridWalkTable(WalkTable):
    """A grid problem's walk, on the learned agents' feature tables (:class:`learners.features.StateFeatures`)."""

    def __init__(self, features) -> None:
        self.features = features
        self.grid = features.problem.grid
        self.n_actions = 8
        self.n_features = features.n_features
        self.start, self.goal = features.start_flat, features.goal_flat
        self.optimal_cost = features.optimal_cost
        self.dist_true, self.legal, self.qdiff = features.dist_true, features.legal, features.qdiff
        self._costs = np.asarray(features.fields.costs, dtype=np.float64)

    def next_positions(self, s: int) -> np.ndarray:
        return self.features.fields.nbr[s]

    def move_costs(self, s: int) -> np.ndarray:
        return self._costs

    def state(self, s: int, walked: float, divergence: np.ndarray) -> np.ndarray:
        return self.features.state(s, walked, divergence)

    def static_rows(self) -> np.ndarray:
        return self.features.static(np.arange(self.grid.n_cells))

    def trajectory(self, positions):
        from dpp.trajectory import Trajectory

        return Trajectory.from_flat(self.grid, np.asarray(positions, dtype=np.int64))

    def _cheapest_move(self) -> float:
        return float(self._costs.min())


def _snap(x: np.ndarray) -> np.ndarray:
    return np.rint(x * SNAP) / SNAP


class _GraphGoalTables:
    """The start-independent tables of one true goal on a graph problem."""

    def __init__(self, problem: GraphProblem, true_goal: int) -> None:
        f = graph_fields(problem)
        g_count = problem.n_goals
        self.order = np.array([true_goal] + [g for g in range(g_count) if g != true_goal], dtype=np.int64)
        dist = f.dist[self.order]  # (G, N), feature order
        self.dist_true = f.dist[true_goal]
        nbr, cost = f.nbr, f.edge_costs
        finite = np.isfinite(dist)
        self.dist = np.where(finite, dist, 0.0)
        nxt = np.where(nbr >= 0, nbr, 0)
        self.legal = (nbr >= 0) & np.isfinite(self.dist_true[nxt]) & np.isfinite(self.dist_true)[:, None]
        with np.errstate(invalid="ignore"):
            q = cost[:, :, None] + self.dist.T[nxt] - self.dist.T[:, None, :]  # (N, D, G)
        ok = self.legal[:, :, None] & finite.T[nxt] & finite.T[:, None, :]
        self.qdiff = np.where(ok, _snap(q), 0.0)
        graph = problem.graph
        if graph.coords is not None:
            x0, y0, _, _ = graph.extent
            self.xy = (graph.coords - np.array([x0, y0])) / graph.scale
        else:
            self.xy = np.zeros((graph.n_nodes, 2))
        self.mean_edge = float(graph.weights.mean()) if graph.n_edges else 1.0


class GraphWalkTable(WalkTable):
    """A graph problem's walk (module docstring: the actions are out-edge slots, the features the table's)."""

    def __init__(self, problem: GraphProblem, start: int, true_goal: int, tables: _GraphGoalTables) -> None:
        self.problem = problem
        self.graph = problem.graph
        self._t = tables
        self._nbr, self._cost = self.graph.padded
        self.n_actions = int(self._nbr.shape[1])
        g = problem.n_goals
        self.n_goals = g
        self.n_features = graph_n_features(g, self.n_actions)
        self.start, self.goal = int(start), int(problem.goals[true_goal])
        self.dist_true, self.legal, self.qdiff = tables.dist_true, tables.legal, tables.qdiff
        self.optimal_cost = float(self.dist_true[self.start])
        if not (math.isfinite(self.optimal_cost) and self.optimal_cost > 0):
            raise ValueError(f"the true goal {true_goal} cannot be reached from node {self.graph.plain_id(self.start)!r}")
        d0 = tables.dist[:, self.start]
        self._ctg_scale = 1.0 / np.where(d0 > 0, d0, 1.0)

    def next_positions(self, s: int) -> np.ndarray:
        return self._nbr[s]

    def move_costs(self, s: int) -> np.ndarray:
        return self._cost[s]

    def _static(self, s) -> np.ndarray:
        t = self._t
        s = np.atleast_1d(np.asarray(s, dtype=np.int64))
        n, d, g = s.size, self.n_actions, self.n_goals
        return np.concatenate([t.xy[s], t.dist[:, s].T * self._ctg_scale, (t.qdiff[s] / t.mean_edge).reshape(n, d * g),
                               t.legal[s].astype(np.float64)], axis=1)

    def state(self, s: int, walked: float, divergence: np.ndarray) -> np.ndarray:
        out = np.empty(self.n_features, dtype=np.float32)
        k = self.n_features - 1 - self.n_goals
        out[:k] = self._static(s)[0]
        out[k] = walked / self.optimal_cost
        out[k + 1:] = np.asarray(divergence) / self.optimal_cost
        return out

    def static_rows(self) -> np.ndarray:
        return self._static(np.arange(self.graph.n_nodes))

    def trajectory(self, positions):
        return self.problem.walk(np.asarray(positions, dtype=np.int64))

    def _cheapest_move(self) -> float:
        return float(self.graph.weights.min())


class WalkTables:
    """The :class:`WalkTable` of every (start, true goal) of one problem, built on first use (the
    start-independent tables once per true goal)."""

    def __init__(self, problem) -> None:
        self.problem = problem
        self._graph = isinstance(problem, GraphProblem)
        self._cache: dict = {}
        if not self._graph:
            from learners.features import FeatureCache

            self._features = FeatureCache(problem)
        self._goal_tables: dict[int, _GraphGoalTables] = {}

    def get(self, start, true_goal: int) -> WalkTable:
        key = (start if self._graph else tuple(start), int(true_goal))
        hit = self._cache.get(key)
        if hit is None:
            if self._graph:
                g = self._goal_tables.get(key[1])
                if g is None:
                    g = self._goal_tables[key[1]] = _GraphGoalTables(self.problem, key[1])
                hit = GraphWalkTable(self.problem, int(start), key[1], g)
            else:
                hit = GridWalkTable(self._features.get(start, key[1]))
            self._cache[key] = hit
        return hit
