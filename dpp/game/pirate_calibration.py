"""The calibration of the pirate rules: reference pirates per rule and method, and the default's choice.

Reads the studies of :func:`dpp.game.experiment.run_pirate_experiment` run with ``calibrate=True``
(every rule of :data:`dpp.game.pirate.PIRATE_RULES` on the same trials, with the reference pirates
and the pirates told at φ) and applies the criterion of ``results/pirates/CRITERION.md``:

* **A1** omniscient capture ≥ :data:`MIN_OMNISCIENT` for every method;
* **A2** blind capture ≤ 1/|G| + :data:`BLIND_SLACK` for every method;
* **A3** the honest walk's φ½ in [1/3, 2/3];

and among the admissible rules the one whose honest φ½ is nearest ½ (within :data:`PHI_TIE` counts as
tied; a tie goes to the simpler mechanism, :func:`simplicity`).  All figures are pooled over the
seeds and the checkpoints.  φ½ (:func:`phi_half`) is the first φ at which the normalised capture
``(told(φ) − blind) / (omniscient − blind)`` of the pirate told G* after ⌈φ·T⌉ moves falls to ½.

:func:`ldp_correlation` says what the capture tracks: per method the correlation, over the trials,
of being captured with the step of the last deceptive point of the observer's beliefs along the walk
and with the steps after it.
"""

from __future__ import annotations

import math
from typing import Iterable, Mapping

import numpy as np

from dpp.errors import DPPError
from dpp.stats import paired_t_interval, wilson_interval

from .pirate import PIRATE_RULES, REFERENCE_PIRATES, pirate_rule

__all__ = [
    "MIN_OMNISCIENT",
    "BLIND_SLACK",
    "PHI_RANGE",
    "PHI_TIE",
    "simplicity",
    "phi_half",
    "calibration_rows",
    "choose_rule",
    "ldp_correlation",
    "pooled_capture",
    "paired_capture_difference",
    "seed_capture",
    "paired_seed_difference",
    "merge_pirate_studies",
    "capture_for_figure",
    "format_calibration",
    "format_ldp_correlation",
]

#: A1: the omniscient pirate must capture at least this often, for every method.
MIN_OMNISCIENT = 0.90
#: A2: the blind pirate may capture at most 1/|G| plus this, for every method.
BLIND_SLACK = 0.05
#: A3: the honest walk's φ½ must lie in this closed interval.
PHI_RANGE = (1 / 3, 2 / 3)
#: φ½ within this of the best count as tied.
PHI_TIE = 0.05


def simplicity(rule: str) -> tuple[int, int, int]:
    """Tie order of the criterion: one pirate before several, no capture radius before one, random
    start cells before fixed ones (smaller is simpler)."""
    spec = pirate_rule(rule)
    return (int(spec.fixed_starts), int(spec.radius > 0), int(spec.fixed_starts))


def phi_half(told: Mapping[float, float], omniscient: float, blind: float) -> float | None:
    """First φ at which ``(told(φ) − blind) / (omniscient − blind)`` falls to ½ (linear interpolation).

    Parameters
    ----------
    told : {φ: capture probability}
        The pirates told at φ, φ in [0, 1] (0 and 1 included: there the curve is the omniscient and
        the blind capture).
    omniscient, blind : float

    Returns
    -------
    float or None
        None when ``omniscient − blind`` is not positive (the rule has no resolution at all).

    Examples
    --------
    >>> phi_half({0.0: 1.0, 0.5: 0.6, 1.0: 0.2}, 1.0, 0.2)
    0.5
    """
    gap = omniscient - blind
    if not gap > 0:
        return None
    phis = sorted(float(k) for k in told)
    r = [(told[p] - blind) / gap for p in phis]
    if r[0] <= 0.5:
        return phis[0]
    for (p0, r0), (p1, r1) in zip(zip(phis, r), zip(phis[1:], r[1:])):
        if r1 <= 0.5:
            return p0 + (r0 - 0.5) / (r0 - r1) * (p1 - p0)
    return phis[-1]


