"""The candidate routes of the anticipating agent on a weighted graph (:class:`GraphRouteLibrary`).

The graph domain's counterpart of :class:`learners.routes.RouteLibrary`, route for route: honest; AM;
AM with each fake goal alone as the decoy; DEAM and Masters & Sardina ds1–ds4 (also per decoy) where the
graph domain has them (:meth:`dpp.domain.Domain.deam_plan`, :meth:`~dpp.domain.Domain.ds_path`: a
strategy the domain does not have yet is simply absent); segments (the optimal walk a fraction of the
way to a fake goal, then optimally to the true goal); and waypoint routes (optimal legs start → w →
true goal through waypoint nodes ``w``: the nodes nearest to a lattice over the graph's bounding box, or
every ``⌈N / 100⌉``-th node of a graph without coordinates).  Only routes whose cost ratio is at most the
budget (default: AM's cost ratio) are kept, distinct by their nodes, in a fixed order (honest first).
"""

from __future__ import annotations

import math
from typing import Callable, Sequence

import numpy as np

from dpp.domain import domain_of
from dpp.errors import DPPError, PlanningError
from dpp.graphs import GraphProblem, GraphTrajectory
from dpp.graphs.problem import is_graph_problem
from planners import kernels as K
from planners.graph.fields import graph_cost_to_go, graph_fields, shortest_costs_from
from planners.graph.walks import graph_am_path, graph_honest_path, graph_optimal_walk

from .routes import SEGMENT_FRACTIONS, RouteLibrary

__all__ = ["GraphRouteLibrary", "waypoint_nodes"]


def waypoint_nodes(problem: GraphProblem, spacing: float = 0.0) -> list[int]:
    """The waypoint nodes of the waypoint routes (module docstring), no goal and not the start.

    Parameters
    ----------
    problem : GraphProblem
    spacing : float
        Lattice spacing in the graph's coordinate units; 0: a tenth of :attr:`dpp.graphs.RoadGraph.scale`
        (a 10 x 10 lattice over the larger side).  Negative: none.

    Returns
    -------
    list of int
        Node indices, ascending.
    """
    g = problem.graph
    if spacing < 0:
        return []
    skip = set(problem.goals) | {problem.start}
    if g.coords is None:
        step = max(1, math.ceil(g.n_nodes / 100))
        return [i for i in range(0, g.n_nodes, step) if i not in skip]
    x0, y0, x1, y1 = g.extent
    h = float(spacing) if spacing > 0 else g.scale / 10.0
    xs = np.arange(x0 + h / 2, x1 + h / 2, h)
    ys = np.arange(y0 + h / 2, y1 + h / 2, h)
    lattice = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
    nearest = np.argmin(((lattice[:, None, :] - g.coords[None, :, :]) ** 2).sum(axis=-1), axis=1)
    return sorted(set(int(i) for i in nearest) - skip)


