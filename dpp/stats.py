"""Statistics of experiments, the one copy every layer uses.

* Confidence intervals: :func:`bootstrap_ci` / :func:`mean_ci` (percentile bootstrap of a mean, for the
  experiment summaries), :func:`paired_t_interval` (Student-t interval of paired differences, for few
  seeds and the rationality checks of :mod:`observers.rational`), :func:`wilson_interval` (a binomial
  proportion, for the pirates' capture rates).
* α-averaged beliefs: :func:`alpha_averaged` / :func:`alpha_averaged_by_length`, a belief curve's exact
  mean over a uniformly drawn prefix fraction.
"""

from __future__ import annotations

import math

import numpy as np

from dpp.errors import DPPError

__all__ = ["alpha_averaged_by_length", "bootstrap_ci", "mean_ci", "paired_t_interval", "wilson_interval", "alpha_averaged",
           "DEFAULT_RESAMPLES"]

#: Bootstrap resamples used by the experiment summaries.
DEFAULT_RESAMPLES = 10_000


def bootstrap_ci(values, confidence: float = 0.95, n_resamples: int = DEFAULT_RESAMPLES, seed: int = 0) -> tuple[float, float]:
    """Percentile bootstrap confidence interval of the mean.

    Draws ``n_resamples`` resamples of size ``n`` with replacement, as one call
    ``numpy.random.default_rng(seed).integers(0, n, size=(n_resamples, n))``, takes each resample's
    mean and returns the ``(1 - confidence) / 2`` and ``(1 + confidence) / 2`` quantiles of those
    means (numpy's default linear interpolation between order statistics).

    Parameters
    ----------
    values : array_like, shape (n,)
        The observations (finite numbers), e.g. one per (problem, seed) run.
    confidence : float
        In (0, 1); 0.95 by default.
    n_resamples : int
        Number of bootstrap resamples (at least 1).
    seed : int
        Seed of the resampling generator (the same seed gives the same interval).

    Returns
    -------
    (lo, hi) : tuple of float
        ``(nan, nan)`` for an empty sample; ``(x, x)`` for a single observation ``x``.

    Raises
    ------
    DPPError
        A non-finite value, ``confidence`` outside (0, 1) or ``n_resamples < 1``.
    """
    x = np.asarray(values, dtype=np.float64).reshape(-1)
    if not 0.0 < confidence < 1.0:
        raise DPPError(f"confidence must be in (0, 1), got {confidence!r}; e.g. 0.95")
    if int(n_resamples) != n_resamples or n_resamples < 1:
        raise DPPError(f"n_resamples must be a positive integer, got {n_resamples!r}")
    if not np.all(np.isfinite(x)):
        raise DPPError("bootstrap_ci needs finite values; drop missing (NaN) observations first")
    n = x.shape[0]
    if n == 0:
        return (math.nan, math.nan)
    rng = np.random.default_rng(int(seed))
    idx = rng.integers(0, n, size=(int(n_resamples), n))
    means = x[idx].mean(axis=1)
    lo, hi = np.quantile(means, [(1.0 - confidence) / 2.0, (1.0 + confidence) / 2.0])
    return (float(lo), float(hi))


def mean_ci(values, confidence: float = 0.95, n_resamples: int = DEFAULT_RESAMPLES, seed: int = 0) -> dict:
    """``{"mean", "ci_lo", "ci_hi", "n"}`` of the finite entries of ``values`` (None and NaN are dropped).

    ``mean`` and the interval are None when no value is left (JSON ``null``).
    """
    x = np.array([v for v in values if v is not None and math.isfinite(float(v))], dtype=np.float64)
    if x.size == 0:
        return {"mean": None, "ci_lo": None, "ci_hi": None, "n": 0}
    lo, hi = bootstrap_ci(x, confidence, n_resamples, seed)
    return {"mean": float(x.mean()), "ci_lo": lo, "ci_hi": hi, "n": int(x.size)}


def paired_t_interval(a, b, confidence: float = 0.95) -> dict:
    """Mean of the paired differences ``a − b`` with its Student-t confidence interval.

    For few pairs (e.g. 5 seeds of one problem) a percentile bootstrap is too narrow; the t interval
    ``d̄ ± t((1 + c) / 2, n − 1) · s_d / √n`` is the textbook paired interval.

    Parameters
    ----------
    a, b : array_like, shape (n,)
        Paired observations (e.g. a learner's and its frozen control's P(G*) on the same seeds).
    confidence : float
        In (0, 1).

    Returns
    -------
    dict
        ``mean``, ``ci_lo``, ``ci_hi``, ``n`` (the interval is ``(mean, mean)`` for one pair, None for none),
        ``excludes_zero``.

    Examples
    --------
    >>> r = paired_t_interval([1.0, 2.0, 3.0], [0.0, 0.0, 0.0])
    >>> round(r["mean"], 3), round(r["ci_lo"], 3), round(r["ci_hi"], 3)
    (2.0, -0.484, 4.484)
    """
    from scipy.stats import t

    d = np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64)
    if d.ndim != 1:
        raise DPPError("paired_t_interval needs two 1-D samples of the same length")
    if not 0.0 < confidence < 1.0:
        raise DPPError(f"confidence must be in (0, 1), got {confidence!r}; e.g. 0.95")
    n = d.size
    if n == 0:
        return {"mean": None, "ci_lo": None, "ci_hi": None, "n": 0, "excludes_zero": False}
    m = float(d.mean())
    if n == 1:
        return {"mean": m, "ci_lo": m, "ci_hi": m, "n": 1, "excludes_zero": False}
    half = float(t.ppf((1.0 + confidence) / 2.0, n - 1) * d.std(ddof=1) / math.sqrt(n))
    lo, hi = m - half, m + half
    return {"mean": m, "ci_lo": lo, "ci_hi": hi, "n": int(n), "excludes_zero": bool(lo > 0 or hi < 0)}


