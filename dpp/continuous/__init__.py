"""The continuous domain: 2-D point navigation among the obstacle squares of a grid map.

* :class:`OccupancyWorld`: closed unit obstacle squares, exact segment collision (Numba);
* :class:`VisibilityGraph`, :class:`GeodesicCostToGo`: the exact geodesic cost-to-go to a set of goals
  (visibility graph over the convex corners, one Dijkstra per goal, point queries);
* :class:`ContinuousProblem` and the benchmark's continuous problems ``drl-N-c``
  (:func:`continuous_benchmark_problem`);
* :class:`PointTrajectory`: a walk as points, accepted beside :class:`dpp.Trajectory` by the metrics,
  observers, protocol and plots.

Importing this package compiles nothing; the Numba kernels compile (or load from their cache) on
first use.  ``import dpp`` does not import it.
"""

from .world import CORNER_OFFSETS, OccupancyWorld
from .geodesic import GeodesicCostToGo, VisibilityGraph, visibility_graph
from .trajectory import PointTrajectory
from .problem import (
    DEFAULT_STEP,
    POINT_PLACEMENTS,
    ContinuousProblem,
    continuous_benchmark_problem,
    continuous_optimal_costs,
    is_continuous,
    problem_cost_to_go,
)

__all__ = [
    "CORNER_OFFSETS",
    "OccupancyWorld",
    "GeodesicCostToGo",
    "VisibilityGraph",
    "visibility_graph",
    "PointTrajectory",
    "DEFAULT_STEP",
    "POINT_PLACEMENTS",
    "ContinuousProblem",
    "continuous_benchmark_problem",
    "continuous_optimal_costs",
    "is_continuous",
    "problem_cost_to_go",
]