class GraphRouteLibrary(RouteLibrary):
    """The candidate routes of one graph problem (and true goal), within a cost budget
    (:class:`learners.routes.RouteLibrary` on a graph; module docstring).

    Parameters
    ----------
    problem : GraphProblem
    routes : sequence of GraphTrajectory
        From the start to the true goal along the graph's edges.
    names : sequence of str
    budget : float
    am_cost_ratio : float
    """

    def __init__(self, problem: GraphProblem, routes: Sequence[GraphTrajectory], names: Sequence[str], budget: float,
                 am_cost_ratio: float = math.nan) -> None:
        if len(routes) != len(names) or not routes:
            raise DPPError("a GraphRouteLibrary needs one name per route and at least one route")
        self.problem = problem
        self.routes = [r.on(problem.graph) for r in routes]
        self.names = list(names)
        self.budget = float(budget)
        self.am_cost_ratio = float(am_cost_ratio)
        opt = graph_fields(problem).optimal_cost(problem.start, problem.true_goal)
        self.cost_ratios = np.array([r.cost() / opt for r in self.routes])

    @staticmethod
    def cache_key(problem: GraphProblem) -> tuple:
        """The identity of ``problem``'s graph, start, goals and true goal (the anticipating agent's cache key)."""
        return (id(problem.graph), problem.start, problem.goals, problem.true_goal)

    @classmethod
    def build(cls, problem: GraphProblem, budget: float | None = None, waypoint_spacing: float = 0) -> "GraphRouteLibrary":
        """Every candidate route of the module docstring whose cost ratio is at most ``budget``.

        Parameters
        ----------
        problem : GraphProblem
        budget : float, optional
            Cost-ratio budget (default: AM's cost ratio on ``problem``).
        waypoint_spacing : float
            :func:`waypoint_nodes`'s ``spacing`` (0: a 10 x 10 lattice; negative: no waypoint routes).

        Raises
        ------
        DPPError
            ``budget`` below 1, or no budget given where AM dead-ends (no default).
        """
        if not is_graph_problem(problem):
            raise DPPError(f"GraphRouteLibrary builds the routes of graph problems; {problem!r} is not one")
        f = graph_fields(problem)
        tg, start = problem.true_goal, problem.start
        opt = f.optimal_cost(start, tg)
        domain = domain_of(problem)
        try:
            am = graph_am_path(problem)
            # a walk costs at least C*: a ratio below 1 is the rounding of summing its edges in another order
            am_ratio = max(1.0, am.cost() / opt)
        except PlanningError:
            am, am_ratio = None, math.nan
        if budget is None and am is None:
            raise DPPError(f"AM dead-ends on {problem!r}, so its cost ratio cannot be the routes' budget; give a budget")
        budget = am_ratio if budget is None else float(budget)
        if not budget >= 1.0:
            raise DPPError(f"budget is a cost ratio and must be >= 1, got {budget}")
        out: list[tuple[str, GraphTrajectory]] = [("honest", graph_honest_path(problem))]
        if am is not None:
            out.append(("am", am))

        def attempt(name: str, make: Callable[[], GraphTrajectory]) -> None:
            try:
                out.append((name, make()))
            except PlanningError:  # a strategy the graph domain does not have (yet) is simply absent
                pass

        from planners.deam import DEAMPlanner  # the grid's planner class; it asks the domain

        attempt("deam", lambda: DEAMPlanner(mode="argmax", prune=0.0).plan(problem, np.random.default_rng(0)))
        for s in (1, 2, 3, 4):
            attempt(f"ds{s}", lambda s=s: domain.ds_path(problem, s))
        for g in range(problem.n_goals):
            if g == tg:
                continue
            pair = GraphProblem(problem.graph, start, (problem.goals[tg], problem.goals[g]), 0, problem.name)
            attempt(f"am/g{g}", lambda pair=pair: graph_am_path(pair))
            for s in (1, 2, 3, 4):
                attempt(f"ds{s}/g{g}", lambda pair=pair, s=s: domain.ds_path(pair, s))
            to_decoy = graph_optimal_walk(problem, g, start)
            for frac in SEGMENT_FRACTIONS:
                k = max(1, int(round(frac * (to_decoy.size - 1))))
                turn = int(to_decoy[k])
                walk = np.concatenate([to_decoy[: k + 1], graph_optimal_walk(problem, tg, turn)[1:]])
                out.append((f"via/g{g}@{frac:g}", problem.walk(walk)))
        if waypoint_spacing >= 0:
            out.extend(_waypoint_routes(problem, waypoint_nodes(problem, waypoint_spacing), budget * opt))

        routes, names, seen = [], [], set()
        goal = problem.goals[tg]
        for name, r in out:
            info = getattr(r, "info", {}) or {}
            v = np.asarray(r.vertices)
            if info.get("truncated") or v[-1] != goal or v[0] != start:
                continue
            if r.on(problem.graph).cost() > budget * opt * (1 + 1e-12) + 1e-9:
                continue
            if np.flatnonzero(v == goal)[0] != v.size - 1:  # reaches the true goal before its end
                continue
            key = v.tobytes()
            if key in seen:
                continue
            seen.add(key)
            routes.append(problem.walk(v))
            names.append(name)
        return cls(problem, routes, names, budget, am_ratio)


def _waypoint_routes(problem: GraphProblem, nodes: list[int], max_cost: float) -> list[tuple[str, GraphTrajectory]]:
    """Optimal legs start → w → true goal through the waypoint nodes ``w`` (cost at most ``max_cost``)."""
    if not nodes:
        return []
    f = graph_fields(problem)
    graph = problem.graph
    d_start = shortest_costs_from(graph, [problem.start])[0]
    d_goal = f.dist[problem.true_goal]
    pts = [w for w in nodes if np.isfinite(d_start[w]) and d_start[w] + d_goal[w] <= max_cost + 1e-9]
    if not pts:
        return []
    legs = graph_cost_to_go(graph, pts)  # one field per waypoint, followed from the start
    out = []
    for j, w in enumerate(pts):
        first = K.greedy_path(legs[j], f.nbr, f.edge_costs, problem.start, w, graph.n_nodes)
        walk = np.concatenate([first, graph_optimal_walk(problem, problem.true_goal, w)[1:]])
        out.append((f"via/{graph.plain_id(w)}", problem.walk(walk)))
    return out
