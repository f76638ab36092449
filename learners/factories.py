"""The learned agents by name, on either domain: the factories, loading, and the old class names.

The registry of the repeated game (``dpp.game.registry``) refers to these factories by
``"module:function"``, so that worker processes of the experiment runner can build the agents from a
picklable reference.  Each takes ``(problem, seed, profile="paper", **overrides)``: the settings of the
named profile (``learners.config.PROFILES``) changed by ``overrides`` (fields of
:class:`learners.config.LearnerConfig`).  The problem's domain and the ``policy`` setting choose the
action space (:func:`learners.actions.action_strategy`): the grid's 8 moves, 16 headings or, with
``policy="gaussian"``, a step vector in the plane, a node's out-edges on a graph
(:class:`learners.graph_agents.OutEdges`; its agents' record class is ``GraphNaiveAgent`` …).

The agents were once nine classes, one per update rule and action space; their names stay as
constructors of the one agent with that action space (``HeadingNaiveAgent`` …), and in every run header and
agent file (``SACAgent.record_class``).
"""

from __future__ import annotations

import os
from typing import Callable

from .action_space import ActionSpace
from .agents import FrozenAgent, NaiveAgent, SACAgent, learner_config
from .config import LearnerConfig
from .continuous_agents import Headings
from .demp import DeMPAgent
from .gaussian import GaussianSteps

__all__ = ["make_frozen", "make_naive", "make_demp", "make_demp_fo", "load_agent", "HeadingNaiveAgent",
           "HeadingDeMPAgent", "HeadingFrozenAgent", "GaussianNaiveAgent", "GaussianDeMPAgent", "GaussianFrozenAgent"]


def make_frozen(problem, seed: int = 0, profile: str = "paper", **overrides) -> FrozenAgent:
    """The frozen control: the imitation-initialised policy of ``seed`` (the learners' θ(0)), never updated."""
    return FrozenAgent(problem, learner_config(profile, **overrides), seed)


def make_naive(problem, seed: int = 0, profile: str = "paper", **overrides) -> NaiveAgent:
    """The naive adapter with the settings of ``profile`` (``paper``: the paper's), changed by ``overrides``."""
    return NaiveAgent(problem, learner_config(profile, **overrides), seed)


def make_demp(problem, seed: int = 0, profile: str = "paper", **overrides) -> DeMPAgent:
    """DeMP (second-order meta-gradient) with the settings of ``profile`` (``paper``: M = 2, α = 1e-3,
    β = 1e-4, plain SGD), changed by ``overrides`` (its fields, e.g. ``meta_episodes=4``)."""
    return DeMPAgent(problem, learner_config(profile, **overrides), seed)


def make_demp_fo(problem, seed: int = 0, profile: str = "paper", **overrides) -> DeMPAgent:
    """DeMP's first-order variant (the Hessian terms of the meta-gradient dropped), changed by ``overrides``."""
    return DeMPAgent(problem, learner_config(profile, **{"first_order": True, **overrides}), seed)


def load_agent(path: str | os.PathLike, problem) -> SACAgent:
    """Load a saved frozen, naive or DeMP agent of either domain (whichever the file holds)."""
    return SACAgent.load(path, problem)


def _pinned(agent: type, actions: type[ActionSpace], name: str) -> Callable[..., SACAgent]:
    def build(problem, config: LearnerConfig | None = None, seed: int = 0, pretrain: bool = True) -> SACAgent:
        config = config or LearnerConfig()
        return agent(problem, config, seed, pretrain, action=actions(problem, config))

    build.__name__ = build.__qualname__ = name
    build.__doc__ = (f"The {agent.__name__} acting through {actions.__name__} (the class {name} of old).\n\n"
                     f"Raises\n------\nDPPError\n    A grid problem, or ``config.policy`` is not {actions.policy!r}.\n")
    return build


# The old class names of the agents of the plane, each a constructor of the one agent with that action space.
HeadingNaiveAgent = _pinned(NaiveAgent, Headings, "HeadingNaiveAgent")
HeadingDeMPAgent = _pinned(DeMPAgent, Headings, "HeadingDeMPAgent")
HeadingFrozenAgent = _pinned(FrozenAgent, Headings, "HeadingFrozenAgent")
GaussianNaiveAgent = _pinned(NaiveAgent, GaussianSteps, "GaussianNaiveAgent")
GaussianDeMPAgent = _pinned(DeMPAgent, GaussianSteps, "GaussianDeMPAgent")
GaussianFrozenAgent = _pinned(FrozenAgent, GaussianSteps, "GaussianFrozenAgent")
