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

Each domain's tables are found by the domain's name (:attr:`dpp.domain.Domain.name`) in
:data:`WALK_TABLES` (:func:`walk_table_opener`); a new domain's environment side is a :class:`WalkTable`
subclass and its opener, added with :func:`register_walk_table` (the environment and its observation
space ask the table, so they need no change).  The continuous plane has none: its actions are not a
finite set of moves.

Every feature is bounded on a problem: :meth:`WalkTable.feature_bounds` gives the bounds the observation
space declares (the cell-only blocks: their least and largest value over the map; the cost walked: the
budget, which the action mask enforces; the divergence: the most any walk within the budget and the step
cap can accumulate).
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from dpp.domain import domain_of
from dpp.errors import DPPError
from dpp.graphs import GraphProblem
from planners.graph import graph_fields
from planners.kernels import SNAP

__all__ = ["WalkTable", "GridWalkTable", "GraphWalkTable", "WalkTables", "WALK_TABLES", "register_walk_table",
           "walk_table_opener", "graph_n_features"]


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
    position_key : str
        The observation's key of the position (``"cell"``, ``"node"``).
    """

    n_actions: int
    n_features: int
    start: int
    goal: int
    optimal_cost: float
    dist_true: np.ndarray
    legal: np.ndarray
    qdiff: np.ndarray
    position_key: str

    def position_space(self):
        """The Gymnasium space of the observation's position entry (:attr:`position_key`)."""
        raise NotImplementedError

    def position_value(self, s: int):
        """The observation's position entry at ``s`` (an element of :meth:`position_space`)."""
        raise NotImplementedError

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

    position_key = "cell"

    def __init__(self, features) -> None:
        self.features = features
        self.grid = features.problem.grid
        self.n_actions = 8
        self.n_features = features.n_features
        self.start, self.goal = features.start_flat, features.goal_flat
        self.optimal_cost = features.optimal_cost
        self.dist_true, self.legal, self.qdiff = features.dist_true, features.legal, features.qdiff
        self._costs = np.asarray(features.fields.costs, dtype=np.float64)

    def position_space(self):
        from gymnasium import spaces

        return spaces.MultiDiscrete([self.grid.width, self.grid.height])

    def position_value(self, s: int) -> np.ndarray:
        y, x = divmod(int(s), self.grid.width)
        return np.array([x, y], dtype=np.int64)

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

    position_key = "node"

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

    def position_space(self):
        from gymnasium import spaces

        return spaces.Discrete(self.graph.n_nodes)

    def position_value(self, s: int) -> np.int64:
        return np.int64(s)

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


def _grid_opener(problem) -> Callable[[object, int], WalkTable]:
    """The grid's tables: the learned agents' feature tables of each (start, true goal)."""
    from learners.features import FeatureCache  # the learners' tables, so a walk here is one of their MDP

    features = FeatureCache(problem)
    return lambda start, true_goal: GridWalkTable(features.get(start, true_goal))


def _graph_opener(problem: GraphProblem) -> Callable[[object, int], WalkTable]:
    """The graph's tables: the start-independent tables once per true goal, a walk table per start."""
    per_goal: dict[int, _GraphGoalTables] = {}

    def open_table(start, true_goal: int) -> WalkTable:
        g = per_goal.get(true_goal)
        if g is None:
            g = per_goal[true_goal] = _GraphGoalTables(problem, true_goal)
        return GraphWalkTable(problem, int(start), true_goal, g)

    return open_table


#: The walk tables of each domain by its name: ``opener(problem)`` returns ``open(start, true_goal)`` ->
#: :class:`WalkTable` (what the opener builds once per problem it keeps between calls).
WALK_TABLES: dict[str, Callable] = {"grid": _grid_opener, "graph": _graph_opener}


def register_walk_table(domain: str, opener: Callable) -> None:
    """Make ``opener`` (``opener(problem) -> open(start, true_goal) -> WalkTable``) the walk tables of the
    problems of the domain named ``domain``: what the environments need of a new domain."""
    WALK_TABLES[str(domain)] = opener


def walk_table_opener(problem) -> Callable[[object, int], WalkTable]:
    """``open(start, true_goal) -> WalkTable`` for ``problem``, from its domain's entry of :data:`WALK_TABLES`.

    Raises
    ------
    DPPError
        The problem's domain has no walk tables (e.g. the continuous plane), or no domain at all; the
        message names the problem and the fix.
    """
    name = domain_of(problem).name
    opener = WALK_TABLES.get(name)
    if opener is None:
        label = getattr(problem, "name", "") or type(problem).__name__
        raise DPPError(f"{label} is a problem of the {name} domain, which the environments do not walk (domains with "
                       f"walk tables: {', '.join(WALK_TABLES)}): use a problem of those domains, or register its tables "
                       f"with dpp.envs.tables.register_walk_table({name!r}, opener)")
    return opener(problem)


class WalkTables:
    """The :class:`WalkTable` of every (start, true goal) of one problem, built on first use by the problem's
    domain's opener (:func:`walk_table_opener`).

    Raises
    ------
    DPPError
        The problem's domain has no walk tables.
    """

    def __init__(self, problem) -> None:
        self.problem = problem
        self._open = walk_table_opener(problem)
        self._cache: dict = {}

    def get(self, start, true_goal: int) -> WalkTable:
        # a position as a hashable key whatever its shape: a node index, a cell (x, y)
        key = (tuple(np.atleast_1d(np.asarray(start)).tolist()), int(true_goal))
        hit = self._cache.get(key)
        if hit is None:
            hit = self._cache[key] = self._open(start, key[1])
        return hit
