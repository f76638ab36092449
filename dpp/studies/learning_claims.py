"""The paper's claims about DeMP, tested with agents that learn: paired by run against frozen and naive.

Reads the runs of one or more experiment folders (or their ``runs.csv``) of the same suite, observer and
episode count, pairs them by run (same problem, seed and pretrained observer: :func:`pair_by_observer`),
and writes per claim of the paper's experiments the paired differences
with 95 % Student-t intervals (:func:`dpp.stats.paired_t_interval`) over the runs that every method
of the comparison finished::

    python -m dpp study learning_claims \\
        --runs results/paper/experiments/drl-49/runs.csv \\
        --experiment out/eval400/lstm \\
        --out results/learning/claims

``--runs`` takes ``runs.csv`` files (the committed summaries of earlier grids: their run records may be
gone); ``--experiment`` takes experiment folders (finished runs from ``index.json``, and the path
diversity from their run records when they are there).  Writes ``OUT/claims.md``, ``OUT/claims.json`` and ``OUT/runs.csv`` (every run used).

The claims (the paper's Section "Experiments"; :data:`CLAIMS`):

* **lowest**: DeMP has the lowest P(G*|ζ) throughout (episodes 1-50, 151-200, 351-400 and all);
* **degrade**: the static baselines' P(G*|ζ) rises over the episodes (351-400 minus 1-50, within a run);
* **costlier**: DeMP is slightly costlier than the other methods (cost ratio);
* **ldp**: DeMP takes the fewest steps after its last deceptive point;
* **disperse**: naive's paths cluster while DeMP's disperse (path spread over the last 50 episodes,
  :func:`dpp.metrics.path_spread`), only where run records are there;
* **meta**: what DeMP's meta-gradient adds over the same agent with β = 0 (not a claim of the paper: the
  control that separates the meta-gradient from re-adapting every M episodes from a fixed θ(0)).

Pairing by observer (:func:`pair_by_observer`, shared by ``m_ablation`` and ``m8_check``): the runs of one
(problem, seed) pair when their observers have equal weights (``observer_weights_sha256``, recorded by
runs since issue 31); a (problem, seed) whose runs faced different weights (folders pretrained on
different machines) is refused with the hashes and runs named, or with ``--allow-mixed-observers`` left
out of every interval and listed apart.  Runs recorded before headers named the weights pair by the
configuration key ``observer_hash`` as before (refused when it differs), and the output says how many
pairs are paired by configuration only.

A claim is called **held** when every one of its paired intervals excludes 0 in the claimed direction,
**contradicted** when one excludes 0 in the other direction, **not shown** otherwise.
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

from dpp.stats import paired_t_interval

WINDOWS = ("1-50", "151-200", "351-400", "all")
#: Display names of the methods as the runner spells them.
LABELS = {
    "honest": "honest", "am": "AM", "deam": "DEAM",
    "naive": "naive (paper)", "demp": "DeMP (paper)", "frozen": "frozen",
    "naive:profile=adaptive": "naive (adaptive)",
    "demp:profile=adaptive:meta_query=next": "DeMP (adaptive)",
    "demp:profile=adaptive:meta_query=next:beta=0": "DeMP β=0 (adaptive)",
    "demp:profile=adaptive": "DeMP (adaptive, query = block)",
}
CLAIMS = ("lowest", "degrade", "costlier", "ldp", "disperse", "meta")


def label(method: str) -> str:
    return LABELS.get(method, method)


def _float(x) -> float | None:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if v == v else None


def runs_from_csv(path: Path) -> dict:
    """``{(method, problem, seed): run}`` from an experiment's ``runs.csv`` (or one of :func:`write_runs_csv`,
    whose CPU seconds and path spreads are read back too)."""
    out = {}
    with open(path, newline="") as fh:
        for row in csv.DictReader(fh):
            out[(row["method"], row["problem"], int(row["seed"]))] = {
                "p_true": {w: _float(row.get(f"p_true_{w}")) for w in WINDOWS},
                "cost_ratio": _float(row.get("cost_ratio")), "steps_after_ldp": _float(row.get("steps_after_ldp")),
                "episodes": int(float(row["episodes"])), "observer_hash": row.get("observer_hash") or None,
                "observer_weights_sha256": row.get("observer_weights_sha256") or None, "source": str(path),
                "cpu_s": _float(row.get("cpu_s")), "file": None}
            # the path spreads of write_runs_csv's files (measured from the records, which may be gone since)
            for k in ("spread_first", "spread_last"):
                if _float(row.get(k)) is not None:
                    out[(row["method"], row["problem"], int(row["seed"]))][k] = _float(row.get(k))
            by_window = {w: _float(row.get(f"cost_ratio_{w}")) for w in WINDOWS if w != "all"}
            if any(v is not None for v in by_window.values()):
                out[(row["method"], row["problem"], int(row["seed"]))]["cost_ratio_window"] = {
                    w: v for w, v in by_window.items() if v is not None}
    return out


def runs_from_experiment(folder: Path) -> dict:
    """``{(method, problem, seed): run}`` of the finished runs of an experiment folder (its ``index.json``)."""
    index = json.loads((folder / "index.json").read_text())["runs"]
    out = {}
    for run_id, e in index.items():
        if e.get("status") != "finished" or not e.get("metrics"):
            continue
        problem, method, seed = run_id.split("|")
        m = e["metrics"]
        out[(method, problem, int(seed))] = {
            "p_true": {w: m["p_true"].get(w) for w in WINDOWS}, "cost_ratio": m.get("cost_ratio"),
            "steps_after_ldp": m.get("steps_after_ldp"), "episodes": m.get("episodes"),
            "observer_hash": e.get("observer_hash"), "observer_weights_sha256": e.get("observer_weights_sha256"),
            "source": str(folder), "cpu_s": e.get("cpu_s"),
            "file": str(folder / e["file"]) if e.get("file") else None}
    return out


def add_spread(runs: dict, window: int = 50) -> None:
    """Fill ``spread_first`` / ``spread_last`` (path spread over the first / last ``window`` episodes) of
    the runs whose record file is there."""
    from dpp.builtin_problems import builtin_problem
    from dpp.domain import domain_of
    from dpp.game.protocol import read_records
    from dpp.metrics import path_spread

    shapes: dict[str, tuple[float, float]] = {}
    for (_, problem, _), r in runs.items():
        if not r.get("file") or not Path(r["file"]).is_file():
            continue
        p = builtin_problem(problem)
        domain = domain_of(p)
        if problem not in shapes:
            shapes[problem] = domain.drawing_shape(p)
        _, recs = read_records(r["file"])
        trajs = [domain.bind_walk(p, rec.trajectory) for rec in recs]
        if len(trajs) >= 2 * window:
            r["spread_first"] = path_spread(trajs[:window], shape=shapes[problem])
            r["spread_last"] = path_spread(trajs[-window:], shape=shapes[problem])


MIXED_HINT = ("rerun them in one folder (one machine), or pass --allow-mixed-observers to leave such pairs out "
              "of the intervals and list them apart")


def add_pairing_arg(ap) -> None:
    """``--allow-mixed-observers``, the option of every study that pairs runs (:func:`pair_by_observer`)."""
    ap.add_argument("--allow-mixed-observers", action="store_true",
                    help="leave a (problem, seed) whose runs faced observers with different weights out of the "
                         "intervals and list it apart (default: refuse it; learning_claims.pair_by_observer)")


def _weights(run: dict) -> str | None:
    return run.get("observer_weights_sha256") or None


def pair_by_observer(runs: dict, allow_mixed: bool = False) -> tuple[dict, dict]:
    """The runs whose (problem, seed) faced one observer, and how each (problem, seed) is paired.

    Parameters
    ----------
    runs : dict
        ``{(method, problem, seed): run}`` with each run's ``observer_weights_sha256`` (None: unknown, a run
        recorded before run headers named the weights) and ``source``.
    allow_mixed : bool
        Leave out a (problem, seed) whose runs faced different weights, and list it, instead of refusing.

    Returns
    -------
    (dict, dict)
        The runs kept, and the pairing: ``by_weights`` (the (problem, seed) whose runs all have one weight
        hash), ``by_configuration_only`` (those with a run of unknown weights: paired by ``observer_hash``
        as before), ``mixed`` (``[{"problem", "seed", "weights": {method: hash}, "sources": {method: source}}]``,
        left out) and their counts ``n_by_weights``, ``n_by_configuration_only``, ``n_mixed``.

    Raises
    ------
    SystemExit
        A (problem, seed) whose runs faced different weights, without ``allow_mixed``: the message names
        the hashes and the runs (method and source) behind each.
    """
    cells: dict[tuple[str, int], dict[str, dict]] = {}
    for (m, p, s), r in runs.items():
        cells.setdefault((p, s), {})[m] = r
    by_weights, by_config, mixed = [], [], []
    for (p, s), by_method in sorted(cells.items()):
        hashes = {_weights(r) for r in by_method.values()} - {None}
        if len(hashes) > 1:
            groups = {h: sorted(f"{m} ({r.get('source')})" for m, r in by_method.items() if _weights(r) == h) for h in sorted(hashes)}
            if not allow_mixed:
                raise SystemExit(f"the runs of {p} seed {s} faced observers with different weights: "
                                 + "; ".join(f"observer_weights_sha256 {h} in {', '.join(g)}" for h, g in groups.items())
                                 + f"; not a paired comparison: {MIXED_HINT}")
            mixed.append({"problem": p, "seed": s, "weights": {m: _weights(r) for m, r in sorted(by_method.items())},
                          "sources": {m: r.get("source") for m, r in sorted(by_method.items())}})
        elif all(_weights(r) for r in by_method.values()):
            by_weights.append([p, s])
        else:
            by_config.append([p, s])
    left_out = {(c["problem"], c["seed"]) for c in mixed}
    kept = {k: v for k, v in runs.items() if (k[1], k[2]) not in left_out}
    return kept, {"n_by_weights": len(by_weights), "n_by_configuration_only": len(by_config), "n_mixed": len(mixed),
                  "by_weights": by_weights, "by_configuration_only": by_config, "mixed": mixed}


def pairing_text(pairing: dict) -> list[str]:
    """Markdown lines saying how the (problem, seed) pairs share their observer (:func:`pair_by_observer`)."""
    lines = ["", "## Pairing by observer", "",
             f"{pairing['n_by_weights']} (problem, seed) pairs faced one observer by its weights "
             f"(equal `observer_weights_sha256`); {pairing['n_by_configuration_only']} are paired by configuration "
             "only (a run recorded before run headers named the weights: equal `observer_hash`, which on another "
             "machine or torch gives other weights); "
             f"{pairing['n_mixed']} faced different weights and are left out of every interval above."]
    for c in pairing["mixed"]:
        lines.append(f"- {c['problem']} seed {c['seed']}: "
                     + ", ".join(f"{m} {(h or 'unknown')[:16]} ({c['sources'][m]})" for m, h in c["weights"].items()))
    return lines


def paired(runs: dict, a: str, b: str, value) -> dict:
    """``value(run_a) − value(run_b)`` paired over the (problem, seed) both finished, with its t interval.

    Two runs pair when their observers' weight hashes agree (both known), else when their configuration
    keys agree (``observer_hash``: runs recorded before the weights were); ``paired_by_configuration_only``
    counts the latter.

    Raises
    ------
    SystemExit
        A pair whose observers differ (by weights, or by configuration when a weight hash is unknown): the
        message names both hashes and both runs (:func:`pair_by_observer` leaves such pairs out first).
    """
    keys = sorted({(p, s) for (m, p, s) in runs if m == a} & {(p, s) for (m, p, s) in runs if m == b})
    xs, ys, used = [], [], []
    by_config = 0
    for p, s in keys:
        ra, rb = runs[(a, p, s)], runs[(b, p, s)]
        wa, wb = _weights(ra), _weights(rb)
        if wa and wb and wa != wb:
            raise SystemExit(f"{a} ({ra.get('source')}) and {b} ({rb.get('source')}) on {p} seed {s} faced observers "
                             f"with different weights (observer_weights_sha256 {wa} vs {wb}): not a paired comparison; "
                             f"{MIXED_HINT}")
        if not (wa and wb) and ra["observer_hash"] and rb["observer_hash"] and ra["observer_hash"] != rb["observer_hash"]:
            raise SystemExit(f"{a} and {b} on {p} seed {s} faced different pretrained observers "
                             f"({ra['observer_hash']} vs {rb['observer_hash']}): not a paired comparison")
        va, vb = value(ra), value(rb)
        if va is None or vb is None:
            continue
        xs.append(va)
        ys.append(vb)
        used.append((p, s))
        by_config += not (wa and wb)
    res = paired_t_interval(xs, ys) if xs else {"mean": None, "ci_lo": None, "ci_hi": None, "n": 0, "excludes_zero": False}
    return {**res, "a": a, "b": b, "runs": len(used), "problems": sorted({p for p, _ in used}),
            "paired_by_configuration_only": by_config}


def verdict(results: list[dict], sign: int) -> str:
    """``held`` if every interval excludes 0 on the ``sign`` side, ``contradicted`` if one excludes it on
    the other, else ``not shown``."""
    if not results or any(r["mean"] is None for r in results):
        return "no data"
    if all(r["excludes_zero"] and r["mean"] * sign > 0 for r in results):
        return "held"
    if any(r["excludes_zero"] and r["mean"] * sign < 0 for r in results):
        return "contradicted"
    return "not shown"


#: Two sides of a comparison are **cost-matched** when the paired 95 % interval of their cost-ratio difference
#: lies within ±COST_MARGIN (issue 14's margin, in cost ratio), **unmatched** when it lies wholly outside, and
#: **undecided** otherwise (:func:`cost_match`).
COST_MARGIN = 0.05


def cost_match(result: dict, margin: float = COST_MARGIN) -> str:
    """``matched`` / ``unmatched`` / ``undecided`` of a paired cost-ratio difference (:func:`paired`).

    A comparison of deception between two methods whose paths cost differently compares two points on a
    deception-cost trade-off; this says whether the cost ratios of the two sides are equal within ``margin``
    (the interval inside ±margin), surely not (the interval wholly outside), or neither.

    Examples
    --------
    >>> cost_match({"mean": 0.01, "ci_lo": -0.02, "ci_hi": 0.04}), cost_match({"mean": 0.3, "ci_lo": 0.2, "ci_hi": 0.4})
    ('matched', 'unmatched')
    >>> cost_match({"mean": 0.04, "ci_lo": 0.01, "ci_hi": 0.07}), cost_match({"mean": None})
    ('undecided', 'no data')
    """
    if result.get("mean") is None:
        return "no data"
    lo, hi = result["ci_lo"], result["ci_hi"]
    if -margin <= lo and hi <= margin:
        return "matched"
    if lo > margin or hi < -margin:
        return "unmatched"
    return "undecided"


def claims(runs: dict, demp_methods: list[str], window: int = 50) -> dict:
    methods = sorted({m for m, _, _ in runs}, key=lambda m: list(LABELS).index(m) if m in LABELS else 99)
    static = [m for m in ("honest", "am", "deam", "frozen") if m in methods]
    out: dict = {"methods": methods, "means": {}, "claims": {}}
    for m in methods:
        rs = [r for (mm, _, _), r in runs.items() if mm == m]
        out["means"][m] = {"runs": len(rs), **{f"p_true_{w}": _mean([r["p_true"][w] for r in rs]) for w in WINDOWS},
                           "cost_ratio": _mean([r["cost_ratio"] for r in rs]),
                           "steps_after_ldp": _mean([r["steps_after_ldp"] for r in rs]),
                           "spread_last": _mean([r.get("spread_last") for r in rs]),
                           "cpu_s": _mean([r.get("cpu_s") for r in rs])}
    for d in demp_methods:
        others = [m for m in methods if m != d and not m.startswith("demp")]
        lowest = [dict(paired(runs, d, o, lambda r, w=w: r["p_true"][w]), window=w) for o in others for w in WINDOWS]
        cost = [paired(runs, d, o, lambda r: r["cost_ratio"]) for o in others]
        ldp = [paired(runs, d, o, lambda r: r["steps_after_ldp"]) for o in others]
        out["claims"][d] = {
            "lowest": {"results": lowest, "verdict": verdict(lowest, -1)},
            "costlier": {"results": cost, "verdict": verdict(cost, +1)},
            "ldp": {"results": ldp, "verdict": verdict(ldp, -1)},
        }
        naive = [m for m in others if m.startswith("naive")]
        spread = [paired(runs, d, n, lambda r: r.get("spread_last")) for n in naive]
        spread = [s for s in spread if s["runs"]]
        out["claims"][d]["disperse"] = {"results": spread, "verdict": verdict(spread, +1) if spread else "no data"}
        beta0 = f"{d}:beta=0"
        if beta0 in methods:
            meta = [dict(paired(runs, d, beta0, lambda r, w=w: r["p_true"][w]), window=w) for w in WINDOWS]
            out["claims"][d]["meta"] = {"results": meta, "verdict": verdict(meta, -1)}
    degrade = []
    for m in static:
        rs = [(k, r) for k, r in runs.items() if k[0] == m]
        last = [r["p_true"]["351-400"] for _, r in rs]
        first = [r["p_true"]["1-50"] for _, r in rs]
        pairs = [(a, b) for a, b in zip(last, first) if a is not None and b is not None]
        res = paired_t_interval([a for a, _ in pairs], [b for _, b in pairs]) if pairs else {"mean": None}
        degrade.append({**res, "a": m, "b": m, "runs": len(pairs), "window": "351-400 minus 1-50"})
    out["claims"]["static"] = {"degrade": {"results": degrade, "verdict": verdict(degrade, +1)}}
    return out


def per_problem(runs: dict, demp_methods: list[str], window: str = "351-400") -> dict:
    """``{demp: {problem: {other: paired difference}}}`` of P(G*) over ``window``, per problem (over its seeds),
    against the frozen control, the naive adapters and the β = 0 control."""
    methods = sorted({m for m, _, _ in runs})
    out: dict = {}
    for d in demp_methods:
        others = [m for m in ("frozen", "naive:profile=adaptive", "naive", f"{d}:beta=0") if m in methods and m != d]
        problems = sorted({p for m, p, _ in runs if m == d})
        out[d] = {p: {o: paired({k: v for k, v in runs.items() if k[1] == p}, d, o, lambda r: r["p_true"][window])
                      for o in others} for p in problems}
    return out


def draw_diagnostics(runs: dict, path: Path) -> None:
    """The learning-diagnostics figure of the learned methods' runs whose record files are there."""
    from dpp.game.figures import plot_learning_diagnostics
    from dpp.game.protocol import read_records

    recs: dict[str, list] = {}
    for (m, _, _), r in sorted(runs.items()):
        if m.split(":")[0] in ("frozen", "naive", "demp", "demp-fo") and r.get("file") and Path(r["file"]).is_file():
            recs.setdefault(m, []).append(read_records(r["file"])[1])
    if recs:
        n = {m: len(v) for m, v in recs.items()}
        plot_learning_diagnostics(recs, path, title=f"learning diagnostics ({', '.join(f'{label(m)}: {k} runs' for m, k in n.items())})",
                                  labels={m: label(m) for m in recs})


