"""Exact cost-to-go fields and Q-differences on a weighted graph: one Numba Dijkstra (:func:`planners.kernels.csr_dijkstra`) per goal on the reversed CSR graph."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from dpp.errors import InvalidProblemError, InvalidTrajectoryError
from dpp.graphs import GraphProblem, GraphTrajectory, RoadGraph

from .. import kernels as K

__all__ = ["graph_cost_to_go", "shortest_costs_from", "GraphFields", "graph_fields"]


def _check_nodes(graph: RoadGraph, nodes, what: str) -> np.ndarray:
    idx = np.asarray(list(nodes), dtype=np.int64).reshape(-1)
    if idx.size == 0:
        raise InvalidProblemError(f"at least one {what} is needed to compute cost fields")
    bad = (idx < 0) | (idx >= graph.n_nodes)
    if bad.any():
        raise InvalidProblemError(f"{what} index {int(idx[bad][0])} is outside 0..{graph.n_nodes - 1} of graph {graph.name!r}")
    return idx


def graph_cost_to_go(graph: RoadGraph, goals) -> np.ndarray:
    """Exact cost-to-go of every node to every goal: float64 (G, N), ``out[g, i]`` the cheapest cost of a walk
    from node ``i`` to node ``goals[g]`` (indices), ``inf`` where none exists.

    Raises
    ------
    InvalidProblemError
        No goal, or a goal index outside the graph.

    Examples
    --------
    >>> from dpp.graphs import RoadGraph
    >>> g = RoadGraph.from_edges(3, [(0, 1, 2.0), (1, 2, 0.5), (0, 2, 3.0)])
    >>> graph_cost_to_go(g, [2]).tolist()
    [[2.5, 0.5, 0.0]]
    """
    targets = _check_nodes(graph, goals, "goal")
    indptr, heads, weights = graph.reverse
    out = np.empty((targets.size, graph.n_nodes), dtype=np.float64)
    return K.csr_dijkstra(indptr, heads, weights, targets, out)


def shortest_costs_from(graph: RoadGraph, sources) -> np.ndarray:
    """Cheapest cost from each source to every node (forward edges): float64 (S, N)."""
    srcs = _check_nodes(graph, sources, "source")
    out = np.empty((srcs.size, graph.n_nodes), dtype=np.float64)
    return K.csr_dijkstra(graph.indptr, graph.heads, graph.weights, srcs, out)


@dataclass(frozen=True, eq=False)
class GraphFields:
    """Cost-to-go fields of a problem's goals on its graph, in the kernels' encoding (:mod:`planners.kernels`).

    Attributes
    ----------
    graph : RoadGraph
    goals : tuple of int
        Goal node indices.
    dist : ndarray of float64, shape (G, N)
        ``d_g(i)``.
    """

    graph: RoadGraph
    goals: tuple
    dist: np.ndarray

    @classmethod
    def compute(cls, graph: RoadGraph, goals) -> "GraphFields":
        goals = tuple(int(g) for g in goals)
        d = graph_cost_to_go(graph, goals)
        d.setflags(write=False)
        return cls(graph, goals, d)

    @property
    def nbr(self) -> np.ndarray:
        """Out-edges padded to the largest out-degree, int64 (N, D), -1 where none."""
        return self.graph.padded[0]

    @property
    def edge_costs(self) -> np.ndarray:
        """Their weights, float64 (N, D)."""
        return self.graph.padded[1]

    @cached_property
    def goal_cells(self) -> np.ndarray:
        """The goal node indices, int64 (G,) (the kernels' name)."""
        return np.array(self.goals, dtype=np.int64)

    def optimal_cost(self, start: int, goal: int) -> float:
        return float(self.dist[goal, int(start)])

    def q_differences_at(self, node: int) -> np.ndarray:
        """``c(s, a) + d_g(s') - d_g(s)`` of every out-edge slot at ``node`` for every goal, snapped to 1e-6:
        float64 (D, G), ``inf`` on padding slots and where ``g`` is unreachable."""
        nbr, cost = self.nbr[node], self.edge_costs[node]
        ok = nbr >= 0
        with np.errstate(invalid="ignore"):
            q = cost[:, None] + self.dist[:, np.where(ok, nbr, 0)].T - self.dist[:, node][None, :]
        q = np.rint(q * K.SNAP) / K.SNAP
        q[~ok] = np.inf
        return np.where(np.isnan(q), np.inf, q)

    def q_differences(self, trajectory: GraphTrajectory) -> np.ndarray:
        """Snapped Q-differences ``V_g(s_t) - Q_g(s_t, a_t)`` along a walk, float64 (T, G) (``inf`` where a step
        leaves the region from which ``g`` is reachable).

        Raises
        ------
        InvalidTrajectoryError
            A step that follows no edge.
        """
        w = self.graph.edge_weights(trajectory.vertices[:-1], trajectory.vertices[1:])
        if np.isnan(w).any():
            t = int(np.flatnonzero(np.isnan(w))[0])
            raise InvalidTrajectoryError(f"step {t} of the walk follows no edge of graph {self.graph.name!r}")
        v = trajectory.vertices
        ds, dsp = self.dist[:, v[:-1]].T, self.dist[:, v[1:]].T
        with np.errstate(invalid="ignore"):
            q = np.rint((w[:, None] + dsp - ds) * K.SNAP) / K.SNAP
        return np.where(np.isinf(ds) | np.isinf(dsp), np.inf, q)


_FIELD_CACHE: dict = {}


def graph_fields(problem: GraphProblem) -> GraphFields:
    """The cost fields of a graph problem's candidate goals (memoised per graph and goal set).

    Raises
    ------
    InvalidProblemError
        ``problem`` is not a graph problem.
    """
    if not isinstance(problem, GraphProblem):
        raise InvalidProblemError(f"{type(problem).__name__} is not a GraphProblem: graph cost fields do not apply; "
                                  f"use dpp.domain.domain_of(problem)")
    key = (id(problem.graph), problem.goals)
    hit = _FIELD_CACHE.get(key)
    if hit is not None and hit[0] is problem.graph:
        return hit[1]
    f = GraphFields.compute(problem.graph, problem.goals)
    if len(_FIELD_CACHE) > 64:
        _FIELD_CACHE.clear()
    _FIELD_CACHE[key] = (problem.graph, f)
    return f
