"""The graph domain's core: weighted directed graphs (:class:`RoadGraph`), problems on them
(:class:`GraphProblem`, :func:`graph_problem`) and walks (:class:`GraphTrajectory`).

Its planners, fields and observer features are in :mod:`planners.graph`; its domain is
:class:`planners.domains.graph.GraphDomain`.
"""

from .graph import GraphWarning, RoadGraph
from .problem import GraphProblem, graph_problem, is_graph_problem
from .trajectory import GraphTrajectory

__all__ = ["RoadGraph", "GraphWarning", "GraphProblem", "graph_problem", "is_graph_problem", "GraphTrajectory"]
