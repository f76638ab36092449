"""Planners: Numba Dijkstra fields and Q-differences, honest, AM, DEAM and Masters–Sardina planners, and the
implementations of the domain interface (:mod:`planners.domains`, registered on import)."""

from .fields import CostFields, cost_to_go, problem_fields
from .am import AMPlanner, am_path
from .astar import astar_path
from .deam import DEAMPlanner, deam_entropy, deam_path
from .honest import HonestPlanner, honest_path
from .masters_sardina import MastersSardinaPlanner, deception_plan, ds_path, truthful_fraction, truthful_mask
from . import domains  # registers the grid and continuous domains (dpp.domain)

__all__ = [
    "CostFields",
    "cost_to_go",
    "problem_fields",
    "AMPlanner",
    "am_path",
    "astar_path",
    "DEAMPlanner",
    "deam_entropy",
    "deam_path",
    "HonestPlanner",
    "honest_path",
    "MastersSardinaPlanner",
    "deception_plan",
    "ds_path",
    "truthful_fraction",
    "truthful_mask",
]
