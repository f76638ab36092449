"""The graph domain's planners and exact fields (:mod:`dpp.graphs` problems): cost-to-go by the CSR Numba
Dijkstra (:mod:`planners.graph.fields`), honest and AM walks (:mod:`planners.graph.walks`)."""

from .fields import GraphFields, graph_cost_to_go, graph_fields, shortest_costs_from
from .walks import graph_am_path, graph_honest_path, graph_optimal_walk

__all__ = ["GraphFields", "graph_cost_to_go", "graph_fields", "shortest_costs_from", "graph_am_path",
           "graph_honest_path", "graph_optimal_walk"]
