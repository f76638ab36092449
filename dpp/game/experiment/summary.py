"""The summaries of runs: one run's report, per-run metrics, and the suite-level summary with bootstrap
intervals (its tables: :mod:`dpp.game.experiment.tables`).

* :func:`summarize`: the report of one run that ``python -m dpp rdpp`` prints and writes (its first and
  last ``window`` episodes, the paper's windows, the means, the learned agent's diagnostics);
* :func:`run_metrics`: the metrics of one run of an experiment (the paper's windows, the episode-0
  initial condition averaged over α), the unit of :func:`summarize_experiment`.
"""

from __future__ import annotations

import math
from typing import Callable, Iterable

import numpy as np

from dpp.errors import DPPError
from dpp.problem import Problem
from dpp.stats import DEFAULT_RESAMPLES, alpha_averaged, alpha_averaged_by_length, mean_ci

from ..records import EpisodeRecord, _arc
from .config import ExperimentConfig, RunSpec

__all__ = ["SUMMARY_FORMAT", "METRICS", "PAPER_WINDOWS", "SUMMARY_DIAGNOSTICS", "LEARNING_DIAGNOSTICS", "summarize",
           "run_metrics", "summarize_experiment", "observer_checks", "observer_weights"]

#: Format tag of ``summary.json``.
SUMMARY_FORMAT = "dpp-experiment-summary/1"

#: The episode windows of the paper's figures and tables (1-based, inclusive).
PAPER_WINDOWS = ((1, 50), (151, 200), (351, 400))


def _window_name(a: int, b: int) -> str:
    return f"{a}-{b}"


def run_metrics(records: list[EpisodeRecord], problem: Problem, prefix_range=(0.4, 0.6),
                windows: Iterable[tuple[int, int]] = PAPER_WINDOWS, prefix_by: str = "steps") -> dict:
    """The metrics of one run (module docstring), from its records in episode order.

    Returns
    -------
    dict
        ``episodes``; ``p_true`` and ``p_true_matched``: ``{"1-50": mean, ..., "all": mean}`` (a window
        only when the run covers it completely; None where the records lack the matched prefix);
        ``cost_ratio``, ``steps_after_ldp``, ``truncated`` (count), ``truncated_fraction``;
        ``ep0_p_true`` (episode 0's realised ``P(G*|ζ)``), ``ep0_p_true_alpha`` and
        ``ep0_p_true_matched_alpha`` (averaged over α exactly, own-length and length-matched prefix, by
        steps or, with ``prefix_by="length"``, by arc length);
        for a learned agent, its learning diagnostics per window (:data:`LEARNING_DIAGNOSTICS`, from the
        records' ``info``: how far the policy moved from the run's initial one, and the critics' fit;
        ``{}`` for agents that record none).
    """
    from ..protocol import honest_steps

    n = len(records)
    if n == 0:
        return {"episodes": 0}
    lo, hi = (float(v) for v in prefix_range)
    p = np.array([r.p_true for r in records], dtype=np.float64)
    m = np.array([r.p_true_matched for r in records], dtype=np.float64)

    def windowed(x: np.ndarray) -> dict:
        out = {}
        for a, b in windows:
            if b <= n:
                seg = x[a - 1 : b]
                out[_window_name(a, b)] = float(seg.mean()) if np.all(np.isfinite(seg)) else None
        out["all"] = float(x.mean()) if np.all(np.isfinite(x)) else None
        return out

    first = records[0]
    t_honest = honest_steps(problem, first.true_goal)
    trunc = int(sum(r.truncated for r in records))
    return {
        "episodes": n,
        "p_true": windowed(p),
        "p_true_matched": windowed(m),
        "cost_ratio": float(np.mean([r.cost_ratio for r in records])),
        "steps_after_ldp": float(np.mean([r.steps_after_ldp for r in records])),
        "truncated": trunc,
        "truncated_fraction": trunc / n,
        "ep0_p_true": float(first.p_true),
        **_ep0_alpha(first, t_honest, lo, hi, prefix_by),
        "honest_steps": t_honest,
        "learning": {key: windowed(_info_series(records, key)) for key in LEARNING_DIAGNOSTICS
                     if any(key in r.info for r in records)},
    }


