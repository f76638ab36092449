"""dpp: deceptive path planning against learning observers (core: maps, problems, trajectories)."""

from .errors import (
    DPPError,
    InvalidProblemError,
    InvalidTrajectoryError,
    MapFormatError,
    ObserverFileError,
    PlanningError,
    TrainingError,
    UnreachableGoalError,
)
from .interfaces import Agent, Feedback, Observer
from .grid import GridMap, MapHeaderWarning, read_map, read_scen, write_map
from .moves import MOVES, SQRT2, move_costs
from .problem import Problem, ProblemRecord, read_problems
from .trajectory import Trajectory
from .builtin_problems import builtin_map, builtin_problem, list_builtins
from .suites import list_suites, suite_problems
from .graphs import GraphProblem, GraphTrajectory, RoadGraph, graph_problem

__version__ = "0.1.0"

__all__ = [
    "DPPError",
    "InvalidProblemError",
    "InvalidTrajectoryError",
    "MapFormatError",
    "ObserverFileError",
    "PlanningError",
    "TrainingError",
    "UnreachableGoalError",
    "Agent",
    "Feedback",
    "Observer",
    "GridMap",
    "MapHeaderWarning",
    "read_map",
    "read_scen",
    "write_map",
    "MOVES",
    "SQRT2",
    "move_costs",
    "Problem",
    "ProblemRecord",
    "read_problems",
    "Trajectory",
    "builtin_map",
    "builtin_problem",
    "list_builtins",
    "list_suites",
    "suite_problems",
    "GraphProblem",
    "GraphTrajectory",
    "RoadGraph",
    "graph_problem",
]
