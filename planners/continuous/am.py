"""AM, the ambiguity model of Liu et al., in the continuous domain.

The grid rule (:mod:`planners.am`) with its moves replaced by candidate steps and its no-revisit rule
by a progress rule.  One step at point ``p``:

1. **Candidates.**  The honest step (along the shortest path to the real goal, at most the step
   length ``ℓ``, ending exactly on a vertex or the goal) and ``n_headings`` full steps ``p + ℓ(cos θ_k,
   sin θ_k)``, ``θ_k = 2πk / n_headings``.  A candidate ``p'`` is *allowed* when its segment is free and
   it makes progress toward the real goal of at least ``κ`` per unit moved:
   ``d_rg(p) - d_rg(p') ≥ κ |p' - p|`` (the honest step always is: its progress is its length).
   The progress rule bounds the path: every step pays for its length with ``κ`` times as much
   progress, so the cost is at most ``C* / κ``, and near the goal (``d_rg < κ ℓ``) only the honest
   step is left, which ends the walk on the goal.  On the grid AM's candidates must merely not
   increase ``d_rg`` (``κ = 0``), its no-revisit rule prevents loops; in the plane a point is never
   revisited exactly, so ``κ > 0`` does that work.
2. **No active fake goal:** take the honest step (the highest ``Q_rg(p, a) = -|a| - d_rg(p')``).
3. **Else** score every allowed candidate with ``[Σ_g + Q-difference_g]`` for the active fake goals that
   it does not diverge from (``d_g(p') ≤ d_g(p)``) and the real goal; divide by the sum when it is > 0;
   ``P ∝ exp(-score)``; take the highest entropy (bits; ties within 1e-9), then the highest
   ``Q_rg``, then the lowest candidate index (the honest step first, then ``k``).
4. **Fake goals:** an active fake goal is dropped when ``p`` is within ``goal_radius`` of it (passed)
   or the chosen step diverges from it; a dropped, unpassed one is re-added when ``p`` is at least as
   close as every earlier point and the step does not diverge from it.
5. ``Σ_g`` accumulates the chosen step's snapped Q-difference for every goal.

The walk stops on the real goal.  It is deterministic.

Default κ
---------
:data:`DEFAULT_KAPPA` = 0.35 gives a mean cost ratio of 1.39 over the 40 ``drl-N-c`` problems (min
1.05, max 1.77), as grid AM's 1.33–1.4; measured (64 headings, step 1): κ = 0.3: 1.43, 0.35: 1.39,
0.4: 1.35, 0.5: 1.29, 0.6: 1.22, 0.7: 1.17.  Larger κ hugs the honest path (κ = 1 is honest), smaller
κ wanders further.
"""

from __future__ import annotations

import numpy as np

from dpp.continuous import ContinuousProblem, PointTrajectory, problem_cost_to_go
from dpp.errors import InvalidProblemError, PlanningError

from .common import cut_polyline, headings, honest_next, honest_polyline, snap

__all__ = ["continuous_am_path", "DEFAULT_KAPPA", "DEFAULT_HEADINGS", "GOAL_RADIUS"]

#: The default progress rate κ of AM's candidates (see the module docstring).
DEFAULT_KAPPA = 0.35
#: Candidate headings per step.
DEFAULT_HEADINGS = 64
#: A fake goal counts as passed within this distance (map units; Lewis & Miller's goal tolerance).
GOAL_RADIUS = 0.5
#: Tolerance of the "diverges" and entropy comparisons.
EPS = 1e-9