def _by_rule(study: dict) -> dict:
    if "by_rule" not in study:
        raise DPPError(f"the study of {study.get('identity', {}).get('method')!r} was not calibrated; "
                       "run it with calibrate=True (python -m dpp study pirate_study)")
    return study["by_rule"]


def calibration_rows(pirates: dict, rules: Iterable[str] | None = None) -> list[dict]:
    """One row per (rule, method), pooled over the seeds and checkpoints of ``pirates``.

    Parameters
    ----------
    pirates : dict
        The content of ``pirates.json`` (:func:`dpp.game.experiment.run_pirate_experiment` with
        ``calibrate=True``).
    rules : iterable of str, optional
        Default every rule the studies hold, in the order of :data:`PIRATE_RULES`.

    Returns
    -------
    list of dict
        ``rule``, ``method``, ``trials``, ``observer`` / ``omniscient`` / ``blind`` (each
        ``(p, lo, hi)`` with the 95 % Wilson interval), ``told`` ``{φ: p}``, ``phi_half``.
    """
    rows = []
    studies = {m: by for m, by in pirates["results"].items() if by}
    if not studies:
        raise DPPError("no finished pirate study to calibrate")
    held = set.intersection(*(set(_by_rule(s)) for by in studies.values() for s in by.values()))
    for rule in (list(rules) if rules is not None else [r for r in PIRATE_RULES if r in held]):
        for m, by in studies.items():
            n = cap = 0
            ref = dict.fromkeys(REFERENCE_PIRATES, 0)
            told: dict[float, int] = {}
            for study in by.values():
                for res in _by_rule(study)[rule].values():
                    n += res["trials"]
                    cap += res["captured"]
                    for k in ref:
                        ref[k] += res["reference_captured"][k]
                    for phi, c in res.get("told_captured", {}).items():
                        told[float(phi)] = told.get(float(phi), 0) + c
            if n == 0:
                continue

            def est(k: int) -> tuple[float, float, float]:
                return (k / n, *wilson_interval(k, n))

            row = {"rule": rule, "method": m, "trials": n, "observer": est(cap),
                   **{k: est(v) for k, v in ref.items()}, "told": {phi: c / n for phi, c in sorted(told.items())}}
            row["phi_half"] = phi_half(row["told"], row["omniscient"][0], row["blind"][0]) if told else None
            rows.append(row)
    return rows


def choose_rule(rows: list[dict], n_goals: int, honest: str = "honest") -> dict:
    """Apply the criterion of ``results/pirates/CRITERION.md`` to :func:`calibration_rows`.

    Returns
    -------
    dict
        ``rules``: per rule ``A1``, ``A2``, ``A3`` (bool), ``admissible``, ``phi_half`` (honest), the
        worst omniscient and blind captures with their methods; ``chosen`` (a rule name or None),
        ``tied`` (the rules tied with the best φ½) and ``reason`` (one sentence).
    """
    blind_max = 1.0 / n_goals + BLIND_SLACK
    verdict: dict[str, dict] = {}
    for rule in dict.fromkeys(r["rule"] for r in rows):
        mine = [r for r in rows if r["rule"] == rule]
        worst_o = min(mine, key=lambda r: r["omniscient"][0])
        worst_b = max(mine, key=lambda r: r["blind"][0])
        h = next((r for r in mine if r["method"] == honest), None)
        phi = h["phi_half"] if h is not None else None
        v = {"A1": worst_o["omniscient"][0] >= MIN_OMNISCIENT, "A2": worst_b["blind"][0] <= blind_max + 1e-12,
             "A3": phi is not None and PHI_RANGE[0] <= phi <= PHI_RANGE[1], "phi_half": phi,
             "min_omniscient": (worst_o["omniscient"][0], worst_o["method"]),
             "max_blind": (worst_b["blind"][0], worst_b["method"])}
        v["admissible"] = v["A1"] and v["A2"] and v["A3"]
        verdict[rule] = v
    ok = [r for r, v in verdict.items() if v["admissible"]]
    if not ok:
        return {"rules": verdict, "chosen": None, "tied": [],
                "reason": "no rule is admissible; the default stays no-head-start (CRITERION.md)"}
    best = min(abs(verdict[r]["phi_half"] - 0.5) for r in ok)
    tied = [r for r in ok if abs(verdict[r]["phi_half"] - 0.5) <= best + PHI_TIE + 1e-12]
    chosen = min(tied, key=lambda r: (simplicity(r), abs(verdict[r]["phi_half"] - 0.5)))
    reason = (f"{chosen}: admissible (A1-A3) with honest φ½ = {verdict[chosen]['phi_half']:.2f}"
              + (f"; tied within {PHI_TIE} with {', '.join(r for r in tied if r != chosen)}, the simplest mechanism"
                 if len(tied) > 1 else "; nearest ½ of the admissible rules"))
    return {"rules": verdict, "chosen": chosen, "tied": tied, "reason": reason}