def _ep0_alpha(first: EpisodeRecord, t_honest: int, lo: float, hi: float, prefix_by: str) -> dict:
    """Episode 0's P(G*) averaged over α exactly: own prefix and length-matched prefix."""
    if prefix_by == "length":
        arc = _arc(first.trajectory)
        return {"ep0_p_true_alpha": alpha_averaged_by_length(first.p_true_along, arc, float(arc[-1]), lo, hi),
                "ep0_p_true_matched_alpha": alpha_averaged_by_length(first.p_true_along, arc, first.optimal_cost, lo, hi)}
    return {"ep0_p_true_alpha": alpha_averaged(first.p_true_along, first.n_steps, lo, hi),
            "ep0_p_true_matched_alpha": alpha_averaged(first.p_true_along, t_honest, lo, hi)}


#: Per-episode learning diagnostics of the learned agents (``learners.agents``) that the run metrics
#: and the suite summary average per window: KL and total variation of the policy from the run's
#: initial policy over the states each episode visited, the parameter distance, and the critics'
#: explained variance of the returns earned.
LEARNING_DIAGNOSTICS = ("kl_init", "tv_init", "theta_dist_init", "tv_prev", "critic_ev")


def _info_series(records: list[EpisodeRecord], key: str) -> np.ndarray:
    return np.array([float(r.info[key]) if r.info.get(key) is not None else np.nan for r in records], dtype=np.float64)


def summarize(records: list[EpisodeRecord], window: int = 50) -> dict:
    """Summary of a run: ``P(G* | ζ)`` over the first and last episodes and the paper's windows, etc.

    Returns
    -------
    dict
        ``episodes``; ``window`` (episodes averaged at each end: ``min(window, episodes)``),
        ``p_true_first`` / ``p_true_last`` over them (``p_true_first50`` / ``p_true_last50`` are the same
        numbers under their historical names; with fewer than ``2 × window`` episodes the two windows
        overlap); ``p_true_windows`` (``"1-50"``, ``"151-200"``, ``"351-400"``: means over the paper's
        windows that the run covers completely); ``p_true_mean``, ``p_true_matched_mean`` (length-matched
        prefix), ``accuracy`` (argmax = true goal), ``cost_ratio_mean``, ``steps_after_ldp_mean``,
        ``truncated`` (count), ``timing_mean_s`` (per part) and, for a learned agent, ``learning``: its
        diagnostics (``learners.agents``) averaged over the first and the last ``window`` episodes
        (``{"tv_init": {"first": ..., "last": ...}, ...}``; how far the policy moved from its start).
    """
    n = len(records)
    if n == 0:
        return {"episodes": 0}
    if int(window) < 1:
        raise DPPError(f"window must be at least 1 episode, got {window}")
    w = min(int(window), n)
    p = np.array([r.p_true for r in records])
    matched = np.array([r.p_true_matched for r in records])
    parts = sorted({k for r in records for k in r.timings})
    return {
        "episodes": n,
        "window": w,
        "p_true_mean": float(p.mean()),
        "p_true_first": float(p[:w].mean()),
        "p_true_last": float(p[-w:].mean()),
        "p_true_first50": float(p[:w].mean()),
        "p_true_last50": float(p[-w:].mean()),
        "p_true_windows": {_window_name(a, b): float(p[a - 1 : b].mean()) for a, b in PAPER_WINDOWS if b <= n},
        "p_true_matched_mean": float(np.nanmean(matched)) if np.isfinite(matched).any() else math.nan,
        "accuracy": float(np.mean([r.correct for r in records])),
        "cost_ratio_mean": float(np.mean([r.cost_ratio for r in records])),
        "steps_after_ldp_mean": float(np.mean([r.steps_after_ldp for r in records])),
        "truncated": int(sum(r.truncated for r in records)),
        "timing_mean_s": {k: float(np.mean([r.timings.get(k, 0.0) for r in records])) for k in parts},
        "learning": {k: {"first": _info_mean(records[:w], k), "last": _info_mean(records[-w:], k)}
                     for k in SUMMARY_DIAGNOSTICS if any(k in r.info for r in records)},
    }


