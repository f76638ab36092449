"""Rational-observer checks: does a learned observer behave like a cost-based one?

The paper's Assumption 1 (rational observer) asks that an observer's prediction preserves the
uncertainty ordering of its belief.  Taking a cost-based observer (AM's Q-difference Boltzmann observer
by default) as the reference belief, :func:`rational_check` measures a learned observer against it on a
suite of trajectories (:func:`trajectory_suite`: honest, noisy-honest, AM, DEAM, ds1–ds4, to every
candidate goal as the true goal), at every prefix of every trajectory:

``argmax_agreement``  share of prefixes where the learned argmax is among the cost-based argmaxes
                      (ties of the cost-based posterior all count, within the rounding of its
                      snapped Q-differences: :data:`observers.base.TIE_RTOL`);
``entropy_spearman``, ``entropy_kendall``
                      rank correlation of the two observers' posterior entropies across all prefixes
                      of the suite (the uncertainty ordering; Kendall's τ-b, ties handled);
``argmax_agreement_by_kind``
                      the argmax agreement of each suite kind alone (honest, noisy, AM, ...): a learned
                      observer can agree on 90 % of all prefixes and still on far fewer of the
                      deceptive ones, the paths RDPP puts in front of it; every kind must reach
                      ``min_kind_argmax_agreement``;
``tv_distance``       mean total-variation distance ½ Σ_g |P_learned − P_cost| over the prefixes;
``true_goal_rank_agreement``
                      share of prefixes where the true goal holds the same rank among the goals in both
                      posteriors (tied cost-based values: any of their ranks counts; the learned
                      observer's ties: its mid-rank);
``ece``               expected calibration error of the learned observer's top-goal confidence on
                      held-out honest trajectories (every prefix; 10 equal-width bins).

Every trajectory weighs the same: a prefix of a T-step trajectory has weight 1 / (T + 1) in the
means and in the (weighted) rank correlations, so that a long, looping path (DEAM's can run to
hundreds of steps) does not drown the others.  With equal weights the correlations are the ordinary
Spearman ρ and Kendall τ-b (:func:`weighted_spearman`, :func:`weighted_kendall`).

The reference's temperature, and when nearness to it is no test
--------------------------------------------------------------
A cost-based observer has a temperature that nothing in the problem fixes (AM's β = 1 per cost unit),
and three figures depend on it: ``entropy_spearman``, ``entropy_kendall`` and ``tv_distance``.  They
are measured against the reference at its *maximum-likelihood temperature on the held-out paths*:
``beta`` (:func:`fit_temperature`) maximises the likelihood of the held-out paths' true goals under
``P_β ∝ P_ref^β`` (:func:`tempered`; for AM's observer under a uniform prior exactly AM's observer at
rationality β), so both observers are compared at the temperature the same data give them, and the
observer under test cannot move its own reference.  (Fitted to the learned observer's posteriors
instead, the cross-entropy fit is mass-covering: it flattens the reference wherever the reference is
sure and the learned observer hedges, even where the two agree at β = 1, and a uniform observer drags
it to the bound; that β is reported as ``beta_to_learned``.)  The figures at the reference's own
temperature stay in the report (``unfitted``, with the old verdict).  The temperature-free figures
(argmax agreements, the true goal's rank, ECE) need no fit.

On open maps the temperature is not what separates the two observers: on a map without obstacles a
calibrated learned observer can predict the held-out goals far better than the reference at any
temperature, and then it must differ from it — it knows more than the Q-difference model — so its
distance to the reference is no test of rationality (the measurements: ``results/observer-check/``).
When the learned observer predicts the held-out goals better than the tempered reference (the 95 % t
interval of the paired per-path log-loss difference below 0: ``reference_outperformed``) the three
closeness figures are reported (``closeness``) but waived
(:attr:`RationalThresholds.waive_closeness_when_outperformed`); the temperature-free checks and ECE
still decide.  ``fit_beta=False`` compares at the reference's own temperature.

:class:`RationalThresholds` decide pass or fail (each threshold's reason in its docstring);
:class:`RationalReport` holds the figures, the per-kind breakdown, the held-out accuracy table and a
readable :meth:`~RationalReport.summary`.
"""

