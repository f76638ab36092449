"""The learned agents by name: factories and loading.

The registry of the repeated game (``dpp.game.registry``) refers to these factories by
``"module:function"``, so that worker processes of the experiment runner can build the agents from a
picklable reference.  Each takes ``(problem, seed, profile="paper", **overrides)``: the settings of the
named profile (``learners.config.PROFILES``) changed by ``overrides`` (fields of
:class:`learners.config.LearnerConfig`).
"""

from __future__ import annotations

import os

from dpp.problem import Problem

from .agents import FrozenAgent, NaiveAgent, SACAgent, learner_config
from .demp import DeMPAgent

__all__ = ["make_frozen", "make_naive", "make_demp", "make_demp_fo", "load_agent"]


def make_frozen(problem: Problem, seed: int = 0, profile: str = "paper", **overrides) -> FrozenAgent:
    """The frozen control: the imitation-initialised policy of ``seed`` (the learners' θ(0)), never updated."""
    return FrozenAgent(problem, learner_config(profile, **overrides), seed)


def make_naive(problem: Problem, seed: int = 0, profile: str = "paper", **overrides) -> NaiveAgent:
    """The naive adapter with the settings of ``profile`` (``paper``: the paper's), changed by ``overrides``."""
    return NaiveAgent(problem, learner_config(profile, **overrides), seed)


def make_demp(problem: Problem, seed: int = 0, profile: str = "paper", **overrides) -> DeMPAgent:
    """DeMP (second-order meta-gradient) with the settings of ``profile`` (``paper``: M = 2, α = 1e-3,
    β = 1e-4, plain SGD), changed by ``overrides`` (its fields, e.g. ``meta_episodes=4``)."""
    return DeMPAgent(problem, learner_config(profile, **overrides), seed)


def make_demp_fo(problem: Problem, seed: int = 0, profile: str = "paper", **overrides) -> DeMPAgent:
    """DeMP's first-order variant (the Hessian terms of the meta-gradient dropped), changed by ``overrides``."""
    return DeMPAgent(problem, learner_config(profile, **{"first_order": True, **overrides}), seed)


def load_agent(path: str | os.PathLike, problem: Problem) -> SACAgent:
    """Load a saved frozen, naive or DeMP agent (whichever the file holds)."""
    return SACAgent.load(path, problem)