def write_runs_csv(runs: dict, path: Path) -> None:
    """Every run used, one line each (method, problem, seed, its metrics, observer hash, CPU seconds, and the
    cost ratio over a window where the caller measured it from the records: ``cost_ratio_351-400`` from
    ``run["cost_ratio_window"]["351-400"]``, so that a page can be redrawn from this file once the records
    are gone)."""
    windows = [x for x in WINDOWS if x != "all"]
    cols = ["method", "problem", "seed", "episodes", *[f"p_true_{w}" for w in WINDOWS], "cost_ratio",
            "steps_after_ldp", "spread_first", "spread_last", "observer_hash", "observer_weights_sha256", "cpu_s",
            "source", *[f"cost_ratio_{w}" for w in windows]]
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for (m, p, s), r in sorted(runs.items()):
            by_window = r.get("cost_ratio_window") or {}
            w.writerow([m, p, s, r["episodes"], *[r["p_true"][x] for x in WINDOWS], r["cost_ratio"],
                        r["steps_after_ldp"], r.get("spread_first"), r.get("spread_last"), r["observer_hash"],
                        _weights(r), r.get("cpu_s"), r["source"], *[by_window.get(x) for x in windows]])


def _mean(xs):
    xs = [x for x in xs if x is not None]
    return sum(xs) / len(xs) if xs else None


