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

Every trajectory weighs the same: a prefix of a T-step trajectory has weight 1 / (T + 1) in the
means and in the (weighted) rank correlations, so that a long, looping path (DEAM's can run to
hundreds of steps) does not drown the others.  With equal weights the correlations are the ordinary
Spearman ρ and Kendall τ-b (:func:`weighted_spearman`, :func:`weighted_kendall`).
``ece``               expected calibration error of the learned observer's top-goal confidence on
                      held-out honest trajectories (every prefix; 10 equal-width bins).

:class:`RationalThresholds` decide pass or fail; :class:`RationalReport` holds the figures, the per-kind
breakdown, the held-out accuracy table and a readable :meth:`~RationalReport.summary`.
"""

from __future__ import annotations

import importlib
from dataclasses import asdict, dataclass, field
from typing import Sequence

import numpy as np

from dpp.errors import DPPError, TrainingError
from dpp.problem import Problem
from dpp.trajectory import Trajectory
from planners.am import am_path
from planners.honest import honest_path

from .base import entropy_bits, tied_maxima

__all__ = [
    "SUITE_KINDS",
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
    """Pass/fail thresholds of the rational-observer checks.

    Parameters
    ----------
    min_argmax_agreement : float
        Over the whole suite.
    min_kind_argmax_agreement : float
        For every suite kind alone (``argmax_agreement_by_kind``).
    min_entropy_spearman : float
    min_entropy_kendall : float
    max_tv_distance : float
    max_ece : float
    """

    min_argmax_agreement: float = 0.7
    min_kind_argmax_agreement: float = 0.6
    min_entropy_spearman: float = 0.5
    min_entropy_kendall: float = 0.35
    max_tv_distance: float = 0.3
    max_ece: float = 0.15


@dataclass
class RationalReport:
    """Figures of a rational-observer check (see the module docstring).

    Attributes
    ----------
    argmax_agreement, entropy_spearman, entropy_kendall, tv_distance, ece : float
    argmax_agreement_by_kind : dict
        ``{kind: agreement}`` over the prefixes of that suite kind alone (also in ``by_kind``).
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
        for label, value, rule, key in rows:
            if key in self.checks:
                out.append(f"  {label:<17} {value:7.3f}  ({rule})  {'ok' if self.checks[key] else 'FAIL'}")
        out.append(f"  (cost-based ECE on the same held-out trajectories: {self.ece_cost_based:.3f})")
        out.append("  per kind:        n  agree    TV  H_learned  H_cost")
        for kind, k in self.by_kind.items():
            out.append(
                f"    {kind:<12} {k['n']:4d}  {k['argmax_agreement']:5.2f}  {k['tv_distance']:4.2f}"
                f"  {k['entropy_learned']:9.2f}  {k['entropy_cost']:6.2f}"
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
    if getattr(problem, "kind", "grid") == "continuous":  # ds3 and ds4 are grid searches (planners.continuous)
        gone = [k for k in kinds if k in ("ds3", "ds4")]
        if gone:
            skipped.append(f"{', '.join(gone)} (they do not carry over to the continuous domain)")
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


def rational_check(
    observer,
    problem: Problem | None = None,
    cost_observer=None,
    suite: Sequence[tuple[str, Trajectory, int]] | None = None,
    heldout=None,
    thresholds: RationalThresholds | None = None,
    seed: int = 0,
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
        Held-out honest trajectories for ECE and accuracy: default the split recorded by pretraining
        (``observers.pretrain.heldout_from_info``), else freshly generated ones (seed ``seed + 1``).
    thresholds : RationalThresholds, optional
    seed : int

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
    trajs = [t for _, t, _ in suite]
    learned = observer.posteriors(trajs) if hasattr(observer, "posteriors") else [observer.posterior(t) for t in trajs]
    ref = [cost.posterior(t) for t in trajs]
    agree = [_agreement(a, b) for a, b in zip(learned, ref)]
    h_l = [entropy_bits(a) for a in learned]
    h_c = [entropy_bits(b) for b in ref]
    tv = [0.5 * np.abs(a - b).sum(axis=1) for a, b in zip(learned, ref)]
    hl, hc = np.concatenate(h_l), np.concatenate(h_c)
    w = np.concatenate([np.full(a.shape[0], 1.0 / a.shape[0]) for a in learned])
    rho = weighted_spearman(hl, hc, w)  # 0 for a constant entropy: it carries no ordering
    tau = weighted_kendall(hl, hc, w)

    def wmean(values: list[np.ndarray]) -> float:
        return float(np.mean([v.mean() for v in values]))
    by_kind: dict = {}
    for kind in dict.fromkeys(k for k, _, _ in suite):
        idx = [i for i, (k, _, _) in enumerate(suite) if k == kind]
        by_kind[kind] = {
            "n": len(idx),
            "argmax_agreement": wmean([agree[i] for i in idx]),
            "tv_distance": wmean([tv[i] for i in idx]),
            "entropy_learned": wmean([h_l[i] for i in idx]),
            "entropy_cost": wmean([h_c[i] for i in idx]),
        }
    agreement_by_kind = {kind: k["argmax_agreement"] for kind, k in by_kind.items()}
    if heldout is None and hasattr(observer, "info"):
        heldout = heldout_from_info(observer)
    if heldout is None:
        _, heldout = generate_pretraining_data(
            problem, DataConfig(n_honest=6, n_noisy=6, n_varied=8, heldout_fraction=0.5, seed=seed + 1)
        )
    h_trajs = list(heldout.trajectories)
    h_learned = observer.posteriors(h_trajs) if hasattr(observer, "posteriors") else [observer.posterior(t) for t in h_trajs]
    h_cost = [cost.posterior(t) for t in h_trajs]
    acc_l = accuracy_at_fractions(h_learned, heldout.labels)
    acc_c = accuracy_at_fractions(h_cost, heldout.labels)
    figures = {
        "argmax_agreement": wmean(agree),
        "entropy_spearman": rho,
        "entropy_kendall": tau,
        "tv_distance": wmean(tv),
        "ece": expected_calibration_error(h_learned, heldout.labels),
    }
    checks = {
        "argmax_agreement": figures["argmax_agreement"] >= th.min_argmax_agreement,
        "argmax_agreement_by_kind": all(v >= th.min_kind_argmax_agreement for v in agreement_by_kind.values()),
        "entropy_spearman": figures["entropy_spearman"] >= th.min_entropy_spearman,
        "entropy_kendall": figures["entropy_kendall"] >= th.min_entropy_kendall,
        "tv_distance": figures["tv_distance"] <= th.max_tv_distance,
        "ece": figures["ece"] <= th.max_ece,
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
        **figures,
    )
