"""The honest and AM walks on a weighted graph: the kernels of :mod:`planners.kernels` on the graph's padded
out-edges (the grid's 8 moves are a node's ``D = 8`` out-edge slots; here ``D`` is the largest out-degree)."""

from __future__ import annotations

import numpy as np

from dpp.errors import InvalidProblemError, PlanningError
from dpp.graphs import GraphProblem, GraphTrajectory

from .. import kernels as K
from .fields import graph_fields

__all__ = ["graph_honest_path", "graph_am_path", "graph_optimal_walk"]


def _start_index(problem: GraphProblem, start) -> int:
    s = problem.start if start is None else int(start)
    if not 0 <= s < problem.graph.n_nodes:
        raise InvalidProblemError(f"start node index {start} is outside 0..{problem.graph.n_nodes - 1} of graph "
                                  f"{problem.graph.name!r}")
    return s


def graph_optimal_walk(problem: GraphProblem, goal: int, start: int) -> np.ndarray:
    """Node indices of the optimal walk from ``start`` to goal ``goal`` (ties to the first out-edge slot)."""
    f = graph_fields(problem)
    return K.greedy_path(f.dist[goal], f.nbr, f.edge_costs, int(start), int(f.goal_cells[goal]), problem.graph.n_nodes)


def graph_honest_path(problem: GraphProblem, goal: int | None = None, start=None, tie_break: str = "first",
                      beta: float | None = None, rng: np.random.Generator | None = None,
                      max_steps: int | None = None) -> GraphTrajectory:
    """:func:`planners.honest_path` on a graph problem (the graph domain's
    :meth:`~dpp.domain.Domain.honest_path`): the optimal walk (ties to the lowest out-edge slot, i.e. the
    lowest head index), uniformly random among optimal out-edges (``tie_break="random"``), or
    Boltzmann-rational with ``beta`` (1 / cost unit: on metre-weighted roads ``beta`` is per metre), capped at
    ``max_steps`` (default ``4 N``) and finished optimally past it."""
    f = graph_fields(problem)
    g = problem.true_goal if goal is None else int(goal)
    if not 0 <= g < problem.n_goals:
        raise InvalidProblemError(f"goal index {goal} out of range [0, {problem.n_goals - 1}]")
    s = _start_index(problem, start)
    n = problem.graph.n_nodes
    if not np.isfinite(f.dist[g, s]):
        raise InvalidProblemError(f"goal {g} (node {problem.graph.plain_id(problem.goals[g])!r}) cannot be reached from "
                                  f"node {problem.graph.plain_id(s)!r}")
    if tie_break not in ("first", "random"):
        raise InvalidProblemError(f"tie_break must be 'first' or 'random', got {tie_break!r}")
    if tie_break == "first" and beta is None:
        return problem.walk(graph_optimal_walk(problem, g, s))
    if rng is None:
        raise InvalidProblemError("random tie-breaking and noisy paths need rng=np.random.default_rng(seed)")
    b = np.inf if beta is None else float(beta)
    if not b > 0:
        raise InvalidProblemError(f"beta must be positive, got {beta!r}")
    cap = 4 * n if max_steps is None else int(max_steps)
    walk = K.sample_path(f.dist[g], f.nbr, f.edge_costs, s, int(f.goal_cells[g]), b, rng.random(cap), cap)
    truncated = walk[-1] != f.goal_cells[g]
    if truncated:  # finish optimally so the walk still ends at its goal
        walk = np.concatenate([walk, graph_optimal_walk(problem, g, int(walk[-1]))[1:]])
    return problem.walk(walk, {"truncated": bool(truncated)})


def graph_am_path(problem: GraphProblem, max_steps: int | None = None) -> GraphTrajectory:
    """:func:`planners.am_path` on a graph problem: the AM rule of Liu et al. on out-edges (the grid's kernel,
    :func:`planners.kernels.am_walk`, which is graph-native: it reads only cost-to-go and out-edges).

    Raises
    ------
    PlanningError
        AM dead-ends (every out-edge that does not increase the true goal's cost-to-go leads to a visited
        node).
    """
    f = graph_fields(problem)
    n = problem.graph.n_nodes
    cap = n if max_steps is None else int(max_steps)
    walk, status = K.am_walk(f.dist, f.goal_cells, problem.true_goal, f.nbr, f.edge_costs, problem.start, cap)
    if status == 2:
        raise PlanningError(f"AM dead-ended at node {problem.graph.plain_id(int(walk[-1]))!r} on {problem!r}")
    truncated = status == 1
    if truncated:
        walk = np.concatenate([walk, graph_optimal_walk(problem, problem.true_goal, int(walk[-1]))[1:]])
    return problem.walk(walk, {"truncated": bool(truncated)})