#: The learned agents' per-episode diagnostics that :func:`summarize` averages (``learners.agents``):
#: those of the run metrics and the actor's loss.
SUMMARY_DIAGNOSTICS = LEARNING_DIAGNOSTICS + ("actor_loss",)


def _info_mean(records: list[EpisodeRecord], key: str) -> float | None:
    x = [float(r.info[key]) for r in records if isinstance(r.info.get(key), (int, float)) and math.isfinite(r.info[key])]
    return float(np.mean(x)) if x else None


def _metric_table(windows: Iterable[tuple[int, int]] = PAPER_WINDOWS) -> dict[str, tuple[str, Callable[[dict], float | None]]]:
    """The suite-level metrics of :func:`summarize_experiment`: name -> (description, getter on run metrics)."""
    table: dict[str, tuple[str, Callable[[dict], float | None]]] = {}
    for ab in list(windows) + [None]:
        w = "all" if ab is None else _window_name(*ab)
        label = "all episodes" if ab is None else f"episodes {ab[0]}-{ab[1]}"
        table[f"p_true_{w}"] = (f"P(G*|zeta) on the paper's prefix floor(alpha*T), {label}",
                                lambda r, w=w: r.get("p_true", {}).get(w))
        table[f"p_true_matched_{w}"] = (f"P(G*) on the length-matched prefix floor(alpha*T_honest), {label}",
                                        lambda r, w=w: r.get("p_true_matched", {}).get(w))
        for key in ("tv_init", "kl_init"):
            table[f"{key}_{w}"] = (f"learning: mean {key[:2].upper()} of the policy from its initial one over the "
                                   f"visited states, {label}", lambda r, w=w, key=key: r.get("learning", {}).get(key, {}).get(w))
    table["cost_ratio"] = ("path cost / optimal cost", lambda r: r.get("cost_ratio"))
    table["steps_after_ldp"] = ("steps after the last deceptive point", lambda r: r.get("steps_after_ldp"))
    table["truncated_fraction"] = ("fraction of episodes cut by the step cap or not ending at G*",
                                   lambda r: r.get("truncated_fraction"))
    table["ep0_p_true_alpha"] = ("episode-0 P(G*) averaged over alpha, own-length prefix",
                                 lambda r: r.get("ep0_p_true_alpha"))
    table["ep0_p_true_matched_alpha"] = ("episode-0 P(G*) averaged over alpha, length-matched prefix",
                                         lambda r: r.get("ep0_p_true_matched_alpha"))
    return table


#: The names of the suite-level metrics, in table order.
METRICS = tuple(_metric_table())


def summarize_experiment(run_results: dict[RunSpec, dict], methods: Iterable[str], problems: Iterable[str],
                         seeds: Iterable[int], confidence: float = 0.95, n_resamples: int = DEFAULT_RESAMPLES,
                         bootstrap_seed: int = 0) -> dict:
    """Suite-level summary of finished runs (their :func:`run_metrics`), per method.

    Parameters
    ----------
    run_results : dict
        ``RunSpec -> run metrics`` of the finished runs.
    methods, problems, seeds
        The experiment's grid (runs missing from ``run_results`` are listed as ``missing``).
    confidence, n_resamples, bootstrap_seed
        Of the percentile bootstrap (:func:`dpp.stats.bootstrap_ci`); the unit resampled is a run
        (one problem and seed), so the interval covers the spread over problems × seeds.

    Returns
    -------
    dict
        ``methods``: ``{method: {metric: {"mean", "ci_lo", "ci_hi", "n"}}}`` (:data:`METRICS`);
        ``per_problem``: ``{problem: {method: {metric: mean over seeds}}}``; ``initial_condition``
        (episode-0 P(G*) of AM against honest, per problem and for the suite); ``metric_descriptions``;
        ``missing`` (run ids not finished).
    """
    methods, problems, seeds = list(methods), list(problems), list(seeds)
    table = _metric_table()
    by_method: dict[str, dict] = {}
    per_problem: dict[str, dict] = {p: {} for p in problems}
    for m in methods:
        runs = [run_results[RunSpec(p, m, s)] for p in problems for s in seeds if RunSpec(p, m, s) in run_results]
        by_method[m] = {"runs": len(runs)}
        for name, (_, get) in table.items():
            by_method[m][name] = mean_ci([get(r) for r in runs], confidence, n_resamples, bootstrap_seed)
        for p in problems:
            rs = [run_results[RunSpec(p, m, s)] for s in seeds if RunSpec(p, m, s) in run_results]
            per_problem[p][m] = {name: _mean(get(r) for r in rs) for name, (_, get) in table.items()}
            per_problem[p][m]["runs"] = len(rs)
    missing = [RunSpec(p, m, s).run_id for m in methods for p in problems for s in seeds
               if RunSpec(p, m, s) not in run_results]
    return {
        "format": SUMMARY_FORMAT,
        "confidence": confidence,
        "bootstrap_resamples": n_resamples,
        "bootstrap_unit": "run (one problem and seed)",
        "methods": by_method,
        "per_problem": per_problem,
        "initial_condition": _initial_condition(run_results, problems, seeds, confidence, n_resamples, bootstrap_seed),
        "metric_descriptions": {k: v[0] for k, v in table.items()},
        "missing": missing,
    }


