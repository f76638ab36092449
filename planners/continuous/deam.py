"""DEAM (Lewis & Miller) in the continuous domain, with exact Q from the geodesic cost-to-go.

The grid rule (:mod:`planners.deam`) with every sub-agent's greedy action replaced by its goal's
honest step (along the shortest path to that goal, at most the step length):

1. **Proposals:** one per goal, its honest step from ``p`` (a goal the walk stands on proposes nothing).
2. **Pruning:** keep a proposal ``a`` when ``Q_rg(p, a) − Q_rg(p_prev, a_prev) > c``, with
   ``Q_rg(p, a) = −|a| − d_rg(p + a)``; the reference starts at −∞.  None left: the real goal's.
3. **Scores:** the entropy (nats) of DEAM's observer after the move (``Δ_g`` the accumulated, snapped
   Q-differences; ``d̃ = −(|Δ| − min |Δ|)``, ``P = softmax(d̃ / T_obs)``).
4. **Selection:** ``"argmax"``: the highest entropy (ties within 1e-9: uniformly at random with a
   generator, else the real goal's proposal when tied, then the lowest goal index); ``"softmax"``:
   sample ``∝ exp(H / τ)``.  One uniform number per step, drawn from the generator up front; the walk
   runs in Numba (:func:`planners.continuous._kernels.deam_walk`).

The walk is capped at ``4 × (honest steps) + 50`` steps and then finished honestly
(``info["truncated"]``).  The learned (tabular Q) sub-agents of the grid do not carry over: a table
over the plane has no cells; the continuous DEAM uses the exact values only.
"""

from __future__ import annotations

import numpy as np

from dpp.continuous import ContinuousProblem, PointTrajectory, problem_cost_to_go
from dpp.errors import InvalidProblemError

from . import _kernels as K
from .common import cut_polyline, honest_polyline, honest_step_count

__all__ = ["continuous_deam_path"]

EPS = 1e-9


def continuous_deam_path(
    problem: ContinuousProblem,
    mode: str = "argmax",
    tau: float = 1.0,
    prune: float = 0.0,
    observer_temperature: float = 1.0,
    rng: np.random.Generator | None = None,
    max_steps: int | None = None,
) -> PointTrajectory:
    """One DEAM walk from the start to the true goal (see the module docstring).

    Returns
    -------
    PointTrajectory
        ``info``: ``truncated``, ``deam_steps``, ``tau``, ``prune``, ``mode``, ``entropies`` (nats, after
        each DEAM step), ``n_candidates`` (surviving proposals per step).

    Raises
    ------
    InvalidProblemError
        Unknown mode, softmax without ``rng`` or with ``tau <= 0``.
    """
    if mode not in ("argmax", "softmax"):
        raise InvalidProblemError(f"DEAM mode must be 'argmax' or 'softmax', got {mode!r}")
    if mode == "softmax" and rng is None:
        raise InvalidProblemError("softmax selection samples: pass rng=np.random.default_rng(seed)")
    if mode == "softmax" and not (np.isfinite(tau) and tau > 0):
        raise InvalidProblemError(f"tau has decayed to {tau!r}; softmax selection needs tau > 0")
    ctg = problem_cost_to_go(problem)
    rg = problem.true_goal
    honest_steps = honest_step_count(problem, rg)
    cap = 4 * honest_steps + 50 if max_steps is None else int(max_steps)
    if cap < 1:
        raise InvalidProblemError(f"max_steps must be >= 1, got {max_steps!r}")
    uniforms = np.zeros(cap) if rng is None else rng.random(cap)
    _, lattice, quadrants = problem.world.corners
    pts, entropies, n_cand, status, dists = K.deam_walk(
        problem.world.blocked, ctg.graph.nodes, lattice, quadrants, ctg.node_dist, ctg.next_node, ctg.goals, rg,
        float(problem.start[0]), float(problem.start[1]), float(problem.step), cap, mode == "softmax", float(tau),
        float(prune), float(observer_temperature), rng is not None, uniforms,
    )
    truncated = bool(status == 1)
    out = pts
    deam_steps = len(out) - 1
    if truncated:
        rest = cut_polyline(honest_polyline(problem, rg, out[-1]), problem.step)
        out = np.vstack([out, rest[1:]])
    traj = PointTrajectory.from_points(
        out,
        {"truncated": truncated, "deam_steps": deam_steps, "steps_capped": cap, "tau": float(tau),
         "prune": float(prune), "mode": mode, "entropies": entropies.tolist(), "n_candidates": n_cand.tolist()},
    )
    if not truncated:  # the walk queried d_g at every point it visited: the observer need not again
        traj.remember_distances(ctg, dists)
    return traj