from __future__ import annotations

import importlib
from dataclasses import asdict, dataclass, field
from typing import Sequence

import numpy as np

from dpp.domain import domain_of
from dpp.errors import DPPError, TrainingError
from dpp.problem import Problem
from dpp.stats import paired_t_interval
from dpp.trajectory import Trajectory
from planners.am import am_path
from planners.honest import honest_path

from .base import TIE_RTOL, entropy_bits, tied_maxima

__all__ = [
    "SUITE_KINDS",
    "BETA_BOUNDS",
    "tempered",
    "fit_temperature",
    "true_goal_rank_agreement",
    "RationalThresholds",
    "RationalReport",
    "trajectory_suite",
    "expected_calibration_error",
    "weighted_spearman",
    "weighted_kendall",
    "rational_check",
]

#: Trajectory kinds of the default suite (DEAM and ds1–ds4 when their planners are importable).
SUITE_KINDS: tuple[str, ...] = ("honest", "noisy", "am", "deam", "ds1", "ds2", "ds3", "ds4")
#: The range of the fitted temperature β (a fit at a bound is reported as such: ``beta_at_bound``).
BETA_BOUNDS: tuple[float, float] = (1e-2, 1e2)


@dataclass(frozen=True)
class RationalThresholds:
    """Pass/fail thresholds of the rational-observer checks, and why each lies where it does.

    Each bar sits between sound observers (the default learned observers of several maps, open ones
    among them) and negative controls (a uniform observer, a network trained on permuted goal labels,
    a sound observer made over-confident); the figures of both, and the margins, are in
    ``results/observer-check/README.md``.

    Parameters
    ----------
    min_argmax_agreement : float
        Over the whole suite, 0.7: well below every sound observer, well above the controls, which
        agree only where their fixed answer happens to be among the reference's best goals.
    min_kind_argmax_agreement : float
        For every suite kind alone (``argmax_agreement_by_kind``), 0.6, lower than the overall bar: the
        deceptive kinds (AM, DEAM, ds1-ds4) are ambiguous for long stretches by design, where two
        sound observers may name different near-tied goals.
    min_true_goal_rank_agreement : float
        0.5: a sound observer gives the true goal the reference's rank on most prefixes; one that ranks
        the goals at random does so on about 1/|G| of them.
    min_entropy_spearman : float
        Against the tempered reference, 0.5: the uncertainty ordering must be clearly shared; a
        uniform posterior has a constant entropy (0 by definition), a permuted one a negative ρ.
    min_entropy_kendall : float
        0.35: the same bar as ρ ≥ 0.5 (Kendall's τ is about two thirds of Spearman's ρ for a monotone
        relation with noise).
    max_tv_distance : float
        Against the tempered reference, 0.3: between the sound observers' distances and the controls'.
    max_ece : float
        0.15: the check that catches confident error — a sound observer made over-confident agrees
        with the reference as well as before and only its calibration gives it away.
    waive_closeness_when_outperformed : bool
        The three closeness figures (entropy Spearman and Kendall, TV) measure how near the learned
        observer is to the reference.  When the learned observer predicts the held-out goals better
        than the reference at its fitted β (the 95 % t interval of the paired per-path log-loss
        difference lies below 0), nearness to the weaker predictor is no test of rationality: they
        are reported (``closeness``) but waived.  False: the check as before, closeness required of
        every observer.
    """

    min_argmax_agreement: float = 0.7
    min_kind_argmax_agreement: float = 0.6
    min_true_goal_rank_agreement: float = 0.5
    min_entropy_spearman: float = 0.5
    min_entropy_kendall: float = 0.35
    max_tv_distance: float = 0.3
    max_ece: float = 0.15
    waive_closeness_when_outperformed: bool = True


