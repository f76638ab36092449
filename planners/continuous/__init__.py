"""Planners of the continuous domain (:mod:`dpp.continuous`): honest, AM, DEAM, Masters & Sardina ds1/ds2.

The grid planners (:class:`planners.HonestPlanner`, :class:`planners.AMPlanner`,
:class:`planners.DEAMPlanner`, :class:`planners.MastersSardinaPlanner`) hand a
:class:`~dpp.continuous.ContinuousProblem` to these, so one method name plans on either domain.
"""

from .common import cut_polyline, headings, honest_next, honest_polyline, q_differences
from .honest import continuous_detour_path, continuous_honest_path
from .am import DEFAULT_HEADINGS, DEFAULT_KAPPA, continuous_am_path
from .deam import continuous_deam_path
from .masters_sardina import CONTINUOUS_STRATEGIES, continuous_ds_path, continuous_target, continuous_truthful_mask

__all__ = [
    "cut_polyline",
    "headings",
    "honest_next",
    "honest_polyline",
    "q_differences",
    "continuous_detour_path",
    "continuous_honest_path",
    "DEFAULT_HEADINGS",
    "DEFAULT_KAPPA",
    "continuous_am_path",
    "continuous_deam_path",
    "CONTINUOUS_STRATEGIES",
    "continuous_ds_path",
    "continuous_target",
    "continuous_truthful_mask",
]
