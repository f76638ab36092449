"""The interfaces of the repeated game, shared by every layer: an agent, an observer, the feedback.

The RDPP protocol (:func:`dpp.game.protocol.run_rdpp`) runs any :class:`Agent` against any
:class:`Observer` and tells the agent, after each episode, the observer's prediction and nothing
else (:class:`Feedback`).  They live in the core so that the planners, observers and learners can
name them without importing the game above them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from .problem import Problem
from .trajectory import Trajectory

__all__ = ["Agent", "Observer", "Feedback"]


@dataclass(frozen=True)
class Feedback:
    """What the agent is told after an episode: the observer's prediction from the prefix it saw.

    Attributes
    ----------
    episode : int
        Episode index ``k`` (0-based).
    problem : Problem
        The episode's problem (its ``true_goal`` is the episode's true goal).
    trajectory : Trajectory
        The agent's full trajectory ``τ(k)`` (after the step cap).
    alpha : float
        The drawn prefix fraction.
    prefix_steps : int
        ``⌊α T⌋``, the number of moves the observer saw.
    prediction : ndarray, shape (G,)
        The observer's predictive distribution ``P(G | ζ(k))``.
    """

    episode: int
    problem: Problem
    trajectory: Trajectory
    alpha: float
    prefix_steps: int
    prediction: np.ndarray

    @property
    def true_goal(self) -> int:
        return self.problem.true_goal

    @property
    def p_true(self) -> float:
        """``P(G* | ζ(k))``."""
        return float(self.prediction[self.problem.true_goal])


@runtime_checkable
class Agent(Protocol):
    """A protocol agent: produces a trajectory per episode and accepts the observer's feedback.

    ``plan(problem, rng)`` returns a trajectory from ``problem.start`` (ideally to
    ``problem.real_goal``), drawing every random choice from ``rng``; ``feedback(fb)`` is called once
    per episode, after the observer predicted and before it is updated.  An optional ``name``
    attribute labels the records; an optional ``episode_info() -> dict``, called after ``feedback``,
    adds JSON-friendly entries to the episode's record ``info`` (a learner's update diagnostics).
    """

    def plan(self, problem: Problem, rng: np.random.Generator) -> Trajectory: ...

    def feedback(self, feedback: Feedback) -> None: ...


@runtime_checkable
class Observer(Protocol):
    """A protocol observer (``observers.base.GoalObserver`` adds the ``problem`` it observes on).

    ``posterior(τ)`` is P(G | cells 0..i) for every prefix, shape (T + 1, G); ``predict(ζ)`` the belief
    after a prefix, shape (G,); ``update(τ, true_goal)`` learns from a full trajectory.  Optional:
    ``clone()`` (a frozen, independent copy; :func:`dpp.game.protocol.freeze` falls back to ``copy.deepcopy``) and ``name``.
    """

    def posterior(self, trajectory: Trajectory) -> np.ndarray: ...

    def predict(self, prefix: Trajectory) -> np.ndarray: ...

    def update(self, trajectory: Trajectory, true_goal: int) -> None: ...