@dataclass
class RationalReport:
    """Figures of a rational-observer check (see the module docstring).

    Attributes
    ----------
    argmax_agreement, entropy_spearman, entropy_kendall, tv_distance, ece : float
    argmax_agreement_by_kind : dict
        ``{kind: agreement}`` over the prefixes of that suite kind alone (also in ``by_kind``).
    true_goal_rank_agreement : float
        Share of prefixes where the true goal has the same rank in both posteriors.
    beta : float or None
        The reference's fitted temperature: the β at which it best predicts the true goals of the
        held-out paths (:func:`fit_temperature`); ``entropy_spearman``, ``entropy_kendall`` and
        ``tv_distance`` are against the reference tempered by it.  None: not fitted (``fit_beta=False``).
    beta_at_bound : bool
        The fit hit :data:`BETA_BOUNDS`.
    beta_to_learned : float
        For context: the β that fits the reference to the learned observer's posteriors themselves
        (soft labels).  Far from ``beta`` when the two are confident in different places rather than
        to different degrees (the cross-entropy fit flattens the reference wherever it is sure and
        the learned observer hedges).
    unfitted : dict
        ``entropy_spearman``, ``entropy_kendall``, ``tv_distance`` against the reference at its own
        temperature, their ``checks`` and ``passed`` (the check as it was before the fit).
    log_loss : dict
        Mean per-prefix negative log-likelihood (nats) of the held-out true goals: ``learned``,
        ``cost_based`` (own temperature), ``cost_based_fitted`` (at ``beta``), and ``difference``:
        learned − fitted reference, ``[mean, lo, hi]`` (paired over the held-out paths, 95 % t interval).
    closeness : dict
        The closeness figures' own verdicts, before any waiver.
    reference_outperformed : bool
        The learned observer predicts the held-out goals better than the fitted reference (``hi < 0``);
        with ``waive_closeness_when_outperformed`` the closeness figures then do not decide.
    ece_cost_based : float
        The reference observer's ECE on the same held-out trajectories (for context; not checked).
    accuracy : dict
        ``{fraction: {"learned": acc, "cost_based": acc}}`` on the held-out honest trajectories.
    by_kind : dict
        Per suite kind: ``n``, ``argmax_agreement``, ``tv_distance``, mean entropies of both observers.
    checks : dict
        ``{figure: passed}``.
    passed : bool
        Every check passed.
    skipped : list of str
        Suite kinds left out (planner missing or failed), with the reason.
    """

    problem: str
    observer: str
    cost_observer: str
    n_trajectories: int
    n_prefixes: int
    argmax_agreement: float
    entropy_spearman: float
    entropy_kendall: float
    tv_distance: float
    ece: float
    ece_cost_based: float
    accuracy: dict
    by_kind: dict
    thresholds: RationalThresholds
    checks: dict
    passed: bool
    skipped: list = field(default_factory=list)
    n_heldout: int = 0
    argmax_agreement_by_kind: dict = field(default_factory=dict)
    true_goal_rank_agreement: float = float("nan")
    beta: float | None = None
    beta_at_bound: bool = False
    beta_to_learned: float | None = None
    unfitted: dict = field(default_factory=dict)
    log_loss: dict = field(default_factory=dict)
    closeness: dict = field(default_factory=dict)
    reference_outperformed: bool = False

    def to_dict(self) -> dict:
        """JSON-friendly dict (accuracy keyed by the fraction as a string, e.g. ``"0.5"``)."""
        d = asdict(self)
        d["accuracy"] = {str(f): v for f, v in self.accuracy.items()}
        return d

    def _worst_kind(self) -> str:
        by = self.argmax_agreement_by_kind
        return min(by, key=by.get) if by else "-"

    def summary(self) -> str:
        """A readable multi-line summary."""
        t = self.thresholds
        rows = [
            ("argmax agreement", self.argmax_agreement, f">= {t.min_argmax_agreement}", "argmax_agreement"),
            (f"  worst kind ({self._worst_kind()})", min(self.argmax_agreement_by_kind.values(), default=float("nan")),
             f">= {t.min_kind_argmax_agreement}", "argmax_agreement_by_kind"),
            ("true-goal rank", self.true_goal_rank_agreement, f">= {t.min_true_goal_rank_agreement}",
             "true_goal_rank_agreement"),
            ("entropy Spearman", self.entropy_spearman, f">= {t.min_entropy_spearman}", "entropy_spearman"),
            ("entropy Kendall", self.entropy_kendall, f">= {t.min_entropy_kendall}", "entropy_kendall"),
            ("mean TV distance", self.tv_distance, f"<= {t.max_tv_distance}", "tv_distance"),
            ("ECE (held-out)", self.ece, f"<= {t.max_ece}", "ece"),
        ]
        out = [
            f"rational-observer check of {self.observer} against {self.cost_observer} on {self.problem}: "
            f"{'PASSED' if self.passed else 'FAILED'}",
            f"  suite: {self.n_trajectories} trajectories, {self.n_prefixes} prefixes; held-out: {self.n_heldout}",
        ]
        if self.beta is not None:
            out.append(f"  reference at its maximum-likelihood temperature on the held-out goals: beta = {self.beta:.3g}"
                       + (" (at the bound of the fit)" if self.beta_at_bound else "")
                       + f" (fitted to the learned posteriors instead: {self.beta_to_learned:.3g})")
        for label, value, rule, key in rows:
            if key in self.checks:
                own = ""
                if self.beta is not None and key in self.unfitted.get("checks", {}):
                    own = f"   (beta 1: {self.unfitted[key]:.3f} {'ok' if self.unfitted['checks'][key] else 'FAIL'})"
                out.append(f"  {label:<17} {value:7.3f}  ({rule})  {'ok' if self.checks[key] else 'FAIL'}{own}")
        out.append(f"  (cost-based ECE on the same held-out trajectories: {self.ece_cost_based:.3f})")
        if self.log_loss:
            ll = self.log_loss
            d = ll.get("difference", [float("nan")] * 3)
            out.append(f"  held-out log loss (nats): learned {ll['learned']:.3f}, cost-based {ll['cost_based']:.3f}, "
                       f"at the fitted beta {ll['cost_based_fitted']:.3f} (difference {d[0]:+.3f} [{d[1]:+.3f}, {d[2]:+.3f}])")
        waived = [k for k, ok in self.closeness.items() if not ok and self.checks.get(k)]
        if waived:
            out.append(f"  waived: {', '.join(waived)} (the learned observer predicts the held-out goals better than "
                       "the reference, so nearness to it is no test)")
        out.append("  per kind:        n  agree  rank    TV  H_learned  H_cost")
        for kind, k in self.by_kind.items():
            out.append(
                f"    {kind:<12} {k['n']:4d}  {k['argmax_agreement']:5.2f}  {k.get('true_goal_rank_agreement', float('nan')):4.2f}"
                f"  {k['tv_distance']:4.2f}  {k['entropy_learned']:9.2f}  {k['entropy_cost']:6.2f}"
            )
        out.append("  held-out accuracy:  observed  learned  cost-based")
        for f, row in self.accuracy.items():
            out.append(f"                      {float(f) * 100:6.0f}%   {row['learned'] * 100:5.1f}%     {row['cost_based'] * 100:5.1f}%")
        if self.skipped:
            out.append("  skipped: " + "; ".join(self.skipped))
        return "\n".join(out)