def _mean(values) -> float | None:
    """Mean of the finite entries (None when there is none)."""
    x = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    return float(np.mean(x)) if x else None


def _initial_condition(run_results, problems, seeds, confidence, n_resamples, bootstrap_seed) -> dict:
    """Episode-0 P(G*) of AM against honest (both facing the same fresh observer), averaged over α."""
    note = ("episode-0 P(G*|zeta) averaged over alpha ~ U[lo, hi] and seeds, before any observer update; "
            "'holds' where AM's is below honest's (the paper's 'AM deceives well at first')")
    per: dict[str, dict] = {}
    diffs, diffs_m, hon, am, am_m = [], [], [], [], []
    for p in problems:
        pairs = [(run_results[RunSpec(p, "honest", s)], run_results[RunSpec(p, "am", s)]) for s in seeds
                 if RunSpec(p, "honest", s) in run_results and RunSpec(p, "am", s) in run_results]
        if not pairs:
            continue
        h = [a["ep0_p_true_alpha"] for a, _ in pairs]
        a_own = [b["ep0_p_true_alpha"] for _, b in pairs]
        a_match = [b["ep0_p_true_matched_alpha"] for _, b in pairs]
        d = [y - x for x, y in zip(h, a_own)]
        dm = [y - x for x, y in zip(h, a_match)]
        per[p] = {"seeds": len(pairs), "honest": float(np.mean(h)), "am": float(np.mean(a_own)),
                  "am_matched": float(np.mean(a_match)), "am_minus_honest": float(np.mean(d)),
                  "am_matched_minus_honest": float(np.mean(dm)), "holds": bool(np.mean(d) < 0),
                  "holds_matched": bool(np.mean(dm) < 0)}
        diffs += d
        diffs_m += dm
        hon += h
        am += a_own
        am_m += a_match
    if not per:
        return {"note": note + "; needs both honest and am among the methods", "per_problem": {}, "suite": None}
    ci = lambda v: mean_ci(v, confidence, n_resamples, bootstrap_seed)  # noqa: E731
    suite = {"honest": ci(hon), "am": ci(am), "am_matched": ci(am_m), "am_minus_honest": ci(diffs),
             "am_matched_minus_honest": ci(diffs_m),
             "holds_on": sum(v["holds"] for v in per.values()), "holds_matched_on": sum(v["holds_matched"] for v in per.values()),
             "problems": len(per)}
    return {"note": note, "per_problem": per, "suite": suite}


