"""The honest agent: an optimal path to the true goal, with optional randomness for observer data.

* ``tie_break="first"``: deterministic optimal path (ties to the lowest action index).
* ``tie_break="random"``: an optimal path, ties among optimal moves broken uniformly at random.
* ``beta=b`` (finite): a Boltzmann-rational, near-optimal walk, P(a | s) ∝ exp(-b · Q-difference),
  the standard noisy-rational model of goal recognition; larger ``b`` is closer to optimal.
"""

from __future__ import annotations

import numpy as np

from dpp.domain import domain_of
from dpp.errors import InvalidProblemError
from dpp.problem import Problem
from dpp.trajectory import Trajectory

from . import kernels as K
from .fields import problem_fields

__all__ = ["honest_path", "grid_honest_path", "HonestPlanner"]


def honest_path(
    problem: Problem,
    goal: int | None = None,
    start=None,
    tie_break: str = "first",
    beta: float | None = None,
    rng: np.random.Generator | None = None,
    max_steps: int | None = None,
) -> Trajectory:
    """A (near-)optimal path from ``start`` (default the problem's) to goal ``goal`` (default the true goal).

    Parameters
    ----------
    problem : Problem
    goal : int, optional
        Index of the goal to walk to.
    start : (x, y), optional
        Start cell; must be free and connected to the goal.
    tie_break : {"first", "random"}
        Tie-breaking among optimal moves (``"random"`` needs ``rng``).
    beta : float, optional
        Boltzmann rationality (1 / cost unit).  ``None`` for optimal moves only.
    rng : numpy.random.Generator, optional
        The source of every random choice.
    max_steps : int, optional
        Cap on a noisy walk (default ``4 * width * height``); past it the path is finished optimally
        and ``info["truncated"]`` is True.

    Returns
    -------
    Trajectory
        The walk of the problem's domain (:meth:`dpp.domain.Domain.honest_path`): a
        :class:`~dpp.continuous.PointTrajectory` for a continuous problem
        (:func:`planners.continuous.continuous_honest_path`; ``tie_break`` does not apply there).

    Raises
    ------
    InvalidProblemError
        Bad goal index, a start that is blocked or cannot reach the goal, or ``rng`` missing.
    """
    return domain_of(problem).honest_path(problem, goal, start, tie_break, beta, rng, max_steps)


def grid_honest_path(
    problem: Problem,
    goal: int | None = None,
    start=None,
    tie_break: str = "first",
    beta: float | None = None,
    rng: np.random.Generator | None = None,
    max_steps: int | None = None,
) -> Trajectory:
    """:func:`honest_path` on a grid problem (the grid domain's :meth:`~dpp.domain.Domain.honest_path`)."""
    f = problem_fields(problem)
    grid = problem.grid
    g = problem.true_goal if goal is None else int(goal)
    if not 0 <= g < problem.n_goals:
        raise InvalidProblemError(f"goal index {goal} out of range [0, {problem.n_goals - 1}]")
    start = problem.start if start is None else (int(start[0]), int(start[1]))
    if not grid.is_passable(start):
        raise InvalidProblemError(f"start {start} is outside the map or blocked")
    s = grid.index(start)
    if not np.isfinite(f.dist[g, s]):
        raise InvalidProblemError(f"goal {g} {problem.goals[g]} cannot be reached from {start}")
    if tie_break not in ("first", "random"):
        raise InvalidProblemError(f"tie_break must be 'first' or 'random', got {tie_break!r}")
    if tie_break == "first" and beta is None:
        return f.optimal_path(start, g)
    if rng is None:
        raise InvalidProblemError("random tie-breaking and noisy paths need rng=np.random.default_rng(seed)")
    b = np.inf if beta is None else float(beta)
    if not b > 0:
        raise InvalidProblemError(f"beta must be positive, got {beta!r}")
    cap = 4 * grid.n_cells if max_steps is None else int(max_steps)
    flat = K.sample_path(f.dist[g], f.nbr, f.edge_costs, s, int(f.goal_cells[g]), b, rng.random(cap), cap)
    truncated = flat[-1] != f.goal_cells[g]
    if truncated:  # finish optimally so the walk still ends at its goal
        rest = K.greedy_path(f.dist[g], f.nbr, f.edge_costs, int(flat[-1]), int(f.goal_cells[g]), grid.n_cells)
        flat = np.concatenate([flat, rest[1:]])
    return Trajectory.from_flat(grid, flat, {"truncated": bool(truncated)})


class HonestPlanner:
    """The honest agent as a planner object: ``plan(problem, rng) -> Trajectory``."""

    name = "honest"

    def __init__(self, tie_break: str = "first", beta: float | None = None) -> None:
        self.tie_break = tie_break
        self.beta = beta

    def plan(self, problem: Problem, rng: np.random.Generator | None = None) -> Trajectory:
        return honest_path(problem, tie_break=self.tie_break, beta=self.beta, rng=rng)