# -- the trajectory suite ----------------------------------------------------------------------------
def _deceptive_planners() -> tuple[dict, list[str]]:
    """Planner callables ``f(problem) -> Trajectory`` for the deceptive kinds, imported lazily."""
    planners: dict = {"am": am_path}
    missing: list[str] = []
    try:
        deam = importlib.import_module("planners.deam")
        if hasattr(deam, "deam_path"):
            planners["deam"] = deam.deam_path
        else:
            planners["deam"] = lambda p, _c=deam.DEAMPlanner: _c().plan(p, np.random.default_rng(0))
    except ImportError as exc:
        missing.append(f"deam (planners.deam not importable: {exc})")
    try:
        ms = importlib.import_module("planners.masters_sardina")
        for k in (1, 2, 3, 4):
            planners[f"ds{k}"] = lambda p, _k=k, _m=ms: _m.MastersSardinaPlanner(_k).plan(p)
    except ImportError as exc:
        missing.append(f"ds1-ds4 (planners.masters_sardina not importable: {exc})")
    return planners, missing


def trajectory_suite(
    problem: Problem,
    kinds: Sequence[str] = SUITE_KINDS,
    n_noisy: int = 2,
    beta: float = 2.0,
    seed: int = 0,
) -> tuple[list[tuple[str, Trajectory, int]], list[str]]:
    """The check's trajectories: each kind, once with every candidate goal as the true goal.

    Parameters
    ----------
    problem : Problem
    kinds : sequence of str
        A subset of :data:`SUITE_KINDS`.  ``"honest"`` is the deterministic optimal path plus one
        with random tie-breaking; ``"noisy"`` ``n_noisy`` Boltzmann-rational paths (rationality ``beta``).
    n_noisy : int
    beta : float
    seed : int
        Seeds the random tie-breaking and the noisy paths.

    Returns
    -------
    (list of (kind, Trajectory, true goal), list of str)
        The suite and the kinds skipped with the reason (planner not importable or failed).
    """
    unknown = [k for k in kinds if k not in SUITE_KINDS]
    if unknown:
        raise TrainingError(f"unknown suite kinds {unknown}; choose from {', '.join(SUITE_KINDS)}")
    rng = np.random.default_rng(seed)
    planners, missing = _deceptive_planners()
    skipped = [m for m in missing if m.split(" ")[0] in kinds or (m.startswith("ds") and any(k.startswith("ds") for k in kinds))]
    domain = domain_of(problem)  # e.g. ds3 and ds4 are grid searches: they do not carry over to the plane
    gone = [k for k in kinds if k.startswith("ds") and int(k[2:]) not in domain.ds_strategies]
    if gone:
        skipped.append(f"{', '.join(gone)} (they do not carry over to the {domain.name} domain)")
    kinds = [k for k in kinds if k not in gone]
    suite: list[tuple[str, Trajectory, int]] = []
    for g in range(problem.n_goals):
        pg = problem.with_true_goal(g)
        for kind in kinds:
            if kind == "honest":
                suite.append(("honest", honest_path(pg), g))
                suite.append(("honest", honest_path(pg, tie_break="random", rng=rng), g))
            elif kind == "noisy":
                suite.extend(("noisy", honest_path(pg, beta=beta, rng=rng), g) for _ in range(n_noisy))
            elif kind in planners:
                try:
                    suite.append((kind, planners[kind](pg), g))
                except DPPError as exc:
                    skipped.append(f"{kind} for goal {g} ({type(exc).__name__}: {exc})")
    return suite, skipped


