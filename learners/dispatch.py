"""The learned agents by method name on either domain: the factories the registry refers to
(``frozen``, ``naive``, ``demp``, ``demp-fo``).

On a grid problem they are :mod:`learners.factories`' agents; on a continuous one the 16-heading
agents of :mod:`learners.continuous_agents` or, with ``policy="gaussian"``, the Gaussian step-vector
agents of :mod:`learners.gaussian`.  (A module of its own so that neither domain's agents import the
other's.)
"""

from __future__ import annotations

from dpp.continuous.problem import is_continuous

from .config import LearnerConfig
from .continuous_agents import HeadingDeMPAgent, HeadingFrozenAgent, HeadingNaiveAgent
from .gaussian import GaussianDeMPAgent, GaussianFrozenAgent, GaussianNaiveAgent

__all__ = ["make_frozen", "make_naive", "make_demp", "make_demp_fo"]


def _config(profile: str, overrides: dict) -> LearnerConfig:
    from .agents import learner_config

    return learner_config(profile, **overrides)


def _continuous(kind: str, problem, config: LearnerConfig, seed: int):
    """The continuous agent of ``kind`` ("naive", "demp", "frozen") with ``config.policy``'s policy."""
    if config.policy == "gaussian":
        klass = {"naive": GaussianNaiveAgent, "demp": GaussianDeMPAgent,
                 "frozen": GaussianFrozenAgent}[kind]
    else:
        klass = {"naive": HeadingNaiveAgent, "demp": HeadingDeMPAgent, "frozen": HeadingFrozenAgent}[kind]
    return klass(problem, config, seed)


def make_frozen(problem, seed: int = 0, profile: str = "paper", **overrides):
    """The frozen control: :class:`HeadingFrozenAgent` (``policy="gaussian"``:
    :class:`learners.gaussian.GaussianFrozenAgent`) on a continuous problem, the grid's otherwise."""
    if is_continuous(problem):
        return _continuous("frozen", problem, _config(profile, overrides), seed)
    from .factories import make_frozen as grid

    return grid(problem, seed, profile, **overrides)


def make_naive(problem, seed: int = 0, profile: str = "paper", **overrides):
    """The naive adapter: :class:`HeadingNaiveAgent` (``policy="gaussian"``:
    :class:`learners.gaussian.GaussianNaiveAgent`) on a continuous problem, the grid's otherwise."""
    if is_continuous(problem):
        return _continuous("naive", problem, _config(profile, overrides), seed)
    from .factories import make_naive as grid

    return grid(problem, seed, profile, **overrides)


def make_demp(problem, seed: int = 0, profile: str = "paper", **overrides):
    """DeMP: :class:`HeadingDeMPAgent` (``policy="gaussian"``: :class:`learners.gaussian.GaussianDeMPAgent`)
    on a continuous problem, the grid's otherwise."""
    if is_continuous(problem):
        return _continuous("demp", problem, _config(profile, overrides), seed)
    from .factories import make_demp as grid

    return grid(problem, seed, profile, **overrides)


def make_demp_fo(problem, seed: int = 0, profile: str = "paper", **overrides):
    """First-order DeMP on either domain."""
    if is_continuous(problem):
        return _continuous("demp", problem, _config(profile, {"first_order": True, **overrides}), seed)
    from .factories import make_demp_fo as grid

    return grid(problem, seed, profile, **overrides)
