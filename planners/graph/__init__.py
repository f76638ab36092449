"""The graph domain's planners and exact fields (:mod:`dpp.graphs` problems): cost-to-go by the CSR Numba
Dijkstra (:mod:`planners.graph.fields`), honest and AM walks (:mod:`planners.graph.walks`), Masters & Sardina's
strategies and cost differences (:mod:`planners.graph.masters_sardina`); DEAM runs on graphs through
:func:`planners.deam.graph_deam_world`."""

from .fields import GraphFields, graph_cost_to_go, graph_fields, shortest_costs_from
from .walks import graph_am_path, graph_honest_path, graph_optimal_walk
from .masters_sardina import (GRAPH_STRATEGIES, GraphDeceptionPlan, graph_cost_differences, graph_deception_plan,
                              graph_ds_path, graph_truthful_fraction, graph_truthful_mask)

__all__ = ["GraphFields", "graph_cost_to_go", "graph_fields", "shortest_costs_from", "graph_am_path",
           "graph_honest_path", "graph_optimal_walk", "GRAPH_STRATEGIES", "GraphDeceptionPlan", "graph_cost_differences",
           "graph_deception_plan", "graph_ds_path", "graph_truthful_fraction", "graph_truthful_mask"]