# -- the figures -------------------------------------------------------------------------------------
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


def rational_check(
    observer,
    problem: Problem | None = None,
    cost_observer=None,
    suite: Sequence[tuple[str, Trajectory, int]] | None = None,
    heldout=None,
    thresholds: RationalThresholds | None = None,
    seed: int = 0,
    fit_beta: bool = True,
) -> RationalReport:
    """Check a learned observer against a cost-based one (see the module docstring).

    Parameters
    ----------
    observer : GoalObserver
        The observer under test (``posterior(traj) -> (T + 1, G)``).
    problem : Problem, optional
        Default ``observer.problem``.
    cost_observer : GoalObserver, optional
        The reference (default ``AMObserver(problem)``).
    suite : sequence of (kind, Trajectory, goal), optional
        Default :func:`trajectory_suite` ``(problem, seed=seed)``.
    heldout : TrajectorySet, optional
        Held-out honest trajectories for ECE, accuracy and the temperature fit: default the split
        recorded by pretraining (``observers.pretrain.heldout_from_info``), else freshly generated
        ones (seed ``seed + 1``).
    thresholds : RationalThresholds, optional
    seed : int
    fit_beta : bool
        Compare the temperature-dependent figures with the reference tempered to the learned
        observer (:func:`fit_temperature` on the held-out paths; the default), else with the
        reference at its own temperature.

    Returns
    -------
    RationalReport

    Examples
    --------
    >>> from dpp.builtin_problems import builtin_problem
    >>> from observers.cost_based import AMObserver, DEAMObserver
    >>> p = builtin_problem("standard-49")
    >>> report = rational_check(DEAMObserver(p), p, cost_observer=AMObserver(p), seed=1)
    >>> 0.0 <= report.argmax_agreement <= 1.0
    True
    """
    from .cost_based import AMObserver
    from .pretrain import DataConfig, accuracy_at_fractions, generate_pretraining_data, heldout_from_info

    problem = problem or observer.problem
    cost = cost_observer or AMObserver(problem)
    th = thresholds or RationalThresholds()
    skipped: list[str] = []
    if suite is None:
        suite, skipped = trajectory_suite(problem, seed=seed)
    if not suite:
        raise TrainingError("the rational-observer check needs a non-empty trajectory suite")

    def posteriors(obs, trajs: list) -> list[np.ndarray]:
        return obs.posteriors(trajs) if hasattr(obs, "posteriors") else [obs.posterior(t) for t in trajs]

    trajs = [t for _, t, _ in suite]
    learned = posteriors(observer, trajs)
    own = [cost.posterior(t) for t in trajs]  # the reference at its own temperature
    if heldout is None and hasattr(observer, "info"):
        heldout = heldout_from_info(observer)
    if heldout is None:
        _, heldout = generate_pretraining_data(
            problem, DataConfig(n_honest=6, n_noisy=6, n_varied=8, heldout_fraction=0.5, seed=seed + 1)
        )
    h_trajs = list(heldout.trajectories)
    h_learned = posteriors(observer, h_trajs)
    h_cost = [cost.posterior(t) for t in h_trajs]
    # the reference at its maximum-likelihood temperature on the held-out paths' goals: the same data
    # the learned observer was fitted and calibrated on, and a β the observer under test cannot move
    beta_label = fit_temperature(h_cost, list(heldout.labels))
    beta = beta_label if fit_beta else None
    beta_to_learned = fit_temperature(h_cost, h_learned)
    ref = [tempered(b, beta) for b in own] if fit_beta else own
    # temperature-free: tempering keeps every row's order
    agree = [_agreement(a, b) for a, b in zip(learned, own)]
    rank = [true_goal_rank_agreement(a, b, g) for a, b, (_, _, g) in zip(learned, own, suite)]
    h_l = [entropy_bits(a) for a in learned]
    hl = np.concatenate(h_l)
    w = np.concatenate([np.full(a.shape[0], 1.0 / a.shape[0]) for a in learned])

    def wmean(values: list[np.ndarray]) -> float:
        return float(np.mean([v.mean() for v in values]))

    def against(reference: list[np.ndarray]) -> tuple[dict, list, list]:
        """The temperature-dependent figures against ``reference``."""
        h_c = [entropy_bits(b) for b in reference]
        tv = [0.5 * np.abs(a - b).sum(axis=1) for a, b in zip(learned, reference)]
        hc = np.concatenate(h_c)
        # 0 for a constant entropy: it carries no ordering
        return ({"entropy_spearman": weighted_spearman(hl, hc, w), "entropy_kendall": weighted_kendall(hl, hc, w),
                 "tv_distance": wmean(tv)}, h_c, tv)

    fitted, h_c, tv = against(ref)
    unfitted, h_c_own, tv_own = against(own) if fit_beta else (dict(fitted), h_c, tv)
    by_kind: dict = {}
    for kind in dict.fromkeys(k for k, _, _ in suite):
        idx = [i for i, (k, _, _) in enumerate(suite) if k == kind]
        by_kind[kind] = {
            "n": len(idx),
            "argmax_agreement": wmean([agree[i] for i in idx]),
            "true_goal_rank_agreement": wmean([rank[i] for i in idx]),
            "tv_distance": wmean([tv[i] for i in idx]),
            "entropy_learned": wmean([h_l[i] for i in idx]),
            "entropy_cost": wmean([h_c[i] for i in idx]),
            "tv_distance_unfitted": wmean([tv_own[i] for i in idx]),
            "entropy_cost_unfitted": wmean([h_c_own[i] for i in idx]),
        }
    agreement_by_kind = {kind: k["argmax_agreement"] for kind, k in by_kind.items()}
    acc_l = accuracy_at_fractions(h_learned, heldout.labels)
    acc_c = accuracy_at_fractions(h_cost, heldout.labels)
    labels = list(heldout.labels)
    per_learned = _path_cross_entropy(h_learned, _one_hot(h_learned, labels), 1.0)
    per_fitted = _path_cross_entropy(h_cost, _one_hot(h_cost, labels), beta_label)
    paired = paired_t_interval(per_learned, per_fitted)
    # one held-out path has no interval: NaN bounds (not the degenerate (mean, mean)), so that the
    # reference is never called the weaker predictor on a single path
    gain = ((paired["mean"], paired["ci_lo"], paired["ci_hi"]) if paired["n"] >= 2
            else (float(np.mean(per_learned - per_fitted)), np.nan, np.nan))
    log_loss = {"learned": float(per_learned.mean()),
                "cost_based": _cross_entropy(h_cost, _one_hot(h_cost, labels), 1.0),
                "cost_based_fitted": float(per_fitted.mean()),
                "difference": list(gain)}
    # the reference is the weaker predictor of the held-out goals (the whole 95 % interval of the
    # paired difference below 0): disagreeing with it is no sign of irrationality, so the figures that
    # measure closeness to it are reported, not required
    outperforms = bool(gain[2] < 0)
    figures = {
        "argmax_agreement": wmean(agree),
        "true_goal_rank_agreement": wmean(rank),
        **fitted,
        "ece": expected_calibration_error(h_learned, heldout.labels),
    }
    closeness = {
        "entropy_spearman": figures["entropy_spearman"] >= th.min_entropy_spearman,
        "entropy_kendall": figures["entropy_kendall"] >= th.min_entropy_kendall,
        "tv_distance": figures["tv_distance"] <= th.max_tv_distance,
    }
    checks = {
        "argmax_agreement": figures["argmax_agreement"] >= th.min_argmax_agreement,
        "argmax_agreement_by_kind": all(v >= th.min_kind_argmax_agreement for v in agreement_by_kind.values()),
        "true_goal_rank_agreement": figures["true_goal_rank_agreement"] >= th.min_true_goal_rank_agreement,
        **{k: ok or (outperforms and th.waive_closeness_when_outperformed) for k, ok in closeness.items()},
        "ece": figures["ece"] <= th.max_ece,
    }
    unfitted_checks = {
        "entropy_spearman": unfitted["entropy_spearman"] >= th.min_entropy_spearman,
        "entropy_kendall": unfitted["entropy_kendall"] >= th.min_entropy_kendall,
        "tv_distance": unfitted["tv_distance"] <= th.max_tv_distance,
    }
    return RationalReport(
        problem=problem.name or repr(problem),
        observer=getattr(observer, "name", type(observer).__name__),
        cost_observer=getattr(cost, "name", type(cost).__name__),
        n_trajectories=len(suite),
        n_prefixes=int(hl.size),
        ece_cost_based=expected_calibration_error(h_cost, heldout.labels),
        accuracy={f: {"learned": acc_l[f], "cost_based": acc_c[f]} for f in acc_l},
        by_kind=by_kind,
        thresholds=th,
        checks=checks,
        passed=all(checks.values()),
        skipped=skipped,
        n_heldout=len(h_trajs),
        argmax_agreement_by_kind=agreement_by_kind,
        beta=beta,
        beta_at_bound=beta is not None and not BETA_BOUNDS[0] * 1.01 < beta < BETA_BOUNDS[1] / 1.01,
        beta_to_learned=beta_to_learned,
        unfitted={**unfitted, "checks": unfitted_checks,
                  # the check as it was: β = 1, no rank agreement, no waiver
                  "passed": all([checks["argmax_agreement"], checks["argmax_agreement_by_kind"], checks["ece"],
                                 *unfitted_checks.values()])},
        log_loss=log_loss,
        closeness=closeness,
        reference_outperformed=outperforms,
        **figures,
    )


def _one_hot(posteriors: Sequence[np.ndarray], labels: Sequence[int]) -> list[np.ndarray]:
    out = []
    for p, g in zip(posteriors, labels):
        one = np.zeros(np.shape(p))
        one[:, int(g)] = 1.0
        out.append(one)
    return out
