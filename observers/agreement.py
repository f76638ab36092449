"""Agreement between two goal observers' posteriors: the figures of the rational-observer check.

Every function takes posteriors as arrays of shape (T + 1, G) (one row per prefix of a trajectory, one
column per candidate goal) and weighs each trajectory the same: a prefix of a T-step trajectory has
weight 1 / (T + 1).  :func:`observers.rational.rational_check` combines them into a verdict; they are
also usable alone (e.g. to compare two learned observers).

* :func:`expected_calibration_error`: ECE of the top-goal confidence (equal-width bins);
* :func:`weighted_spearman`, :func:`weighted_kendall`: weighted Spearman ρ and Kendall τ-b (ties handled;
  with equal weights the ordinary coefficients, checked against scipy in the tests);
* :func:`tempered`, :func:`fit_temperature`: ``P_β ∝ P^β`` and the maximum-likelihood β of a reference on
  labelled paths (bounded by :data:`BETA_BOUNDS`);
* :func:`true_goal_rank_agreement`: whether the true goal holds the same rank in both posteriors.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from dpp.errors import TrainingError

from .base import TIE_RTOL, tied_maxima

__all__ = [
    "BETA_BOUNDS",
    "expected_calibration_error",
    "weighted_spearman",
    "weighted_kendall",
    "tempered",
    "fit_temperature",
    "true_goal_rank_agreement",
]

#: The range of the fitted temperature β (a fit at a bound is reported as such: ``beta_at_bound``).
BETA_BOUNDS: tuple[float, float] = (1e-2, 1e2)

def expected_calibration_error(posteriors: Sequence[np.ndarray], labels: Sequence[int], n_bins: int = 10) -> float:
    """ECE of the top-goal confidence over every prefix of labelled trajectories.

    Parameters
    ----------
    posteriors : sequence of (T_i + 1, G) arrays
    labels : sequence of int
        The goal of each trajectory.
    n_bins : int
        Equal-width confidence bins on [0, 1].

    Returns
    -------
    float
        ``Σ_b (n_b / N) · |accuracy_b − confidence_b|``.
    """
    conf = np.concatenate([p.max(axis=1) for p in posteriors])
    correct = np.concatenate([(p.argmax(axis=1) == int(lab)).astype(np.float64) for p, lab in zip(posteriors, labels)])
    bins = np.clip((conf * n_bins).astype(np.int64), 0, n_bins - 1)
    n = np.bincount(bins, minlength=n_bins).astype(np.float64)
    s_conf = np.bincount(bins, weights=conf, minlength=n_bins)
    s_acc = np.bincount(bins, weights=correct, minlength=n_bins)
    used = n > 0
    return float(np.sum(np.abs(s_acc[used] - s_conf[used])) / conf.size)


def _weighted_midranks(v: np.ndarray, w: np.ndarray) -> np.ndarray:
    values, inverse = np.unique(v, return_inverse=True)
    tot = np.bincount(inverse, weights=w, minlength=values.size)
    below = np.concatenate([[0.0], np.cumsum(tot)[:-1]])
    return (below + 0.5 * tot)[inverse]


def weighted_spearman(x: np.ndarray, y: np.ndarray, w: np.ndarray | None = None) -> float:
    """Spearman's ρ with observation weights: the weighted Pearson correlation of weighted mid-ranks.

    The weighted mid-rank of ``x_i`` is the weight of the values below it plus half the weight of the
    values equal to it, so integer weights give exactly Spearman's ρ of the data with every
    observation repeated ``w_i`` times.

    Parameters
    ----------
    x, y : (n,) arrays
    w : (n,) array of positive weights, optional (default equal: the ordinary Spearman ρ)

    Returns
    -------
    float
        In [-1, 1]; 0 when either variable is constant.
    """
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    w = np.ones_like(x) if w is None else np.asarray(w, dtype=np.float64)
    rx, ry = _weighted_midranks(x, w), _weighted_midranks(y, w)
    w = w / w.sum()
    dx, dy = rx - w @ rx, ry - w @ ry
    den = np.sqrt((w @ (dx * dx)) * (w @ (dy * dy)))
    return float((w @ (dx * dy)) / den) if den > 0 else 0.0


def weighted_kendall(x: np.ndarray, y: np.ndarray, w: np.ndarray | None = None, chunk: int = 512) -> float:
    """Kendall's τ-b with pair weights ``w_i · w_j`` (default equal: the ordinary τ-b).

    ``τ = Σ w_i w_j sgn(x_i − x_j) sgn(y_i − y_j) / sqrt(Σ w_i w_j [x_i ≠ x_j] · Σ w_i w_j [y_i ≠ y_j])``
    over all pairs; O(n²) time in chunks of ``chunk`` rows, O(chunk · n) memory.

    Returns
    -------
    float
        In [-1, 1]; 0 when either variable is constant.
    """
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    w = np.ones_like(x) if w is None else np.asarray(w, dtype=np.float64)
    num = nx = ny = 0.0
    for i in range(0, x.size, chunk):
        sx = np.sign(x[i : i + chunk, None] - x[None, :])
        sy = np.sign(y[i : i + chunk, None] - y[None, :])
        ww = w[i : i + chunk, None] * w[None, :]
        num += float(np.sum(ww * sx * sy))
        nx += float(np.sum(ww * (sx != 0)))
        ny += float(np.sum(ww * (sy != 0)))
    den = np.sqrt(nx * ny)
    return float(num / den) if den > 0 else 0.0


def _agreement(learned: np.ndarray, cost: np.ndarray) -> np.ndarray:
    """Per row: the learned argmax is among the cost-based argmaxes, ties within :data:`TIE_RTOL`.

    The tolerance matters: the cost-based posteriors come from Q-differences snapped to 1e-6, and on
    the ambiguous stretches of AM and DEAM paths (two or three goals exactly tied in exact arithmetic)
    a 1e-9 tolerance broke the tie by that rounding and counted a learned observer that picked another
    of the tied goals as disagreeing.
    """
    tied = tied_maxima(cost)
    return tied[np.arange(learned.shape[0]), learned.argmax(axis=1)]


def tempered(posterior: np.ndarray, beta: float) -> np.ndarray:
    """The posterior at inverse temperature ``beta``: each row ``∝ P^β``, shape as ``posterior``.

    For AM's observer under a uniform prior this is exactly AM's observer at rationality β (its
    logits are β times the Q-differences); zero probabilities stay zero, ties stay tied and the
    ordering of the goals in every row is kept.
    """
    p = np.asarray(posterior, dtype=np.float64)
    with np.errstate(divide="ignore"):
        logits = float(beta) * np.log(p)
    logits -= np.max(logits, axis=-1, keepdims=True)
    e = np.exp(logits)
    return e / e.sum(axis=-1, keepdims=True)


def _path_cross_entropy(reference: Sequence[np.ndarray], target: Sequence[np.ndarray], beta: float) -> np.ndarray:
    """Per trajectory: the mean over its prefixes of ``−Σ_g target · log P_β`` (nats), shape (n,)."""
    out = np.empty(len(reference))
    for i, (ref, tgt) in enumerate(zip(reference, target)):
        with np.errstate(divide="ignore"):
            logits = beta * np.log(np.asarray(ref, dtype=np.float64))
        m = np.max(logits, axis=1, keepdims=True)
        log_z = m[:, 0] + np.log(np.exp(logits - m).sum(axis=1))
        # a goal the reference rules out (P = 0) but the target gives mass: floored at log 1e-12
        log_p = np.maximum(logits - log_z[:, None], np.log(1e-12))
        out[i] = float(-(np.asarray(tgt) * log_p).sum(axis=1).mean())
    return out


def _cross_entropy(reference: Sequence[np.ndarray], target: Sequence[np.ndarray], beta: float) -> float:
    """Mean over the trajectories of :func:`_path_cross_entropy` (every trajectory weighs the same)."""
    return float(_path_cross_entropy(reference, target, beta).mean()) if len(reference) else 0.0


def fit_temperature(reference: Sequence[np.ndarray], target: Sequence, bounds: tuple[float, float] = BETA_BOUNDS) -> float:
    """One-dimensional maximum-likelihood temperature of a reference observer.

    Parameters
    ----------
    reference : sequence of (T_i + 1, G) arrays
        The reference's posteriors after every prefix of each trajectory.
    target : sequence of (T_i + 1, G) arrays, or of int
        Soft labels (another observer's posteriors: the reference is fitted *to* that observer) or
        one goal per trajectory (the true goals: the reference is fitted to the data).
    bounds : (float, float)
        The search range of β.

    Returns
    -------
    float
        β maximising the mean per-prefix log-likelihood ``Σ_g target · log P_β`` with ``P_β ∝ P^β``
        (:func:`tempered`), every trajectory weighing the same (bounded Brent search on log β).
    """
    from scipy.optimize import minimize_scalar

    if len(reference) == 0:
        raise TrainingError("a temperature fit needs at least one trajectory")
    soft = [_one_hot([ref], [tgt])[0] if np.ndim(tgt) == 0 else np.asarray(tgt, dtype=np.float64)
            for ref, tgt in zip(reference, target)]
    lo, hi = np.log(bounds[0]), np.log(bounds[1])
    res = minimize_scalar(lambda lb: _cross_entropy(reference, soft, float(np.exp(lb))), bounds=(lo, hi),
                          method="bounded", options={"xatol": 1e-7})
    return float(np.exp(res.x))


def true_goal_rank_agreement(learned: np.ndarray, cost: np.ndarray, goal: int) -> np.ndarray:
    """Per row: the true goal's rank among the goals is the same in both posteriors.

    Ranks count the goals more probable (0: the most probable).  Values of the cost-based posterior
    within :data:`observers.base.TIE_RTOL` of each other are tied, and any rank the tie allows counts
    (as :func:`_agreement` does for the argmax); the learned observer's rank is its mid-rank (the mean
    of the ranks its exact ties span), so that an observer that ranks nothing (a uniform posterior:
    mid-rank (G − 1) / 2) does not agree by its ties.  Temperature-free: tempering (:func:`tempered`)
    keeps every row's order.
    """
    learned = np.asarray(learned, dtype=np.float64)
    cost = np.asarray(cost, dtype=np.float64)
    g = int(goal)
    rank_l = np.sum(learned > learned[:, g : g + 1], axis=1) + 0.5 * (np.sum(learned == learned[:, g : g + 1], axis=1) - 1)
    scale = np.maximum(np.abs(cost[:, g : g + 1]), 1e-300)
    above = cost > cost[:, g : g + 1] + TIE_RTOL * scale
    tied = np.abs(cost - cost[:, g : g + 1]) <= TIE_RTOL * scale
    lo = above.sum(axis=1)
    hi = lo + tied.sum(axis=1) - 1
    return (rank_l >= lo) & (rank_l <= hi)


def _one_hot(posteriors: Sequence[np.ndarray], labels: Sequence[int]) -> list[np.ndarray]:
    out = []
    for p, g in zip(posteriors, labels):
        one = np.zeros(np.shape(p))
        one[:, int(g)] = 1.0
        out.append(one)
    return out
