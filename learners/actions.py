"""The one place where a learned agent's domain chooses its action space (:mod:`learners.action_space`).

A grid problem acts with its 8 moves (:class:`~learners.action_space.GridMoves`); a continuous one with
16 headings (:class:`~learners.continuous_agents.Headings`) or, with ``policy="gaussian"``, a step vector
(:class:`~learners.gaussian.GaussianSteps`).  Every agent built from a problem and settings, and every
agent file loaded, gets its action space here.
"""

from __future__ import annotations

from dpp.continuous.problem import is_continuous

from .action_space import ActionSpace, GridMoves
from .config import LearnerConfig
from .continuous_agents import Headings
from .gaussian import GaussianSteps

__all__ = ["action_strategy", "PLANE_ACTIONS"]

#: The action spaces of the continuous plane by ``LearnerConfig.policy``.
PLANE_ACTIONS = {"headings": Headings, "gaussian": GaussianSteps}


def action_strategy(problem, config: LearnerConfig) -> ActionSpace:
    """The action space of a learned agent on ``problem`` with ``config`` (module docstring).

    Parameters
    ----------
    problem : Problem or ContinuousProblem
    config : LearnerConfig
        Its ``policy`` picks the continuous action space; a grid problem accepts only ``"headings"``
        (the default, which there means its 8 moves).

    Returns
    -------
    ActionSpace

    Raises
    ------
    DPPError
        ``policy="gaussian"`` on a grid problem.
    """
    if is_continuous(problem):
        return PLANE_ACTIONS[config.policy](problem, config)
    return GridMoves(problem, config)
