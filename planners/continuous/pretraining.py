"""The learned observer's pretraining walks on a continuous problem (the continuous domain's part of
:meth:`dpp.domain.Domain.pretraining_walks`; see :mod:`observers.pretrain`)."""

from __future__ import annotations

import numpy as np

from dpp.continuous import ContinuousProblem, PointTrajectory, problem_cost_to_go
from dpp.errors import InvalidProblemError

from .honest import continuous_detour_path, continuous_honest_path

__all__ = ["continuous_pretraining_walks", "near_optimal_walk"]


def continuous_pretraining_walks(problem: ContinuousProblem, c, rng: np.random.Generator,
                                 min_cost: float) -> tuple[list[PointTrajectory], list[int], list[str]]:
    """The continuous problem's pretraining walks (:mod:`observers.pretrain`): ``(trajectories, labels,
    kinds)``; ``c`` a :class:`observers.pretrain.DataConfig`."""
    ctg = problem_cost_to_go(problem)
    w, h = problem.world.width, problem.world.height
    trajs: list = []
    labels: list[int] = []
    kinds: list[str] = []

    def beta() -> float:
        return float(c.betas[int(rng.integers(len(c.betas)))])

    def free_points(n: int, goal: int, min_d: float) -> np.ndarray:
        out = np.empty((0, 2))
        for _ in range(200):
            if len(out) >= n:
                break
            pts = rng.uniform([0.0, 0.0], [w, h], size=(4 * n + 8, 2))
            pts = pts[problem.world.points_free(pts)]
            if len(pts):
                d = ctg.distance(pts, goals=[goal])[:, 0]
                pts = pts[np.isfinite(d) & (d >= min_d)]
            out = np.vstack([out, pts])
        if len(out) < n:
            raise InvalidProblemError(
                f"no free point lies {min_d:.1f} or more from goal {goal} on {problem.grid.name!r}; lower "
                f"DataConfig.min_start_cost"
            )
        return out[:n]

    for g in range(problem.n_goals):
        honest = continuous_honest_path(problem, g)
        for k in range(c.n_honest):  # the copies (honest_spread = 0) keep the kinds' weights of the grid
            trajs.append(honest if k == 0 or c.honest_spread == 0 else
                         near_optimal_walk(problem, g, honest, c.honest_spread, rng))
            kinds.append("honest")
        for _ in range(c.n_noisy):
            trajs.append(continuous_honest_path(problem, g, beta=beta(), rng=rng, n_headings=16))
            kinds.append("noisy")
        starts = free_points(c.n_varied, g, min_cost)
        vias = free_points(c.n_varied, g, 0.0)
        for k in range(c.n_varied):
            s = (float(starts[k, 0]), float(starts[k, 1]))
            if k % 3 == 0:
                trajs.append(continuous_honest_path(problem, g, start=s))
                kinds.append("varied-honest")
            elif k % 3 == 1:
                trajs.append(continuous_honest_path(problem, g, start=s, beta=beta(), rng=rng, n_headings=16))
                kinds.append("varied-noisy")
            else:
                trajs.append(continuous_detour_path(problem, vias[k], g))
                kinds.append("detour")
        labels.extend([g] * (c.n_honest + c.n_noisy + c.n_varied))
    return trajs, labels, kinds


def near_optimal_walk(problem, goal: int, honest, spread: float, rng: np.random.Generator, tries: int = 20):
    """A walk from the start to ``goal`` through a point beside the shortest walk ``honest``.

    The point lies at a uniformly random step of the middle 70 % of ``honest`` (a
    :class:`~dpp.continuous.PointTrajectory`), displaced perpendicular to the walk there by a uniform
    amount in ``[-spread, spread]`` map units; the walk is the two shortest legs through it
    (:func:`planners.continuous.continuous_detour_path`).  A displaced point that is not free (or
    cannot reach the goal) is drawn again, up to ``tries`` times; then the shortest walk itself is
    returned.  Its cost exceeds the optimum by about ``2 δ² / C*`` for a displacement ``δ`` on an
    open stretch (1 % for δ = 2 on a 40-unit route).
    """
    pts = honest.points
    n = pts.shape[0]
    if n < 4:
        return honest
    ctg = problem_cost_to_go(problem)
    lo, hi = max(1, int(0.15 * (n - 1))), max(2, int(np.ceil(0.85 * (n - 1))))
    for _ in range(tries):
        i = int(rng.integers(lo, hi))
        d = pts[min(i + 1, n - 1)] - pts[i - 1]
        norm = float(np.hypot(*d))
        delta = float(rng.uniform(-spread, spread))
        if norm == 0.0:
            continue
        via = pts[i] + delta * np.array([-d[1], d[0]]) / norm
        if not problem.world.points_free(via[None])[0] or not np.isfinite(ctg.distance([via])[0, goal]):
            continue
        return continuous_detour_path(problem, via, goal)
    return honest