def _pearson(x: np.ndarray, y: np.ndarray) -> float:
    x, y = x - x.mean(), y - y.mean()
    den = math.sqrt(float(x @ x) * float(y @ y))
    return float(x @ y) / den if den > 0 else math.nan


def ldp_correlation(pirates: dict, rule: str | None = None, n_resamples: int = 2000, seed: int = 0) -> dict:
    """Per method: what the observer-guided capture under ``rule`` tracks, over the pooled trials.

    For every trial (seeds × checkpoints × trials) the capture (0/1), the step of the last deceptive
    point of the observer's beliefs along the walk (:func:`dpp.metrics.last_deceptive_point`), the
    steps after it and the walk's moves; the point-biserial (Pearson) correlation of the capture with
    each, with a 95 % percentile-bootstrap interval over the trials.

    Parameters
    ----------
    pirates : dict
        The content of ``pirates.json``; ``rule`` defaults to its ``rule``.  The per-trial data of the
        other rules come from the calibration (``by_rule``).

    Returns
    -------
    dict
        ``{method: {"trials", "capture", "ldp_step": (r, lo, hi), "steps_after_ldp": (r, lo, hi),
        "moves": (r, lo, hi), "mean_ldp_step", "mean_steps_after_ldp", "mean_moves"}}``.
    """
    rule = rule or pirates["rule"]
    rng = np.random.default_rng(seed)
    out = {}
    for m, by in pirates["results"].items():
        cap, walk = [], {"ldp": [], "steps_after_ldp": [], "moves": []}
        for study in by.values():
            for n, res in study["results"].items():
                pt = res.get("per_trial")
                if pt is None:
                    raise DPPError(f"the study of {m!r} has no per-trial data; rerun it with this version")
                src = res if rule == study.get("pirate_rule", pirates["rule"]) else _by_rule(study)[rule][n]
                cap.extend(int(c) for c in src["per_trial"]["captured"])
                for k in walk:
                    walk[k].extend(pt[k])
        if not cap:
            continue
        c = np.array(cap, dtype=np.float64)
        row = {"trials": int(c.size), "capture": float(c.mean())}
        idx = rng.integers(0, c.size, size=(n_resamples, c.size))
        for k, name in (("ldp", "ldp_step"), ("steps_after_ldp", "steps_after_ldp"), ("moves", "moves")):
            x = np.array(walk[k], dtype=np.float64)
            boot = np.array([_pearson(x[i], c[i]) for i in idx])
            boot = boot[np.isfinite(boot)]
            lo, hi = (np.quantile(boot, [0.025, 0.975]).tolist() if boot.size else (math.nan, math.nan))
            row[name] = (_pearson(x, c), float(lo), float(hi))
            row[f"mean_{name}"] = float(x.mean())
        out[m] = row
    return out


