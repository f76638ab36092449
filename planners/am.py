"""AM: the ambiguity model of Liu, Yang, Miller and Masters (tabular form), exactly as the reference rule.

One step at cell s (Liu et al., "Deceptive Reinforcement Learning for Privacy-Preserving Planning",
AAMAS 2021; the rule of their published code, whose paths ``dpp/data/drl/reference_sample.json`` holds):

1. Candidates: legal moves to unvisited s' that never increase the real goal's cost-to-go.
2. No active fake goal: take the highest Q_rg(s, a), then the highest action index.
3. Else score each candidate with ``[Σ_g + V_g(s) - Q_g(s, a)]`` for the active, non-diverging fake
   goals (ascending) and the real goal; divide by the sum when it is > 0; ``p ∝ exp(-score)``; take
   the highest entropy (bits), then the highest Q_rg, then the highest action index.
4. Drop fake goals passed through or diverged from; re-add those approached again from their closest point.
5. Accumulate the Q-differences of the chosen move for every goal.
6. Move, update the closest approach to every fake goal, mark the new cell visited.
"""

from __future__ import annotations

from dpp.domain import domain_of
from dpp.errors import PlanningError
from dpp.problem import Problem
from dpp.trajectory import Trajectory

from . import kernels as K
from .fields import problem_fields

__all__ = ["am_path", "grid_am_path", "AMPlanner"]


def am_path(problem: Problem, max_steps: int | None = None) -> Trajectory:
    """The AM ambiguous path from the start to the true goal.

    Parameters
    ----------
    problem : Problem
    max_steps : int, optional
        Step cap (default: the number of cells, which AM's no-revisit rule can never exceed).

    Returns
    -------
    Trajectory
        Start and true goal included.  A continuous problem gets the continuous AM
        (:func:`planners.continuous.continuous_am_path`, default κ and headings).

    Raises
    ------
    PlanningError
        If the walk dead-ends (never observed on the benchmark problems).

    Examples
    --------
    >>> from dpp import builtin_problem
    >>> path = am_path(builtin_problem("standard-49"))
    >>> path.end == builtin_problem("standard-49").real_goal
    True
    """
    return domain_of(problem).am_path(problem, max_steps)


def grid_am_path(problem: Problem, max_steps: int | None = None) -> Trajectory:
    """:func:`am_path` on a grid problem (the grid domain's :meth:`~dpp.domain.Domain.am_path`)."""
    f = problem_fields(problem)
    grid = problem.grid
    cap = grid.n_cells if max_steps is None else int(max_steps)
    flat, status = K.am_walk(f.dist, f.goal_cells, problem.true_goal, f.nbr, f.edge_costs, grid.index(problem.start), cap)
    if status == 2:
        raise PlanningError(f"AM dead-ended at {grid.cell(int(flat[-1]))} on {problem!r}")
    return Trajectory.from_flat(grid, flat, {"truncated": bool(status == 1)})


class AMPlanner:
    """AM as a planner object: ``plan(problem) -> Trajectory`` (deterministic)."""

    name = "am"

    def plan(self, problem: Problem, rng=None) -> Trajectory:
        return am_path(problem)