def _entropies(sigma, qd, include):
    """AM's score entropy (bits) of each candidate: rows of ``qd`` (K, G), goals where ``include``."""
    scores = np.where(include, sigma[None, :] + qd, 0.0)
    total = scores.sum(axis=1, keepdims=True)
    scores = np.where(total > 0, scores / np.where(total > 0, total, 1.0), scores)
    z = np.where(include, -scores, -np.inf)
    z = z - z.max(axis=1, keepdims=True)
    e = np.where(include, np.exp(z), 0.0)
    pr = e / e.sum(axis=1, keepdims=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        return -np.where(pr > 0, pr * np.log2(np.where(pr > 0, pr, 1.0)), 0.0).sum(axis=1)


def continuous_am_path(
    problem: ContinuousProblem,
    kappa: float = DEFAULT_KAPPA,
    n_headings: int = DEFAULT_HEADINGS,
    goal_radius: float = GOAL_RADIUS,
    max_steps: int | None = None,
    record: bool = False,
) -> PointTrajectory:
    """AM's ambiguous walk from the start to the true goal (see the module docstring).

    Parameters
    ----------
    problem : ContinuousProblem
    kappa : float
        Progress rate in (0, 1]: an allowed candidate gains ``κ`` of cost-to-go per unit moved.
    n_headings : int
        Full-step headings per step.
    goal_radius : float
        Radius (map units) within which a fake goal counts as passed.
    max_steps : int, optional
        Step cap (default ``C* / (κ ℓ)`` plus slack for short honest steps); a capped walk finishes
        along the shortest path with ``info["truncated"]`` True (never observed on ``drl-N-c``).
    record : bool
        Keep every step's candidates in ``info["steps"]`` (for tests): ``candidates`` (K, 2),
        ``allowed`` (K,), ``entropy`` (K,), ``chosen``.

    Returns
    -------
    PointTrajectory
        ``info``: ``truncated``, ``kappa``, ``n_headings``.

    Raises
    ------
    InvalidProblemError
        ``kappa`` outside (0, 1], a bad ``n_headings`` or ``goal_radius``.
    """
    k = float(kappa)
    if not 0 < k <= 1:
        raise InvalidProblemError(f"kappa must be in (0, 1] (1 is the honest path), got {kappa!r}")
    key = (id(problem.world), problem.start, problem.goals, problem.true_goal, problem.step, k, int(n_headings),
           float(goal_radius), max_steps)
    hit = _PATHS.get(key)
    if hit is not None and hit[0] is problem.world and not record:  # the walk is deterministic
        return PointTrajectory(hit[1].points, dict(hit[1].info))
    if not goal_radius >= 0:
        raise InvalidProblemError(f"goal_radius must be >= 0, got {goal_radius!r}")
    dirs = headings(n_headings) * problem.step
    ctg = problem_cost_to_go(problem)
    rg = problem.true_goal
    n_goals = problem.n_goals
    goals = np.asarray(problem.goals)
    fake = np.ones(n_goals, dtype=bool)
    fake[rg] = False
    p = np.asarray(problem.start, dtype=np.float64)
    d = ctg.distance(p[None])[0]
    c_star = float(d[rg])
    cap = int(np.ceil(c_star / (k * problem.step))) * 2 + 100 if max_steps is None else int(max_steps)
    sigma = np.zeros(n_goals)
    active = fake.copy()
    passed = np.zeros(n_goals, dtype=bool)
    closest = np.full(n_goals, np.inf)
    pts = [p]
    log = []
    truncated = False
    while not np.array_equal(p, goals[rg]):
        if len(pts) > cap:
            truncated = True
            break
        cand = np.vstack([honest_next(problem, p, rg), p + dirs])
        free = problem.world.segments_free(np.repeat(p[None], len(cand), axis=0), cand)
        free[0] = True
        # the progress rule needs the real goal's cost-to-go only: the other goals' for the allowed
        # candidates alone (a cone around the honest direction)
        lengths = np.hypot(*(cand - p).T)
        d_rg = np.full(len(cand), np.inf)
        d_rg[free] = ctg._query(cand[free], check=False, goals=[rg])[0][:, 0]
        allowed = free & (d[rg] - d_rg >= k * lengths - EPS)
        allowed[0] = True
        dn = np.full((len(cand), n_goals), np.inf)
        dn[allowed] = ctg._query(cand[allowed], check=False)[0]
        idx = np.flatnonzero(allowed)
        qd = snap(lengths[idx, None] + dn[idx] - d[None, :])
        q_rg = -lengths[idx] - dn[idx, rg]
        if active.any():
            include = (active[None, :] & (dn[idx] <= d[None, :] + EPS)) | ~fake[None, :]
            ent = _entropies(sigma, qd, include)
            best = np.flatnonzero(ent >= ent.max() - EPS)
            best = best[q_rg[best] >= q_rg[best].max() - EPS]
            j = int(best[0])
        else:
            ent = None
            j = 0  # the honest step: the highest Q_rg
        chosen = int(idx[j])
        if record:
            e_all = np.full(len(cand), np.nan)
            if ent is not None:
                e_all[idx] = ent
            log.append({"candidates": cand, "allowed": allowed, "entropy": e_all, "chosen": chosen,
                        "active": active.copy()})
        d_new = dn[chosen]
        for g in np.flatnonzero(fake):
            if active[g]:
                if np.hypot(*(p - goals[g])) <= goal_radius:
                    passed[g] = True
                    active[g] = False
                elif d_new[g] > d[g] + EPS:
                    active[g] = False
            elif not passed[g] and d[g] <= closest[g] + EPS and d_new[g] <= d[g] + EPS:
                active[g] = True
        sigma += qd[j]
        closest = np.minimum(closest, d)
        p = cand[chosen]
        d = d_new
        pts.append(p)
    out = np.array(pts)
    if truncated:
        rest = cut_polyline(honest_polyline(problem, rg, out[-1]), problem.step)
        out = np.vstack([out, rest[1:]])
    info = {"truncated": truncated, "kappa": k, "n_headings": int(n_headings)}
    if record:
        info["steps"] = log
    path = PointTrajectory.from_points(out, info)
    if not record:
        if len(_PATHS) > 256:
            _PATHS.clear()
        _PATHS[key] = (problem.world, path)
    return path


#: Memo of finished walks (deterministic in their arguments): the repeated game replans every episode.
_PATHS: dict = {}


