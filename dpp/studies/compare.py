"""Paired comparisons of any two methods of an experiment: by run and by problem, beside their costs.

The plans of ``results/`` state their questions as paired differences ``A − B`` of P(G*|ζ) over an
episode window ("anticipate:budget=1.25 − DeMP over 351–400, held when its interval is below 0").
This study computes them, for any methods, from experiment folders (or ``runs.csv`` files)::

    python -m dpp study compare --experiment out/roads-eval \\
        --pair anticipate:budget=1.25,frozen --pair anticipate:budget=1.25,demp:profile=adaptive:meta_query=next \\
        --windows 1-50,351-400 --out out/compare

For each pair and window it reports

* **by run**: the mean of ``A − B`` over the (problem, seed) runs both finished, with its 95 % Student-t
  interval (:func:`dpp.stats.paired_t_interval`), ``n`` = runs;
* **by problem**: each problem's mean difference over its seeds, then the t interval over problems
  (runs of one problem correlate, so this is the conservative reading), ``n`` = problems;
* **cost**: the same two intervals of the cost-ratio difference (over all episodes, and over the window
  itself where the run records are there), so that a lower P(G*) bought with a longer walk reads as such;
* ``verdict``: ``below`` / ``above`` when the by-run interval excludes 0 on that side, ``not shown``
  otherwise, and ``by_problem_too`` whether the by-problem interval excludes 0 on the same side.

Runs pair only when they faced one observer (:func:`dpp.studies.learning_claims.pair_by_observer`: equal
``observer_weights_sha256``; a (problem, seed) whose runs faced different weights is refused, or with
``--allow-mixed-observers`` left out and listed).  Per method it also gives each problem's mean cost ratio
(whether an agent moved off the optimal route at all).  Writes ``OUT/compare.md`` and ``OUT/compare.json``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from dpp.errors import DPPError
from dpp.stats import paired_t_interval

from .learning_claims import (WINDOWS, add_pairing_arg, label, pair_by_observer, pairing_text, paired,
                              runs_from_csv, runs_from_experiment)

__all__ = ["window_cost_ratio", "window_mean", "compare_pair", "compare", "markdown", "main"]


def _window(w: str, episodes: int) -> tuple[int, int]:
    """Episode indices ``[lo, hi)`` (0-based) of window ``w`` ("351-400" is episodes 351..400, 1-based)."""
    if w == "all":
        return 0, episodes
    try:
        lo, hi = (int(x) for x in w.split("-"))
    except ValueError:
        raise DPPError(f"a window is 'all' or 'FIRST-LAST' (1-based episodes, e.g. 351-400), got {w!r}") from None
    if not 1 <= lo <= hi:
        raise DPPError(f"window {w!r} must satisfy 1 <= FIRST <= LAST")
    return lo - 1, hi


def window_cost_ratio(run: dict, window: str) -> float | None:
    """A run's mean cost ratio over the episodes of ``window``, from its record file (None without one).

    Parameters
    ----------
    run : dict
        A run of :func:`dpp.studies.learning_claims.runs_from_experiment` (its ``file``, the JSONL records).
    window : str
        ``"all"`` or ``"FIRST-LAST"``, 1-based episodes.

    Returns
    -------
    float or None
        Mean of the episodes' ``cost_ratio`` (walked cost / optimal cost to the true goal, dimensionless);
        without the record file, the run's ``cost_ratio_window[window]`` (read back from a ``runs.csv`` of
        :func:`dpp.studies.learning_claims.write_runs_csv`), else None.
    """
    if window == "all":
        return run.get("cost_ratio")
    value = window_mean(run, "cost_ratio", window)
    if value is None:  # the records are gone: the value a runs.csv of write_runs_csv kept, if any
        value = (run.get("cost_ratio_window") or {}).get(window)
    return value


def window_mean(run: dict, key: str, window: str) -> float | None:
    """The mean of the episodes' ``key`` (e.g. ``"p_true"``, ``"cost_ratio"``) over ``window``
    ("FIRST-LAST", 1-based, or "all") from a run's record file; None without the file or when the run
    is shorter than the window.  The per-episode values are read once per run and key (cached in ``run``)."""
    cache = run.setdefault("_episode_values", {})
    if key not in cache:
        path = run.get("file")
        if not path or not Path(path).is_file():
            return None
        values = []
        with open(path) as fh:
            for line in fh:
                if '"type": "episode"' in line[:40]:
                    values.append(float(json.loads(line)[key]))
        cache[key] = np.asarray(values, dtype=np.float64)
    values = cache[key]
    lo, hi = _window(window, len(values))
    if hi > len(values) or hi <= lo:
        return None
    return float(values[lo:hi].mean())


def _by_problem(runs: dict, a: str, b: str, value) -> dict:
    """The t interval over problems of each problem's mean ``value(A) − value(B)`` over its seeds."""
    per: dict[str, list[float]] = {}
    for (m, p, s) in sorted(runs):
        if m != a or (b, p, s) not in runs:
            continue
        va, vb = value(runs[(a, p, s)]), value(runs[(b, p, s)])
        if va is not None and vb is not None:
            per.setdefault(p, []).append(va - vb)
    means = [float(np.mean(v)) for _, v in sorted(per.items())]
    res = paired_t_interval(means, [0.0] * len(means)) if means else {
        "mean": None, "ci_lo": None, "ci_hi": None, "n": 0, "excludes_zero": False}
    return {**res, "per_problem": {p: float(np.mean(v)) for p, v in sorted(per.items())}}


