"""Planners: Numba Dijkstra fields and Q-differences, honest, AM, DEAM and Masters–Sardina planners."""

from .fields import CostFields, cost_to_go, problem_fields
from .am import AMPlanner, am_path
from .honest import HonestPlanner, honest_path

__all__ = ["CostFields", "cost_to_go", "problem_fields", "AMPlanner", "am_path", "HonestPlanner", "honest_path"]