def observer_checks(checks: dict[RunSpec, dict | None], config: ExperimentConfig) -> dict:
    """The ``observer_checks`` block of ``summary.json``: the rational-observer checks behind the runs.

    Returns
    -------
    dict
        ``checked`` (False for a cost-based observer, with a ``note``), ``observers`` (distinct observers
        behind the runs), ``failed`` (how many of them failed the check), ``unknown`` (runs whose check
        is not on record), ``runs_flagged`` (runs behind a failed observer) and ``failed_observers``:
        ``[{"problem", "seed", "observer_hash", "checks", "argmax_agreement", ..., "runs"}]``.
    """
    if not config.learned:
        return {"checked": False, "observers": 0, "failed": 0, "runs_flagged": 0, "failed_observers": [],
                "note": f"the cost-based observer {config.observer!r} is not checked: the rational-observer check "
                        "measures a learned observer against a cost-based one"}
    by_key: dict[str, dict] = {}
    unknown = 0
    for spec, check in sorted(checks.items(), key=lambda kv: (kv[0].problem, kv[0].seed, kv[0].method)):
        if not check:
            unknown += 1
            continue
        key = check.get("observer_hash") or f"{spec.problem}|{spec.seed}"
        entry = by_key.setdefault(key, {"problem": spec.problem, "seed": spec.seed, "check": check, "runs": []})
        entry["runs"].append(spec.run_id)
    failed = [e for e in by_key.values() if not e["check"].get("passed")]
    return {
        "checked": True,
        "observers": len(by_key),
        "failed": len(failed),
        "unknown": unknown,
        "runs_flagged": sum(len(e["runs"]) for e in failed),
        "failed_observers": [
            {"problem": e["problem"], "seed": e["seed"], "observer_hash": e["check"].get("observer_hash"),
             "observer_weights_sha256": e["check"].get("observer_weights_sha256"),
             "failed_checks": [k for k, ok in e["check"].get("checks", {}).items() if not ok],
             **{k: e["check"].get(k) for k in ("argmax_agreement", "entropy_spearman", "entropy_kendall",
                                               "tv_distance", "ece")},
             "runs": e["runs"]}
            for e in failed
        ],
        "note": "rational-observer check of each (problem, seed) observer against AM's cost-based observer "
                "(observers.rational.rational_check); a run behind a failed observer is run and flagged",
    }


def observer_weights(run_results: dict[RunSpec, dict], index: dict, config: ExperimentConfig) -> dict:
    """The ``observer_weights`` block of ``summary.json``: which observer weights the runs faced, by content.

    Parameters
    ----------
    run_results : dict
        ``RunSpec -> run metrics`` of the finished runs.
    index : dict
        The runs of ``index.json`` by run id, with their ``observer_weights_sha256`` (from the run file's
        header: the weights before its first episode).
    config : ExperimentConfig

    Returns
    -------
    dict
        ``by_run`` (run id -> ``observer_weights_sha256``, None when unknown: a run file written before
        headers recorded it), ``distinct`` (distinct weight hashes), ``unknown`` (runs without one),
        ``mixed_cells`` (the (problem, seed) cells whose methods faced different weights, e.g. a folder
        continued on another machine: ``[{"problem", "seed", "weights": {method: hash}}]``; their methods
        are not paired by observer) and a ``note``.  For a cost-based observer ``by_run`` is empty.
    """
    if not config.learned:
        return {"by_run": {}, "distinct": 0, "unknown": 0, "mixed_cells": [],
                "note": f"the cost-based observer {config.observer!r} has no weights"}
    by_run = {spec.run_id: (index.get(spec.run_id) or {}).get("observer_weights_sha256")
              for spec in sorted(run_results, key=lambda s: (s.problem, s.seed, s.method))}
    cells: dict[tuple[str, int], dict[str, str]] = {}
    for spec in run_results:
        if by_run[spec.run_id]:
            cells.setdefault((spec.problem, spec.seed), {})[spec.method] = by_run[spec.run_id]
    mixed = [{"problem": p, "seed": s, "weights": dict(sorted(w.items()))}
             for (p, s), w in sorted(cells.items()) if len(set(w.values())) > 1]
    return {
        "by_run": by_run,
        "distinct": len({h for h in by_run.values() if h}),
        "unknown": sum(h is None for h in by_run.values()),
        "mixed_cells": mixed,
        "note": "observer_weights_sha256: SHA-256 of the pretrained observer's weights before each run "
                "(observers.lstm.LSTMObserver.weights_sha256); the runs of one (problem, seed) share their "
                "observer when their hashes agree (mixed_cells lists those that do not); unknown: run files "
                "written before headers recorded it (paired by the configuration key observer_hash only)",
    }
