"""The graph domain: walks along the out-edges of a weighted directed graph (:class:`dpp.graphs.GraphProblem`,
:class:`dpp.graphs.GraphTrajectory`).

Positions are node indices; costs are sums of edge weights (the graph's unit: metres on the shipped
roads); the cost-to-go is one CSR Numba Dijkstra per goal on the reversed graph
(:func:`planners.graph.graph_fields`); a node's actions are its out-edges, padded to the graph's largest
out-degree ``D`` (slot ``k`` is the ``k``-th out-edge by head index).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from dpp.domain import Domain
from dpp.errors import InvalidProblemError, PlanningError
from dpp.graphs import GraphProblem, GraphTrajectory

from ..graph.fields import graph_fields
from ..graph.masters_sardina import GRAPH_STRATEGIES, graph_cost_differences, graph_ds_path
from ..graph.walks import graph_am_path, graph_honest_path

__all__ = ["GraphDomain"]


class GraphDomain(Domain):
    """The :class:`~dpp.domain.Domain` of :class:`dpp.graphs.GraphProblem` (see :mod:`dpp.domain` for each method)."""

    name = "graph"
    trajectory_type = GraphTrajectory
    ds_strategies: tuple[int, ...] = GRAPH_STRATEGIES  # ds3 needs node coordinates (planners.graph.masters_sardina)
    pretrain_ignored = ("honest_spread",)

    def plain_position(self, position) -> int:
        return int(position)  # a node index (the shipped graphs' node ids are their indices)

    def map_entry(self, problem: GraphProblem) -> dict:
        g = problem.graph
        return {"map": g.name, "nodes": g.n_nodes, "edges": g.n_edges, "graph_sha1": g.sha1}

    def parameters(self, problem: GraphProblem) -> dict:
        return {}

    def parameter_mismatch(self, problem: GraphProblem, recorded: dict) -> str | None:
        return None

    def validate(self, problem: GraphProblem, trajectory: GraphTrajectory) -> None:
        trajectory.on(problem.graph).validate()

    def path_cost(self, problem: GraphProblem, trajectory: GraphTrajectory) -> float:
        return trajectory.on(problem.graph).cost()

    def moves(self, problem: GraphProblem, position, n_actions: int | None = None):
        nbr, cost = problem.graph.padded
        if n_actions not in (None, nbr.shape[1]):
            raise InvalidProblemError(f"a node of graph {problem.graph.name!r} has at most {nbr.shape[1]} out-edges "
                                      f"(its largest out-degree), not {n_actions} actions; leave n_actions out")
        row = nbr[int(position)]
        legal = row >= 0
        return np.where(legal, row, int(position)), legal, cost[int(position)].astype(np.float64)

    def optimal_cost(self, problem: GraphProblem, goal: int) -> float:
        return graph_fields(problem).optimal_cost(problem.start, int(goal))

    def step_cap(self, factor: float, optimal_cost: float, honest_steps: int) -> int:
        # edges have no unit length: cap by the honest walk's number of edges, as the plane does
        return max(1, int(math.ceil(factor * honest_steps - 1e-9)))

    def cost_to_go_along(self, problem: GraphProblem, trajectory: GraphTrajectory) -> np.ndarray:
        return graph_fields(problem).dist[:, trajectory.vertices].T

    def q_differences(self, problem: GraphProblem, trajectory: GraphTrajectory) -> np.ndarray:
        return graph_fields(problem).q_differences(trajectory)

    def cost_differences(self, problem: GraphProblem, trajectory: GraphTrajectory | None, form: str) -> np.ndarray:
        # every form carries over; 'complex' avoids the last observed node (one Dijkstra per distinct node)
        return graph_cost_differences(problem, trajectory, form)

    def honest_path(self, problem, goal=None, start=None, tie_break="first", beta=None, rng=None, max_steps=None):
        return graph_honest_path(problem, goal, start, tie_break, beta, rng, max_steps)

    def am_path(self, problem: GraphProblem, max_steps: int | None = None) -> GraphTrajectory:
        return graph_am_path(problem, max_steps)

    def deam_plan(self, planner, problem: GraphProblem, rng: np.random.Generator | None = None) -> GraphTrajectory:
        # the grid's kernels over the padded out-edges; a learned planner's tables are (G, N, D)
        return planner.plan_graph(problem, rng)

    def ds_path(self, problem: GraphProblem, strategy: int, plan=None) -> GraphTrajectory:
        return graph_ds_path(problem, strategy, plan)  # ds3 raises PlanningError on a graph without coordinates

    def observer_tables(self, problem: GraphProblem, need_costs: bool):
        raise PlanningError("the learned observer's features are not implemented on graphs yet")

    def observer_step_width(self, features: Sequence[str], n_goals: int) -> int:
        raise PlanningError("the learned observer's features are not implemented on graphs yet")

    def observer_features(self, problem, trajectory, features, tables):
        raise PlanningError("the learned observer's features are not implemented on graphs yet")

    def pretraining_walks(self, problem, config, rng, min_cost):
        raise PlanningError("the learned observer's pretraining walks are not implemented on graphs yet")
