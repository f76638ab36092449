"""The graph domain: walks along the out-edges of a weighted directed graph (:class:`dpp.graphs.GraphProblem`,
:class:`dpp.graphs.GraphTrajectory`).

Positions are node indices; costs are sums of edge weights (the graph's unit: metres on the shipped
roads); the cost-to-go is one CSR Numba Dijkstra per goal on the reversed graph
(:func:`planners.graph.graph_fields`); a node's actions are its out-edges, padded to the graph's largest
out-degree ``D`` (slot ``k`` is the ``k``-th out-edge by head index).
"""

from __future__ import annotations

import hashlib
import math
from typing import Sequence

import numpy as np

from dpp.domain import Domain
from dpp.errors import InvalidProblemError, TrainingError
from dpp.graphs import GraphProblem, GraphTrajectory

from ..graph.features import (GRAPH_FEATURE_GROUPS, GraphFeatureTables, graph_size_scale, graph_step_width,
                              graph_trajectory_features)
from ..graph.fields import graph_fields
from ..graph.masters_sardina import (GRAPH_STRATEGIES, graph_cost_differences, graph_deception_plan, graph_ds_path,
                                    graph_truthful_fraction, graph_truthful_mask)
from ..graph.pretraining import graph_pretraining_walks, graph_step_scale
from ..graph.walks import graph_am_path, graph_honest_path

__all__ = ["GraphDomain"]


class GraphDomain(Domain):
    """The :class:`~dpp.domain.Domain` of :class:`dpp.graphs.GraphProblem` (see :mod:`dpp.domain` for each method)."""

    name = "graph"
    trajectory_type = GraphTrajectory
    ds_strategies: tuple[int, ...] = GRAPH_STRATEGIES  # ds3 needs node coordinates (planners.graph.masters_sardina)
    pretrain_ignored = ("honest_spread",)

    has_raster = False  # a graph has no raster map: grid figures (visit heatmaps) are left out

    def drawing_shape(self, problem: GraphProblem) -> tuple[float, float]:
        s = problem.graph.scale
        return (s + 1.0, s + 1.0)

    def bind_walk(self, problem: GraphProblem, trajectory: GraphTrajectory) -> GraphTrajectory:
        return trajectory.on(problem.graph)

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

    def deception_plan(self, problem: GraphProblem):
        return graph_deception_plan(problem)

    def truthful_mask(self, problem: GraphProblem) -> np.ndarray:
        return graph_truthful_mask(problem)

    def truthful_fraction(self, problem: GraphProblem, trajectory: GraphTrajectory, truthful=None) -> float:
        return graph_truthful_fraction(problem, trajectory, truthful)

    # -- the learned observer (planners.graph.features, planners.graph.pretraining) ------------------
    feature_groups = GRAPH_FEATURE_GROUPS
    vertex_shape: tuple[int, ...] = ()

    def map_sha256(self, problem: GraphProblem) -> str:
        g = problem.graph
        h = hashlib.sha256(f"graph:{g.n_nodes}:{g.n_edges}:".encode())
        for a in (g.indptr, g.heads, g.weights):
            h.update(np.ascontiguousarray(a).tobytes())
        if g.coords is not None:
            h.update(b"coords:" + np.ascontiguousarray(g.coords).tobytes())
        return h.hexdigest()

    def map_summary(self, problem: GraphProblem) -> dict:
        g = problem.graph
        return {"map_name": g.name, "nodes": g.n_nodes, "edges": g.n_edges}

    def size_scale(self, problem: GraphProblem) -> float:
        return graph_size_scale(problem)

    def step_scale(self, problem: GraphProblem) -> float:
        return graph_step_scale(problem)

    def observer_tables(self, problem: GraphProblem, need_costs: bool) -> GraphFeatureTables:
        return GraphFeatureTables(problem, need_costs)

    def observer_step_width(self, features: Sequence[str], n_goals: int) -> int:
        if "edges" in features:
            raise TrainingError("the width of the 'edges' feature group depends on the graph's largest out-degree; "
                                "ask observer_width(problem, features, tables)")
        return graph_step_width(features, n_goals, 0)

    def observer_width(self, problem: GraphProblem, features: Sequence[str], tables: GraphFeatureTables) -> int:
        return graph_step_width(features, problem.n_goals, tables.max_degree)

    def observer_features(self, problem, trajectory, features, tables) -> tuple[np.ndarray, np.ndarray]:
        return graph_trajectory_features(problem, trajectory, features, tables)

    def pretraining_walks(self, problem, config, rng, min_cost):
        return graph_pretraining_walks(problem, config, rng, min_cost)
