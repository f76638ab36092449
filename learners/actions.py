"""The one place where a learned agent's domain chooses its action space (:mod:`learners.action_space`).

A grid problem acts with its 8 moves (:class:`~learners.action_space.GridMoves`); a continuous one with
16 headings (:class:`~learners.continuous_agents.Headings`) or, with ``policy="gaussian"``, a step vector
(:class:`~learners.gaussian.GaussianSteps`); a graph problem with its out-edges
(:class:`~learners.graph_agents.OutEdges`, under the default policy name ``"headings"``).  Every agent built from a problem and settings, and every
agent file loaded, gets its action space here.
"""

from __future__ import annotations

from dpp.domain import domain_of
from dpp.errors import DPPError

from .action_space import ActionSpace, GridMoves
from .config import LearnerConfig
from .continuous_agents import Headings
from .gaussian import GaussianSteps
from .graph_agents import OutEdges

__all__ = ["action_strategy", "register_action_space", "ACTION_SPACES", "PLANE_ACTIONS"]

#: The action spaces of the learned agents by domain name (:attr:`dpp.domain.Domain.name`), then by
#: ``LearnerConfig.policy``; a domain's first entry is its default (it refuses a policy it has not).
ACTION_SPACES: dict[str, dict[str, type[ActionSpace]]] = {
    "grid": {"headings": GridMoves},
    "continuous": {"headings": Headings, "gaussian": GaussianSteps},
    "graph": {"headings": OutEdges},
}
#: The action spaces of the continuous plane by ``LearnerConfig.policy``.
PLANE_ACTIONS = ACTION_SPACES["continuous"]


def register_action_space(domain: str, policy: str, space: type[ActionSpace]) -> None:
    """Make ``space`` the action space of the learned agents on problems of ``domain`` with ``policy`` (a
    new domain's learner side: e.g. a road graph's masked choice among out-edges)."""
    ACTION_SPACES.setdefault(str(domain), {})[str(policy)] = space


def action_strategy(problem, config: LearnerConfig) -> ActionSpace:
    """The action space of a learned agent on ``problem`` with ``config`` (module docstring): the one
    asked of the problem's domain (:func:`dpp.domain.domain_of`) in :data:`ACTION_SPACES`.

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
        ``policy="gaussian"`` on a grid problem; a domain without a learned-agent action space.
    """
    name = domain_of(problem).name
    spaces = ACTION_SPACES.get(name)
    if not spaces:
        raise DPPError(f"the learned agents have no action space for the {name} domain; register one with "
                       f"learners.actions.register_action_space")
    return spaces.get(config.policy, next(iter(spaces.values())))(problem, config)