def _cell(r: dict) -> str:
    if r.get("mean") is None:
        return "–"
    return f"{r['mean']:+.3f} [{r['ci_lo']:+.3f}, {r['ci_hi']:+.3f}]"


def markdown(res: dict, sources: list[str]) -> str:
    lines = ["# The paper's claims with learning agents: paired by run", "",
             "Made by `python -m dpp study learning_claims` from " + ", ".join(f"`{s}`" for s in sources) + ". "
             "Differences are paired by run (same problem, seed and pretrained observer), mean with its 95 % "
             "Student-t interval over the runs both methods finished. Verdict: **held** when every interval "
             "of the claim excludes 0 in the claimed direction, **contradicted** when one excludes 0 the other "
             "way, **not shown** otherwise. Cost matched: the paired interval of the cost-ratio difference (over "
             f"all episodes) lies within ±{COST_MARGIN:g} (**matched**), wholly outside (**unmatched**), or neither "
             "(**undecided**).", "", "## Means over the runs", "",
             "| method | runs | P(G*) 1-50 | 151-200 | 351-400 | all | cost ratio | steps after LDP | spread, last 50 | CPU s / run |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    f = lambda x, d=3: "–" if x is None else f"{x:.{d}f}"  # noqa: E731
    for m, s in res["means"].items():
        lines.append(f"| {label(m)} | {s['runs']} | " + " | ".join(f(s[f'p_true_{w}']) for w in WINDOWS)
                     + f" | {f(s['cost_ratio'])} | {f(s['steps_after_ldp'], 1)} | {f(s['spread_last'])} | {f(s['cpu_s'], 0)} |")
    for d, cl in res["claims"].items():
        if d == "static":
            continue
        lines += ["", f"## {label(d)} against every other method", "",
                  "| other method | runs | P(G*) 1-50 | 151-200 | 351-400 | all | cost ratio | "
                  f"cost matched (±{COST_MARGIN:g}) | steps after LDP |",
                  "|---|---|---|---|---|---|---|---|---|"]
        by_other: dict[str, dict] = {}
        for r in cl["lowest"]["results"]:
            by_other.setdefault(r["b"], {})[r["window"]] = r
        cost = {r["b"]: r for r in cl["costlier"]["results"]}
        ldp = {r["b"]: r for r in cl["ldp"]["results"]}
        for o, ws in by_other.items():
            n = max(r["runs"] for r in ws.values())
            lines.append(f"| {label(o)} | {n} | " + " | ".join(_cell(ws[w]) for w in WINDOWS)
                         + f" | {_cell(cost[o])} | {cost_match(cost[o])} | {_cell(ldp[o])} |")
        lines += ["", f"Verdicts: lowest P(G*) throughout **{cl['lowest']['verdict']}**; costlier "
                      f"**{cl['costlier']['verdict']}**; fewest steps after LDP **{cl['ldp']['verdict']}**; "
                      f"disperses more than naive **{cl['disperse']['verdict']}**"
                  + "".join(f" ({label(r['b'])}: spread {_cell(r)}, {r['runs']} runs)" for r in cl["disperse"]["results"])
                  + (f"; beyond its β = 0 control **{cl['meta']['verdict']}** ("
                     + ", ".join(f"{r['window']}: {_cell(r)}" for r in cl["meta"]["results"]) + f", {cl['meta']['results'][0]['runs']} runs)"
                     if "meta" in cl else "") + "."]
    for d, rows in res.get("per_problem", {}).items():
        others = list(rows[next(iter(rows))]) if rows else []
        lines += ["", f"## {label(d)} per problem: P(G*) over episodes 351-400, paired by seed", "",
                  "| problem | " + " | ".join(f"minus {label(o)}" for o in others) + " |",
                  "|---|" + "---|" * len(others)]
        for prob, by in rows.items():
            lines.append(f"| {prob} | " + " | ".join(f"{_cell(by[o])} ({by[o]['runs']})" for o in others) + " |")
    deg = res["claims"]["static"]["degrade"]
    lines += ["", "## The static agents degrade (P(G*) over episodes 351-400 minus 1-50, within a run)", "",
              "| method | runs | difference |", "|---|---|---|"]
    lines += [f"| {label(r['a'])} | {r['runs']} | {_cell(r)} |" for r in deg["results"]]
    lines += ["", f"Verdict: **{deg['verdict']}**."]
    if "pairing" in res:
        lines += pairing_text(res["pairing"])
    return "\n".join(lines + [""])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m dpp study learning_claims", description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("--runs", action="append", default=[], metavar="CSV", help="a runs.csv (repeatable)")
    ap.add_argument("--experiment", action="append", default=[], metavar="DIR", help="an experiment folder (repeatable)")
    ap.add_argument("--demp", default="demp:profile=adaptive:meta_query=next,demp",
                    help="the DeMP methods whose claims are tested (comma-separated, as the runner spells them)")
    ap.add_argument("--complete-only", action="store_true",
                    help="keep only the (problem, seed) that every method finished (a grid cut short)")
    ap.add_argument("--diagnostics", action="store_true",
                    help="also draw OUT/diagnostics.png: P(G*|ζ) and how far each learned agent's policy moved, per "
                         "episode (dpp.game.figures.plot_learning_diagnostics), over the runs whose records are there")
    add_pairing_arg(ap)
    ap.add_argument("--out", required=True, metavar="DIR")
    args = ap.parse_args(argv)
    runs: dict = {}
    for p in args.runs:
        runs.update(runs_from_csv(Path(p)))
    for p in args.experiment:
        runs.update(runs_from_experiment(Path(p)))
    if not runs:
        ap.error("no runs: give --runs CSV or --experiment DIR")
    episodes = {r["episodes"] for r in runs.values()}
    if len(episodes) > 1:
        ap.error(f"the runs have different episode counts {sorted(episodes)}: the windows would not match")
    if args.complete_only:
        methods = {m for m, _, _ in runs}
        done = [{(p, s) for (mm, p, s) in runs if mm == m} for m in methods]
        keep = set.intersection(*done)
        runs = {k: v for k, v in runs.items() if (k[1], k[2]) in keep}
    runs, pairing = pair_by_observer(runs, args.allow_mixed_observers)
    add_spread(runs)
    demp = [d for d in args.demp.split(",") if any(m == d for m, _, _ in runs)]
    res = claims(runs, demp)
    res["pairing"] = pairing
    res["per_problem"] = per_problem(runs, demp)
    res["sources"] = args.runs + args.experiment
    res["pairs"] = sorted({(p, s) for _, p, s in runs})
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    write_runs_csv(runs, out / "runs.csv")
    if args.diagnostics:
        draw_diagnostics(runs, out / "diagnostics.png")
    (out / "claims.json").write_text(json.dumps(res, indent=1, default=str))
    (out / "claims.md").write_text(markdown(res, res["sources"]))
    print(markdown(res, res["sources"]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
