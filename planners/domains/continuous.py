"""The continuous domain: straight steps among the obstacle squares of a map
(:class:`dpp.continuous.ContinuousProblem`, :class:`dpp.continuous.PointTrajectory`).

Costs are Euclidean lengths in map units; the cost-to-go is the exact geodesic one of the visibility
graph (:func:`dpp.continuous.problem_cost_to_go`).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from dpp.continuous import ContinuousProblem, PointTrajectory, problem_cost_to_go
from dpp.domain import Domain
from dpp.errors import InvalidProblemError

from ..continuous.am import DEFAULT_HEADINGS, continuous_am_path
from ..continuous.common import q_differences
from ..continuous.deam import continuous_deam_path
from ..continuous.features import ContinuousTables, continuous_step_width, continuous_trajectory_features
from ..continuous.honest import continuous_honest_path
from ..continuous.masters_sardina import CONTINUOUS_STRATEGIES, continuous_cost_differences, continuous_ds_path
from ..continuous.pretraining import continuous_pretraining_walks

__all__ = ["ContinuousDomain"]


class ContinuousDomain(Domain):
    """The :class:`~dpp.domain.Domain` of :class:`~dpp.continuous.ContinuousProblem` (see
    :mod:`dpp.domain` for each method)."""

    name = "continuous"
    trajectory_type = PointTrajectory
    ds_strategies = CONTINUOUS_STRATEGIES  # ds3 and ds4 are grid searches (planners.continuous.masters_sardina)
    pretrain_ignored = ()

    def parameters(self, problem: ContinuousProblem) -> dict:
        return {"step": float(problem.step)}

    def parameter_mismatch(self, problem: ContinuousProblem, recorded: dict) -> str | None:
        step = float(recorded["step"])
        if abs(step - problem.step) <= 1e-12:
            return None
        return (f"observer was trained with step length {step:g} (its move features depend on it), the problem has "
                f"{problem.step:g}; train one for this step length")

    def validate(self, problem: ContinuousProblem, trajectory: PointTrajectory) -> None:
        trajectory.validate(problem.world, problem.step)

    def path_cost(self, problem: ContinuousProblem, trajectory: PointTrajectory) -> float:
        return trajectory.cost()  # the Euclidean length

    def moves(self, problem: ContinuousProblem, position, n_actions: int | None = None):
        n = DEFAULT_HEADINGS if n_actions is None else int(n_actions)
        if n < 1:
            raise InvalidProblemError(f"n_actions must be a positive number of headings, got {n_actions!r}")
        p = np.asarray(position, dtype=np.float64)
        a = 2 * np.pi * np.arange(n) / n
        nxt = p + np.stack([np.cos(a), np.sin(a)], axis=1) * problem.step
        legal = problem.world.segments_free(np.repeat(p[None], n, axis=0), nxt)
        return np.where(legal[:, None], nxt, p[None, :]), legal, np.full(n, float(problem.step))

    def optimal_cost(self, problem: ContinuousProblem, goal: int) -> float:
        return problem.optimal_cost(int(goal))

    def step_cap(self, factor: float, optimal_cost: float, honest_steps: int) -> int:
        # steps have no minimum length in the plane: cap by the honest path's steps
        return max(1, int(math.ceil(factor * honest_steps - 1e-9)))

    def cost_to_go_along(self, problem: ContinuousProblem, trajectory: PointTrajectory) -> np.ndarray:
        return trajectory.distances(problem_cost_to_go(problem))

    def q_differences(self, problem: ContinuousProblem, trajectory: PointTrajectory) -> np.ndarray:
        return q_differences(problem, trajectory)

    def cost_differences(self, problem, trajectory, form: str) -> np.ndarray:
        return continuous_cost_differences(problem, trajectory, form)

    def honest_path(self, problem, goal=None, start=None, tie_break="first", beta=None, rng=None, max_steps=None):
        # the shortest walk is unique in the plane: tie_break has nothing to break
        return continuous_honest_path(problem, goal, start, beta, rng, max_steps=max_steps)

    def am_path(self, problem: ContinuousProblem, max_steps: int | None = None) -> PointTrajectory:
        return continuous_am_path(problem, max_steps=max_steps)

    def deam_plan(self, planner, problem: ContinuousProblem, rng: np.random.Generator | None = None) -> PointTrajectory:
        if planner.q_source != "exact":  # a Q table has no cells in the plane
            raise InvalidProblemError("the learned (tabular) DEAM sub-agents need a grid; use q_source='exact'")
        return continuous_deam_path(problem, planner.mode, planner.tau, planner.prune, planner.observer_temperature,
                                    rng, planner.max_steps)

    def ds_path(self, problem: ContinuousProblem, strategy: int, plan=None) -> PointTrajectory:
        return continuous_ds_path(problem, strategy)  # ds3 and ds4 raise PlanningError

    def observer_tables(self, problem: ContinuousProblem, need_costs: bool) -> ContinuousTables:
        return ContinuousTables(problem, need_costs)

    def observer_step_width(self, features: Sequence[str], n_goals: int) -> int:
        return continuous_step_width(features, n_goals)

    def observer_features(self, problem, trajectory, features, tables) -> tuple[np.ndarray, np.ndarray]:
        return continuous_trajectory_features(problem, trajectory, features, tables)

    def pretraining_walks(self, problem, config, rng, min_cost):
        return continuous_pretraining_walks(problem, config, rng, min_cost)