def pooled_capture(pirates: dict, rule: str | None = None, labels: Mapping[str, str] | None = None) -> dict:
    """``{method label: {interactions: {"observer" | "omniscient" | "blind": (p, lo, hi)}}}``, the trials
    of every seed pooled (95 % Wilson intervals), under ``rule`` (default the studies' own; another one
    from the calibration).  The reference pirates appear only where every study recorded them."""
    labels = labels or {}
    out: dict = {}
    for m, by in pirates["results"].items():
        if not by:
            continue
        per: dict = {}
        for n in pirates["interactions"]:
            tri = cap = 0
            ref = dict.fromkeys(REFERENCE_PIRATES, 0)
            recorded = True  # studies made before the reference pirates existed have none
            for study in by.values():
                res = study["results"][str(n)] if rule in (None, pirates["rule"]) else _by_rule(study)[rule][str(n)]
                tri += res["trials"]
                cap += res["captured"]
                recorded &= "reference_captured" in res
                for k in ref:
                    ref[k] += res.get("reference_captured", {}).get(k, 0)
            per[int(n)] = {"observer": (cap / tri, *wilson_interval(cap, tri))}
            if recorded:
                per[int(n)].update({k: (v / tri, *wilson_interval(v, tri)) for k, v in ref.items()})
        out[labels.get(m, m)] = per
    return out


def paired_capture_difference(pirates: dict, method: str, control: str, rule: str | None = None) -> dict:
    """Capture of ``method`` minus that of ``control`` per checkpoint, paired by trial.

    Trial ``i`` of seed ``s`` at checkpoint ``n`` draws the same pirate start cells for every method
    (the trial streams depend on the seed and the checkpoint only), so the two methods' captures of
    one trial form a pair; the difference of their means comes with a 95 % Student-t interval over
    the pairs (all seeds pooled).

    Returns
    -------
    dict
        ``{interactions: (difference, lo, hi, pairs)}``.
    """
    from scipy import stats

    rule = rule or pirates["rule"]
    out = {}
    for n in pirates["interactions"]:
        diff = []
        for seed, a in pirates["results"][method].items():
            b = pirates["results"][control].get(seed)
            if b is None:
                continue
            bits = []
            for study in (a, b):
                res = study["results"][str(n)] if rule == pirates["rule"] else _by_rule(study)[rule][str(n)]
                if "per_trial" not in res:
                    raise DPPError(f"the study of {method!r} or {control!r} has no per-trial data; rerun it")
                bits.append(np.array([int(c) for c in res["per_trial"]["captured"]], dtype=np.float64))
            diff.append(bits[0] - bits[1])
        if not diff:
            continue
        d = np.concatenate(diff)
        half = float(stats.t.ppf(0.975, d.size - 1) * d.std(ddof=1) / math.sqrt(d.size)) if d.size > 1 else math.nan
        out[int(n)] = (float(d.mean()), float(d.mean()) - half, float(d.mean()) + half, int(d.size))
    return out


def _study_capture(study: dict, n, rule: str | None, default_rule: str) -> float:
    """One study's capture probability at checkpoint ``n`` under ``rule`` (its own rule by default)."""
    res = study["results"][str(n)] if rule in (None, default_rule) else _by_rule(study)[rule][str(n)]
    return res["captured"] / res["trials"]


def seed_capture(pirates: dict, rule: str | None = None, labels: Mapping[str, str] | None = None) -> dict:
    """``{method label: {interactions: (mean, lo, hi)}}``: the capture probability of each seed's study
    (one agent and one observer per seed), averaged over the seeds with the 95 % Student-t interval of
    that mean (the seeds as the units).

    The trials of one seed share its one learned agent and one observer, so pooling them as independent
    (:func:`pooled_capture`'s Wilson interval over seeds × trials) understates the seed-to-seed spread;
    this interval does not.  With one seed the interval is the point itself.
    """
    labels = labels or {}
    out: dict = {}
    for m, by in pirates["results"].items():
        if not by:
            continue
        per: dict = {}
        for n in pirates["interactions"]:
            x = [_study_capture(st, n, rule, pirates["rule"]) for st in by.values()]
            r = paired_t_interval(x, [0.0] * len(x))  # the one-sample t interval of the seeds' mean
            per[int(n)] = (r["mean"], r["ci_lo"], r["ci_hi"])
        out[labels.get(m, m)] = per
    return out