def _side(r: dict) -> str:
    if r["mean"] is None or not r["excludes_zero"]:
        return "not shown"
    return "below" if r["mean"] < 0 else "above"


def compare_pair(runs: dict, a: str, b: str, windows: tuple[str, ...]) -> dict:
    """``A − B`` per window: P(G*) and cost ratio, by run and by problem (module docstring)."""
    for m in (a, b):
        if not any(k[0] == m for k in runs):
            known = ", ".join(sorted({k[0] for k in runs}))
            raise DPPError(f"method {m!r} has no finished run in the experiments given; they have: {known}")
    all_cost = lambda r: r.get("cost_ratio")  # noqa: E731
    out: dict = {"a": a, "b": b, "windows": {},
                 "cost_ratio_all": {"by_run": paired(runs, a, b, all_cost), "by_problem": _by_problem(runs, a, b, all_cost)}}
    for w in windows:
        if w not in WINDOWS:
            raise DPPError(f"window {w!r}: the runs summarise P(G*) over {', '.join(WINDOWS)} only")
        p_val = lambda r, w=w: r["p_true"].get(w)  # noqa: E731
        c_val = lambda r, w=w: window_cost_ratio(r, w)  # noqa: E731
        by_run = paired(runs, a, b, p_val)
        entry = {"p_true": {"by_run": by_run, "by_problem": _by_problem(runs, a, b, p_val)},
                 "cost_ratio": {"by_run": paired(runs, a, b, c_val), "by_problem": _by_problem(runs, a, b, c_val)}}
        side = _side(by_run)
        entry["verdict"] = side
        entry["by_problem_too"] = side != "not shown" and _side(entry["p_true"]["by_problem"]) == side
        out["windows"][w] = entry
    return out


def compare(runs: dict, pairs: list[tuple[str, str]], windows: tuple[str, ...] = ("1-50", "351-400"),
            allow_mixed: bool = False) -> dict:
    """Every pair's comparison (:func:`compare_pair`), each method's cost ratio per problem, the pairing."""
    runs, pairing = pair_by_observer(runs, allow_mixed=allow_mixed)
    methods = sorted({m for p in pairs for m in p})
    cost: dict = {}
    for m in methods:
        per: dict[str, list[float]] = {}
        for (mm, p, _), r in sorted(runs.items()):
            if mm == m and r.get("cost_ratio") is not None:
                per.setdefault(p, []).append(float(r["cost_ratio"]))
        cost[m] = {p: float(np.mean(v)) for p, v in per.items()}
    return {"pairs": [compare_pair(runs, a, b, windows) for a, b in pairs], "cost_ratio_by_problem": cost,
            "pairing": pairing, "windows": list(windows)}


