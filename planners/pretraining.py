"""The learned observer's pretraining walks on a grid problem (the grid domain's part of
:meth:`dpp.domain.Domain.pretraining_walks`; see :mod:`observers.pretrain`)."""

from __future__ import annotations

import numpy as np

from dpp.errors import InvalidProblemError
from dpp.problem import Problem
from dpp.trajectory import Trajectory

from .fields import problem_fields
from .honest import grid_honest_path

__all__ = ["grid_pretraining_walks"]


def _varied_starts(problem: Problem, goal: int, n: int, rng: np.random.Generator, min_cost: float) -> list[tuple[int, int]]:
    d = problem_fields(problem).dist[goal]
    free = problem.grid.free_cells()
    flat = free[:, 1] * problem.grid.width + free[:, 0]
    ok = np.isfinite(d[flat]) & (d[flat] >= min_cost)
    goals = set(problem.goals)
    pool = [tuple(int(v) for v in c) for c in free[ok] if tuple(int(v) for v in c) not in goals]
    if not pool:
        raise InvalidProblemError(
            f"no free cell lies {min_cost:.1f} or more from goal {goal} {problem.goals[goal]} on {problem.grid.name!r}; "
            f"lower DataConfig.min_start_cost"
        )
    return [pool[i] for i in rng.integers(0, len(pool), size=n)]


def grid_pretraining_walks(problem: Problem, c, rng: np.random.Generator,
                           min_cost: float) -> tuple[list[Trajectory], list[int], list[str]]:
    """Per goal: ``c.n_honest`` honest walks from the start (random ties), ``c.n_noisy`` Boltzmann-noisy
    ones (``beta`` drawn from ``c.betas``) and ``c.n_varied`` from random free cells at least
    ``min_cost`` from the goal, alternately honest and noisy: ``(trajectories, labels, kinds)``."""
    trajs: list[Trajectory] = []
    labels: list[int] = []
    kinds: list[str] = []

    def beta() -> float:
        return float(c.betas[int(rng.integers(len(c.betas)))])

    for g in range(problem.n_goals):
        for _ in range(c.n_honest):
            trajs.append(grid_honest_path(problem, g, tie_break="random", rng=rng))
            kinds.append("honest")
        for _ in range(c.n_noisy):
            trajs.append(grid_honest_path(problem, g, beta=beta(), rng=rng))
            kinds.append("noisy")
        starts = _varied_starts(problem, g, c.n_varied, rng, min_cost)
        for k, s in enumerate(starts):
            if k % 2 == 0:
                trajs.append(grid_honest_path(problem, g, start=s, tie_break="random", rng=rng))
                kinds.append("varied-honest")
            else:
                trajs.append(grid_honest_path(problem, g, start=s, beta=beta(), rng=rng))
                kinds.append("varied-noisy")
        labels.extend([g] * (c.n_honest + c.n_noisy + c.n_varied))
    return trajs, labels, kinds
