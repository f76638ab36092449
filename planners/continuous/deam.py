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
   sample ``∝ exp(H / τ)``.

The walk is capped at ``4 × (honest steps) + 50`` steps and then finished honestly
(``info["truncated"]``).  The learned (tabular Q) sub-agents of the grid do not carry over: a table
over the plane has no cells; the continuous DEAM uses the exact values only.
"""

from __future__ import annotations

import numpy as np

from dpp.continuous import ContinuousProblem, PointTrajectory, problem_cost_to_go
from dpp.errors import InvalidProblemError

from .common import cut_polyline, honest_polyline, honest_targets, snap

__all__ = ["continuous_deam_path"]

EPS = 1e-9


def _deam_entropy_rows(delta: np.ndarray, temperature: float) -> np.ndarray:
    """Entropy (nats) of softmax(−(|Δ| − min |Δ|) / T) per row of ``delta`` (K, G)."""
    mag = np.abs(delta)
    z = -(mag - mag.min(axis=1, keepdims=True)) / temperature
    z = z - z.max(axis=1, keepdims=True)
    e = np.exp(z)
    pr = e / e.sum(axis=1, keepdims=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        return -np.where(pr > 0, pr * np.log(np.where(pr > 0, pr, 1.0)), 0.0).sum(axis=1)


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
    goals = np.asarray(problem.goals)
    n_goals = problem.n_goals
    honest_steps = len(cut_polyline(honest_polyline(problem, rg), problem.step)) - 1
    cap = 4 * honest_steps + 50 if max_steps is None else int(max_steps)
    p = np.asarray(problem.start, dtype=np.float64)
    d = ctg.distance(p[None])[0]
    sigma = np.zeros(n_goals)  # accumulated divergence, <= 0
    q_ref = -np.inf
    pts = [p]
    entropies: list[float] = []
    n_cand: list[int] = []
    truncated = False
    while not np.array_equal(p, goals[rg]):
        if len(pts) > cap:
            truncated = True
            break
        owners = np.array([g for g in range(n_goals) if not np.array_equal(p, goals[g])])
        props = honest_targets(problem, p)[owners]
        dn, _ = ctg._query(props, check=False)  # honest steps land in free space
        lengths = np.hypot(*(props - p).T)
        q_rg = -lengths - dn[:, rg]
        keep = q_rg - q_ref > prune
        if not keep.any():
            keep = owners == rg
        idx = np.flatnonzero(keep)
        delta = sigma[None, :] - snap(lengths[idx, None] + dn[idx] - d[None, :])
        ent = _deam_entropy_rows(delta, observer_temperature)
        if mode == "softmax":
            w = np.exp((ent - ent.max()) / tau)
            j = int(rng.choice(idx.size, p=w / w.sum()))
        else:
            tied = np.flatnonzero(ent >= ent.max() - EPS)
            if rng is not None:
                j = int(tied[int(rng.integers(tied.size))])
            else:
                own = owners[idx[tied]]
                j = int(tied[np.flatnonzero(own == rg)[0]]) if (own == rg).any() else int(tied[0])
        k = int(idx[j])
        entropies.append(float(ent[j]))
        n_cand.append(int(idx.size))
        sigma = delta[j]
        q_ref = float(q_rg[k])
        p = props[k]
        d = dn[k]
        pts.append(p)
    out = np.array(pts)
    deam_steps = len(out) - 1
    if truncated:
        rest = cut_polyline(honest_polyline(problem, rg, out[-1]), problem.step)
        out = np.vstack([out, rest[1:]])
    return PointTrajectory.from_points(
        out,
        {"truncated": truncated, "deam_steps": deam_steps, "steps_capped": cap, "tau": float(tau),
         "prune": float(prune), "mode": mode, "entropies": entropies, "n_candidates": n_cand},
    )
