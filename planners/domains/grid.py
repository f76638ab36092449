"""The grid domain: 8-connected moves on a MovingAI map (:class:`dpp.Problem`, :class:`dpp.Trajectory`).

Costs are in moves (a straight move costs 1, a diagonal one ``diagonal_cost``); the cost-to-go is the
Numba Dijkstra's field per goal (:func:`planners.problem_fields`).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from dpp.domain import Domain
from dpp.errors import InvalidProblemError
from dpp.moves import MOVES, move_costs
from dpp.problem import Problem
from dpp.trajectory import Trajectory

from ..am import grid_am_path
from ..features import GridFeatureTables, grid_step_width, grid_trajectory_features
from ..fields import problem_fields
from ..honest import grid_honest_path
from ..masters_sardina import (grid_cost_differences, grid_deception_plan, grid_ds_path, grid_truthful_fraction,
                               grid_truthful_mask)
from ..pretraining import grid_pretraining_walks

__all__ = ["GridDomain"]


class GridDomain(Domain):
    """The :class:`~dpp.domain.Domain` of :class:`dpp.Problem` (see :mod:`dpp.domain` for each method)."""

    name = "grid"
    trajectory_type = Trajectory
    ds_strategies = (1, 2, 3, 4)
    pretrain_ignored = ("honest_spread",)  # a continuous-only setting: grid observers keep their keys

    def kind_entry(self) -> dict:
        return {}  # the domain of the records written before there were two: they carry no kind

    def parameters(self, problem: Problem) -> dict:
        return {"diagonal_cost": float(problem.diagonal_cost)}

    def parameter_mismatch(self, problem: Problem, recorded: dict) -> str | None:
        # the head's per-goal octile distances (and the distance, progress and costs step features)
        # are measured with the diagonal cost, so every observer depends on it
        c = float(recorded["diagonal_cost"])
        if abs(c - problem.diagonal_cost) <= 1e-12:
            return None
        return (f"observer was trained with diagonal cost {c:g} (its distance features depend on it), the problem "
                f"has {problem.diagonal_cost:g}; use diagonal cost {c:g} (--diagonal-cost) or train one for this cost")

    def validate(self, problem: Problem, trajectory: Trajectory) -> None:
        trajectory.validate(problem.grid)

    def path_cost(self, problem: Problem, trajectory: Trajectory) -> float:
        return trajectory.cost(problem.diagonal_cost)

    def moves(self, problem: Problem, position, n_actions: int | None = None):
        if n_actions not in (None, len(MOVES)):
            raise InvalidProblemError(f"a grid cell has {len(MOVES)} moves, not {n_actions}; leave n_actions out")
        grid = problem.grid
        reached = grid.neighbours(8, False)[grid.index((int(position[0]), int(position[1])))]
        legal = reached >= 0
        here = np.array(position, dtype=np.int64)
        nxt = np.where(legal[:, None], np.stack([reached % grid.width, reached // grid.width], axis=1), here[None, :])
        return nxt, legal, move_costs(problem.diagonal_cost).astype(np.float64)

    def optimal_cost(self, problem: Problem, goal: int) -> float:
        return problem_fields(problem).optimal_cost(problem.start, int(goal))

    def cost_to_go_along(self, problem: Problem, trajectory: Trajectory) -> np.ndarray:
        return problem_fields(problem).dist[:, trajectory.flat(problem.grid)].T

    def q_differences(self, problem: Problem, trajectory: Trajectory) -> np.ndarray:
        return problem_fields(problem).q_differences(trajectory)

    def cost_differences(self, problem: Problem, trajectory: Trajectory | None, form: str) -> np.ndarray:
        return grid_cost_differences(problem, trajectory, form)

    def honest_path(self, problem, goal=None, start=None, tie_break="first", beta=None, rng=None, max_steps=None):
        return grid_honest_path(problem, goal, start, tie_break, beta, rng, max_steps)

    def am_path(self, problem: Problem, max_steps: int | None = None) -> Trajectory:
        return grid_am_path(problem, max_steps)

    def deam_plan(self, planner, problem: Problem, rng: np.random.Generator | None = None) -> Trajectory:
        return planner.plan_grid(problem, rng)

    def ds_path(self, problem: Problem, strategy: int, plan=None) -> Trajectory:
        return grid_ds_path(problem, strategy, plan)

    def deception_plan(self, problem: Problem):
        return grid_deception_plan(problem)

    def truthful_mask(self, problem: Problem) -> np.ndarray:
        return grid_truthful_mask(problem)

    def truthful_fraction(self, problem: Problem, trajectory: Trajectory, truthful=None) -> float:
        return grid_truthful_fraction(problem, trajectory, truthful)

    def observer_tables(self, problem: Problem, need_costs: bool) -> GridFeatureTables:
        return GridFeatureTables(problem, need_costs)

    def observer_step_width(self, features: Sequence[str], n_goals: int) -> int:
        return grid_step_width(features, n_goals)

    def observer_features(self, problem, trajectory, features, tables) -> tuple[np.ndarray, np.ndarray]:
        return grid_trajectory_features(problem, trajectory, features, tables)

    def pretraining_walks(self, problem, config, rng, min_cost):
        return grid_pretraining_walks(problem, config, rng, min_cost)
