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
A cost-based observer has a temperature that nothing in the problem fixes (AM's β = 1 per typical step),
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

Cost units.  The suite's noisy walks and the default reference count their rationality per *typical
step* (:meth:`dpp.domain.Domain.step_scale`): per cost unit on the grid and in the plane, as before, and
per median edge weight on a graph, whose weights are metres on the shipped roads, where ``β = 1`` per
metre would make every noisy walk optimal and the reference certain after one step (the cost-based
observers themselves count ``β`` per typical step: :class:`~observers.cost_based.AMObserver`).  The
fit's range :data:`BETA_BOUNDS` is widened by the same unit there, so that a reference whose ``β`` is
far from the data's can still be tempered to it.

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

from .agreement import (BETA_BOUNDS, _agreement, _cross_entropy, _one_hot, _path_cross_entropy,
                        expected_calibration_error, fit_temperature, tempered, true_goal_rank_agreement,
                        weighted_kendall, weighted_spearman)
from .base import entropy_bits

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
        Per typical step (:meth:`dpp.domain.Domain.step_scale`: per cost unit on the grid and in the
        plane, per median edge weight on a graph).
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
    # beta is per typical step (1 on the grid and in the plane, the median edge weight of a graph, where a
    # beta per metre would make every noisy walk optimal): Domain.step_scale
    beta_per_cost = float(beta) / domain.step_scale(problem)
    for g in range(problem.n_goals):
        pg = problem.with_true_goal(g)
        for kind in kinds:
            if kind == "honest":
                suite.append(("honest", honest_path(pg), g))
                suite.append(("honest", honest_path(pg, tie_break="random", rng=rng), g))
            elif kind == "noisy":
                suite.extend(("noisy", honest_path(pg, beta=beta_per_cost, rng=rng), g) for _ in range(n_noisy))
            elif kind in planners:
                try:
                    suite.append((kind, planners[kind](pg), g))
                except DPPError as exc:
                    skipped.append(f"{kind} for goal {g} ({type(exc).__name__}: {exc})")
    return suite, skipped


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
        The reference (default AM's observer at ``β = 1`` per typical step: ``AMObserver(problem, 1 / s)``
        with ``s`` = :meth:`dpp.domain.Domain.step_scale`, 1 on the grid and in the plane).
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
    unit = domain_of(problem).step_scale(problem)
    cost = cost_observer or AMObserver(problem)  # beta = 1 per typical step (1 / unit per cost unit)
    # the fit's range, widened by the cost unit where a step costs more (or less) than 1, so that a
    # reference far from the data's temperature can still be tempered (the grid's and the plane's range as it was)
    bounds = (BETA_BOUNDS[0] / max(1.0, unit), BETA_BOUNDS[1] * max(1.0, 1.0 / unit))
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
    beta_label = fit_temperature(h_cost, list(heldout.labels), bounds)
    beta = beta_label if fit_beta else None
    beta_to_learned = fit_temperature(h_cost, h_learned, bounds)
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
        beta_at_bound=beta is not None and not bounds[0] * 1.01 < beta < bounds[1] / 1.01,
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