def wilson_interval(successes: int, trials: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (95 % for the default ``z``).

    Parameters
    ----------
    successes, trials : int
        ``0 <= successes <= trials``, ``trials >= 1``.
    z : float
        Standard-normal quantile of the two-sided level.

    Returns
    -------
    (float, float)
        Lower and upper bound in [0, 1]; unlike the normal approximation it stays informative at 0
        and ``trials`` successes (e.g. 0 of 100 gives (0, 0.037)).
    """
    n, k = int(trials), int(successes)
    if n < 1 or not 0 <= k <= n:
        raise DPPError(f"a Wilson interval needs 0 <= successes <= trials and trials >= 1, got {k} of {n}")
    p = k / n
    den = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return max(0.0, centre - half), min(1.0, centre + half)


def alpha_averaged(p_along, base_steps: int, lo: float, hi: float) -> float:
    """``E_α[p[⌊α · base_steps⌋]]`` for ``α ~ U[lo, hi]``, exactly.

    ``p[i]`` is a belief after observing ``i`` moves (e.g. ``P(G*)`` along a path, length ``T + 1``).
    Index ``i`` is observed for the α in ``[i / base_steps, (i + 1) / base_steps) ∩ [lo, hi]``; the
    result weighs each ``p[i]`` by that interval's length over ``hi - lo``.  Indices past the path's
    end are clipped to its last cell.

    Parameters
    ----------
    p_along : array_like, shape (T + 1,)
    base_steps : int
        The length the fraction applies to: the path's own ``T``, or another length (the honest
        path's, for a length-matched prefix).
    lo, hi : float
        ``0 <= lo <= hi <= 1``.

    Returns
    -------
    float
        For ``lo == hi``, ``p[⌊lo · base_steps⌋]``.
    """
    p = np.asarray(p_along, dtype=np.float64).reshape(-1)
    if p.size == 0:
        raise DPPError("alpha_averaged needs at least one belief value")
    if not 0.0 <= lo <= hi <= 1.0:
        raise DPPError(f"need 0 <= lo <= hi <= 1, got ({lo}, {hi})")
    L = int(base_steps)
    if L < 0:
        raise DPPError(f"base_steps must be >= 0, got {base_steps}")
    last = p.size - 1
    if L == 0:
        return float(p[0])
    if hi == lo:
        return float(p[min(int(np.floor(lo * L + 1e-9)), last)])
    i = np.arange(L + 1)
    left = np.maximum(i / L, lo)
    right = np.minimum((i + 1) / L, hi)
    w = np.clip(right - left, 0.0, None)
    return float(np.dot(w, p[np.minimum(i, last)]) / (hi - lo))


def alpha_averaged_by_length(p_along, arc, total: float, lo: float, hi: float) -> float:
    """``E_α[p[i(α)]]`` for ``α ~ U[lo, hi]``, exactly, with prefixes by arc length.

    ``i(α)`` is the number of whole moves within arc length ``α · total`` (the largest ``i`` with
    ``arc[i] ≤ α · total``; :func:`dpp.metrics.prefix_index_by_length` for ``total`` = the path's
    length, the length-matched prefix for ``total`` = the optimal cost), so index ``i`` is observed for
    the α in ``[arc[i] / total, arc[i + 1] / total) ∩ [lo, hi]`` (the last index up to ``hi``).

    Parameters
    ----------
    p_along : array_like, shape (T + 1,)
        A belief after observing ``i`` moves.
    arc : array_like, shape (T + 1,)
        Arc length walked after ``i`` moves (``arc[0] = 0``, non-decreasing).
    total : float
        The length the fraction applies to (> 0).
    lo, hi : float
        ``0 <= lo <= hi <= 1``.
    """
    p = np.asarray(p_along, dtype=np.float64).reshape(-1)
    a = np.asarray(arc, dtype=np.float64).reshape(-1)
    if p.size == 0 or a.shape != p.shape:
        raise DPPError(f"alpha_averaged_by_length needs beliefs and arc lengths of one shape, got {p.shape} and {a.shape}")
    if not 0.0 <= lo <= hi <= 1.0:
        raise DPPError(f"need 0 <= lo <= hi <= 1, got ({lo}, {hi})")
    if not (np.isfinite(total) and total > 0):
        raise DPPError(f"total must be a positive length, got {total!r}")
    if hi == lo:
        return float(p[int(np.searchsorted(a, lo * total + 1e-9, side="right")) - 1])
    start = a / total
    end = np.append(start[1:], np.inf)
    w = np.clip(np.minimum(end, hi) - np.maximum(start, lo), 0.0, None)
    return float(np.dot(w, p) / (hi - lo))