def paired_seed_difference(pirates: dict, method: str, control: str, rule: str | None = None) -> dict:
    """Capture of ``method`` minus that of ``control`` per checkpoint, paired by seed (the same pretrained
    observer and trial streams), with the 95 % Student-t interval over the seeds both studied.

    Returns
    -------
    dict
        ``{interactions: (difference, lo, hi, seeds)}`` (:func:`dpp.stats.paired_t_interval`).
    """
    a, b = pirates["results"].get(method), pirates["results"].get(control)
    if not a or not b:
        raise DPPError(f"no studies of {method!r} or {control!r}; the studies hold {', '.join(pirates['results'])}")
    seeds = sorted(set(a) & set(b), key=int)
    out = {}
    for n in pirates["interactions"]:
        r = paired_t_interval([_study_capture(a[s], n, rule, pirates["rule"]) for s in seeds],
                              [_study_capture(b[s], n, rule, pirates["rule"]) for s in seeds])
        out[int(n)] = (r["mean"], r["ci_lo"], r["ci_hi"], r["n"])
    return out


def capture_for_figure(pirates: dict, rule: str | None = None, labels: Mapping[str, str] | None = None
                       ) -> tuple[dict, dict, str]:
    """What :func:`dpp.game.figures.plot_pirate_capture` draws: ``(capture, references, words)``.

    With two or more seeds, each method's capture is the mean over the seeds with the 95 % Student-t
    interval over them (:func:`seed_capture`: one learned agent and one observer per seed, so the seed
    is the unit); with one seed, the pooled capture with its 95 % Wilson interval over the trials.
    ``references`` are the omniscient and blind pirates on the same trials (pooled); ``words`` the legend
    title that says which interval the error bars are.
    """
    pooled = pooled_capture(pirates, rule, labels)
    refs = {m: {n: {k: v[k][0] for k in REFERENCE_PIRATES} for n, v in by.items() if "blind" in v}
            for m, by in pooled.items()}
    refs = {m: r for m, r in refs.items() if r}
    seeds = max((len(by) for by in pirates["results"].values()), default=0)
    trials = int(pirates["trials"])
    if seeds >= 2:
        return (seed_capture(pirates, rule, labels), refs,
                f"error bars: 95 % Student-t interval\nover the {seeds} seeds (the mean of each\n"
                f"seed's capture over its {trials} trials)")
    return ({m: {n: v["observer"] for n, v in by.items()} for m, by in pooled.items()}, refs,
            f"error bars: 95 % Wilson\ninterval over {trials * seeds} trials")


def merge_pirate_studies(pirates: dict, studies: Iterable[dict]) -> dict:
    """``pirates`` (a ``pirates.json``) with more per-seed studies (``<method>-seed<S>.json`` contents) added,
    e.g. a method studied later in a copy of the same folder.

    Raises
    ------
    DPPError
        A study of another problem, checkpoints, trial count or rule: its trials would not pair.
    """
    merged = {**pirates, "results": {m: dict(by) for m, by in pirates["results"].items()},
              "methods": list(pirates.get("methods", pirates["results"]))}
    for st in studies:
        ident = st["identity"]
        same = (ident["problem"] == pirates["problem"] and [int(n) for n in ident["interactions"]] ==
                [int(n) for n in pirates["interactions"]] and int(ident["trials"]) == int(pirates["trials"])
                and st.get("pirate_rule", pirates["rule"]) == pirates["rule"])
        if not same:
            raise DPPError(f"the study of {ident['method']!r} seed {ident['seed']} is of {ident['problem']}, "
                           f"checkpoints {ident['interactions']}, {ident['trials']} trials, rule "
                           f"{st.get('pirate_rule')!r}; the studies it joins are of {pirates['problem']}, "
                           f"{pirates['interactions']}, {pirates['trials']} trials, rule {pirates['rule']!r}: "
                           "run it with the same settings")
        m = ident["method"]
        if m not in merged["results"]:
            merged["results"][m] = {}
            merged["methods"].append(m)
        merged["results"][m][str(ident["seed"])] = st
    return merged