def _iv(r: dict, digits: int = 3) -> str:
    if r["mean"] is None:
        return "–"
    f = f"{{:+.{digits}f}}"
    return f"{f.format(r['mean'])} [{f.format(r['ci_lo'])}, {f.format(r['ci_hi'])}] (n = {r['n']})"


def markdown(res: dict, sources: list[str]) -> str:
    """The comparison as a markdown page."""
    lines = ["# Paired comparisons", "", "Sources: " + ", ".join(f"`{s}`" for s in sources), "",
             "Δ = A − B, mean with its 95 % Student-t interval; by run over (problem, seed), by problem over the "
             "problems' means. Verdict: the side of 0 the by-run interval excludes (`not shown`: it contains 0).",
             "", "| A | B | window | Δ P(G*) by run | Δ P(G*) by problem | verdict | Δ cost ratio (all) by run | "
             "Δ cost ratio (window) by run |", "|---|---|---|---|---|---|---|---|"]
    for pr in res["pairs"]:
        for w, e in pr["windows"].items():
            v = e["verdict"] + ("" if e["verdict"] == "not shown" else
                                (", by problem too" if e["by_problem_too"] else ", not by problem"))
            cost_w = e["cost_ratio"]
            lines.append(f"| {label(pr['a'])} | {label(pr['b'])} | {w} | {_iv(e['p_true']['by_run'])} | "
                         f"{_iv(e['p_true']['by_problem'])} | {v} | "
                         f"{_iv(pr['cost_ratio_all']['by_run'])} | {_iv(cost_w['by_run'])} |")
    lines += ["", "## Mean cost ratio per problem (over all episodes and seeds)", ""]
    problems = sorted({p for c in res["cost_ratio_by_problem"].values() for p in c})
    lines += ["| method | " + " | ".join(problems) + " |", "|---|" + "---|" * len(problems)]
    for m, c in res["cost_ratio_by_problem"].items():
        lines.append(f"| {label(m)} | " + " | ".join(f"{c[p]:.3f}" if p in c else "–" for p in problems) + " |")
    lines += pairing_text(res["pairing"])
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m dpp study compare",
                                 description="Paired comparisons of any two methods: by run and by problem, "
                                             "beside their costs.",
                                 epilog=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--experiment", action="append", default=[], type=Path, help="an experiment folder (repeatable)")
    ap.add_argument("--runs", action="append", default=[], type=Path, help="a runs.csv (repeatable)")
    ap.add_argument("--pair", action="append", default=[], required=True, metavar="A,B",
                    help="two methods as the runner spells them, comma-separated: A − B (repeatable)")
    ap.add_argument("--windows", default="1-50,351-400", help=f"comma-separated, of {', '.join(WINDOWS)}")
    add_pairing_arg(ap)
    ap.add_argument("--out", type=Path, help="write OUT/compare.md and OUT/compare.json")
    args = ap.parse_args(argv)
    if not args.experiment and not args.runs:
        ap.error("give at least one --experiment or --runs")
    runs: dict = {}
    for folder in args.experiment:
        if not (folder / "index.json").is_file():
            ap.error(f"{folder} is not an experiment folder (no index.json)")
        runs.update(runs_from_experiment(folder))
    for path in args.runs:
        runs.update(runs_from_csv(path))
    pairs = []
    for spec in args.pair:
        parts = spec.split(",")
        if len(parts) != 2 or not all(parts):
            ap.error(f"--pair takes two methods separated by a comma, got {spec!r}")
        pairs.append((parts[0], parts[1]))
    windows = tuple(w for w in args.windows.split(",") if w)
    try:
        res = compare(runs, pairs, windows, allow_mixed=args.allow_mixed_observers)
    except DPPError as e:
        ap.exit(2, f"error: {e}\n")
    text = markdown(res, [str(s) for s in args.experiment + args.runs])
    print(text, end="")
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "compare.md").write_text(text)
        clean = json.loads(json.dumps(res, default=lambda o: None))
        (args.out / "compare.json").write_text(json.dumps(clean, indent=1) + "\n")
    return 0