def _p(t: tuple) -> str:
    return f"{t[0]:.2f} [{t[1]:.2f}, {t[2]:.2f}]"


def format_calibration(rows: list[dict], choice: dict, labels: Mapping[str, str] | None = None) -> str:
    """Markdown: the calibration table (every rule × method) and the criterion's verdict per rule."""
    labels = labels or {}
    phis = sorted({phi for r in rows for phi in r["told"]})
    mid = [phi for phi in phis if phi in (0.3, 0.5, 0.7)]
    lines = ["| rule | method | observer-guided | omniscient | blind | "
             + " | ".join(f"told at {phi:g}" for phi in mid) + " | φ½ |",
             "|---|---|---|---|---|" + "---|" * len(mid) + "---|"]
    for r in rows:
        phi = "–" if r["phi_half"] is None else f"{r['phi_half']:.2f}"
        lines.append(f"| {r['rule']} | {labels.get(r['method'], r['method'])} | {_p(r['observer'])} | "
                     f"{_p(r['omniscient'])} | {_p(r['blind'])} | "
                     + " | ".join(f"{r['told'][p]:.2f}" for p in mid) + f" | {phi} |")
    lines += ["", "| rule | A1 omniscient ≥ 0.90 (worst) | A2 blind ≤ 1/\\|G\\| + 0.05 (worst) | "
              "A3 honest φ½ ∈ [1/3, 2/3] | admissible |", "|---|---|---|---|---|"]
    for rule, v in choice["rules"].items():
        (o, om), (b, bm) = v["min_omniscient"], v["max_blind"]
        phi = "–" if v["phi_half"] is None else f"{v['phi_half']:.2f}"
        lines.append(f"| {rule} | {'yes' if v['A1'] else 'no'} ({o:.2f}, {labels.get(om, om)}) | "
                     f"{'yes' if v['A2'] else 'no'} ({b:.2f}, {labels.get(bm, bm)}) | {'yes' if v['A3'] else 'no'} "
                     f"({phi}) | {'**yes**' if v['admissible'] else 'no'} |")
    lines += ["", f"Chosen: {choice['reason']}."]
    return "\n".join(lines) + "\n"


def format_ldp_correlation(correlation: dict, labels: Mapping[str, str] | None = None) -> str:
    """Markdown: :func:`ldp_correlation` per method."""
    labels = labels or {}
    lines = ["| method | trials | capture | r(capture, LDP step) | r(capture, steps after LDP) | "
             "r(capture, moves) | mean LDP step | mean steps after LDP | mean moves |",
             "|---|---|---|---|---|---|---|---|---|"]
    for m, c in correlation.items():
        lines.append(f"| {labels.get(m, m)} | {c['trials']} | {c['capture']:.2f} | {_r(c['ldp_step'])} | "
                     f"{_r(c['steps_after_ldp'])} | {_r(c['moves'])} | {c['mean_ldp_step']:.1f} | "
                     f"{c['mean_steps_after_ldp']:.1f} | {c['mean_moves']:.1f} |")
    return "\n".join(lines) + "\n"


def _r(t: tuple) -> str:
    return "–" if not math.isfinite(t[0]) else f"{t[0]:+.2f} [{t[1]:+.2f}, {t[2]:+.2f}]"
