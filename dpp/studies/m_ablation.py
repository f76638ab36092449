"""DeMP's meta-episodes M, judged by the rule of ``results/learning/M-ABLATION.md``.

The paper (section "Analysis of Meta Episode Parameter M", Figure 7b) makes four claims about M; this
script tests each on experiment folders that hold DeMP at several M beside ``naive`` and ``frozen``
(paired by (problem, seed) run: the same pretrained observer and θ(0)), with 95 % Student-t intervals:

1. *M = 1 approximates naive*: M1 − naive over episodes 351–400, **held** when the interval lies within
   ±``--margin`` (0.05), **contradicted** when it lies wholly outside on one side; and *with M = 1
   deception decreases over the interactions*: M1's 351–400 minus 1–50 within a run, held when above 0;
2. *larger M maintains or improves deception*: M − M1 for every larger M, held when every interval
   excludes 0 below, contradicted when one excludes 0 above;
3. *an intermediate M is best, an excessive one deteriorates slightly*: M_max − M_best, M_best the
   intermediate M (strictly between the smallest and the largest) of lowest pooled mean, held when the
   interval excludes 0 above (its paired difference to the other intermediate M beside it);
4. *larger M costs more computation*: CPU seconds per run, M_max − M of the profile's default, held when
   above 0.

Every M is also reported against ``frozen`` and ``naive``, and the default M against its β = 0 control
when the folders hold it.  Only the (problem, seed) pairs whose every method finished are used (a grid
cut short), and the count is said; runs of one (problem, seed) that faced different observers are
refused, or left out and listed with ``--allow-mixed-observers`` (``learning_claims.pair_by_observer``:
by weights where the runs recorded them, else by configuration, and the output says how many).  Writes
``OUT/ablation.md``, ``OUT/ablation.json``, ``OUT/ablation_M.png`` (the paper's Figure 7b with its
controls) and ``OUT/runs.csv`` (every run used, with its observer hash and folder).

Example::

    python -m dpp study m_ablation --experiment out/eval400/lstm --experiment out/eval400b/lstm \\
        --out results/learning/ablation-M
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from dpp.stats import paired_t_interval
from dpp.studies import learning_claims as _claims

paired, verdict, runs_from_experiment = _claims.paired, _claims.verdict, _claims.runs_from_experiment
write_runs_csv = _claims.write_runs_csv

__all__ = ["ablation", "main"]

#: DeMP as evaluated (``EVAL.md``): its profile's M is 2.
BASE = "demp:profile=adaptive:meta_query=next"
DEFAULT_M = 2
LATE, EARLY = "351-400", "1-50"


def m_method(base: str, m: int, default_m: int = DEFAULT_M) -> str:
    """The runner's name of DeMP ``base`` at M = ``m`` (the base itself at its default M)."""
    return base if m == default_m else f"{base}:M={m}"


def _fmt(r: dict) -> str:
    if r.get("mean") is None:
        return "–"
    return f"{r['mean']:+.3f} [{r['ci_lo']:+.3f}, {r['ci_hi']:+.3f}]"


def equivalence_verdict(r: dict, margin: float) -> str:
    """``held`` when the interval lies within ±margin, ``contradicted`` when wholly outside on one side."""
    if r.get("mean") is None:
        return "no data"
    if -margin <= r["ci_lo"] and r["ci_hi"] <= margin:
        return "held"
    if r["ci_lo"] > margin or r["ci_hi"] < -margin:
        return "contradicted"
    return "not shown"


def cycle_length(method: str) -> int:
    """Episodes per DeMP cycle of the method name ``method``
    (:attr:`learners.config.LearnerConfig.cycle_episodes` of its settings)."""
    from dpp.game.registry import parse_method
    from learners.config import LearnerConfig, profile_config, settings_from_strings

    _, pairs = parse_method(method)
    settings = settings_from_strings(pairs)
    profile = settings.pop("profile", None)
    config = (profile_config(profile) if profile else LearnerConfig()).replace(**settings)
    return config.cycle_episodes


def split_by_cycle(p_true: list[float], cycle: int, first: int = 350, last: int = 400) -> dict:
    """Mean P(G*|ζ) over episodes ``first``..``last - 1`` (0-based; the default is the window 351–400)
    of the episodes walked with θ(0) (cycle position 0) and of the adapted ones (positions 1 … cycle−1),
    and the share of the former."""
    window = range(first, min(last, len(p_true)))
    at0 = [p_true[e] for e in window if e % cycle == 0]
    adapted = [p_true[e] for e in window if e % cycle != 0]
    return {"theta0": float(np.mean(at0)) if at0 else None, "adapted": float(np.mean(adapted)) if adapted else None,
            "share_theta0": len(at0) / max(1, len(window))}


def cycle_diagnostic(runs: dict, series: list[tuple[str, str]]) -> dict:
    """Post hoc (not one of the plan's claims): for every ``(label, method)`` of ``series`` (the first the
    reference), P(G*) over episodes 351–400 of the episodes walked with the block's initial parameters and
    of the adapted ones, from the run records; and the adapted episodes' P(G*) paired against the
    reference's.  Empty when no record file is there."""
    from dpp.game.protocol import read_records

    split: dict = {}
    for _, meth in series:
        cycle = cycle_length(meth)
        for (mm, p, s), r in runs.items():
            if mm == meth and r.get("file") and Path(r["file"]).is_file():
                split[(meth, p, s)] = split_by_cycle([rec.p_true for rec in read_records(r["file"])[1]], cycle)
    if not split:
        return {}
    out: dict = {"reference": series[0][0], "means": {}, "adapted_vs_reference": {}}
    ref = series[0][1]
    for label, meth in series:
        rs = [v for (mm, _, _), v in split.items() if mm == meth]
        mean = lambda key: float(np.mean([v[key] for v in rs if v[key] is not None])) if rs else None  # noqa: E731
        out["means"][label] = {"cycle": cycle_length(meth), "theta0": mean("theta0"), "adapted": mean("adapted"),
                               "share_theta0": mean("share_theta0"), "runs": len(rs)}
        if meth != ref:
            keys = sorted((p, s) for (mm, p, s) in split if mm == meth and (ref, p, s) in split)
            out["adapted_vs_reference"][label] = paired_t_interval(
                [split[(meth, p, s)]["adapted"] for p, s in keys], [split[(ref, p, s)]["adapted"] for p, s in keys])
    return out


def ablation(runs: dict, base: str, ms: list[int], naive: str, frozen: str, margin: float = 0.05,
             default_m: int = DEFAULT_M) -> dict:
    """The four claims of the module docstring on ``runs`` (``{(method, problem, seed): run}`` as
    :func:`learning_claims.runs_from_experiment` reads them), over the pairs every method finished."""
    ms = sorted(ms)
    if len(ms) < 3:
        raise SystemExit("the ablation needs at least three values of M (smallest, intermediate, largest)")
    names = {m: m_method(base, m, default_m) for m in ms}
    beta0 = f"{base}:beta=0"
    need = list(names.values()) + [naive, frozen]
    done = [{(p, s) for (mm, p, s) in runs if mm == m} for m in need]
    keep = set.intersection(*done) if done else set()
    extra = [beta0] if all((beta0, p, s) in runs for p, s in keep) and keep else []
    runs = {k: v for k, v in runs.items() if (k[1], k[2]) in keep and k[0] in need + extra}
    late = lambda r: r["p_true"].get(LATE)  # noqa: E731
    out: dict = {"pairs": sorted(keep), "n_pairs": len(keep), "problems": sorted({p for p, _ in keep}),
                 "methods": names, "naive": naive, "frozen": frozen, "margin": margin}
    # means per method and window
    out["means"] = {}
    for label, meth in [(f"M={m}", names[m]) for m in ms] + [("naive", naive), ("frozen", frozen)] + (
            [("M=%d β=0" % default_m, beta0)] if extra else []):
        rs = [v for (mm, _, _), v in runs.items() if mm == meth]
        out["means"][label] = {w: (float(np.mean([r["p_true"][w] for r in rs])) if rs else None)
                               for w in _claims.WINDOWS}
        out["means"][label]["cost_ratio"] = float(np.mean([r["cost_ratio"] for r in rs])) if rs else None
        cpu = [r["cpu_s"] for r in rs if r.get("cpu_s") is not None]
        out["means"][label]["cpu_s"] = float(np.mean(cpu)) if cpu else None
    out["vs"] = {f"M={m}": {"frozen": paired(runs, names[m], frozen, late), "naive": paired(runs, names[m], naive, late),
                            "frozen_all": paired(runs, names[m], frozen, lambda r: r["p_true"].get("all"))}
                 for m in ms}
    if extra:
        out["vs"][f"M={default_m}"]["beta0"] = paired(runs, names[default_m], beta0, late)
    # 1. M1 approximates naive; deception decreases with M1
    m1 = ms[0]
    r1 = paired(runs, names[m1], naive, late)
    rs1 = [v for (mm, _, _), v in runs.items() if mm == names[m1]]
    within = paired_t_interval([r["p_true"][LATE] for r in rs1], [r["p_true"][EARLY] for r in rs1]) if rs1 else {"mean": None}
    out["claims"] = {"m1_naive": {"result": r1, "verdict": equivalence_verdict(r1, margin)},
                     "m1_degrades": {"result": within, "verdict": verdict([within], +1) if rs1 else "no data"}}
    # 2. larger M maintains or improves
    r2 = [paired(runs, names[m], names[m1], late) for m in ms[1:]]
    out["claims"]["larger_m_better"] = {"results": {f"M={m}": r for m, r in zip(ms[1:], r2)}, "verdict": verdict(r2, -1)}
    # 3. intermediate best, the largest deteriorates
    inter = ms[1:-1]
    best = min(inter, key=lambda m: out["means"][f"M={m}"][LATE])
    r3 = paired(runs, names[ms[-1]], names[best], late)
    others = {f"M={m}": paired(runs, names[ms[-1]], names[m], late) for m in inter if m != best}
    out["claims"]["largest_deteriorates"] = {"best_intermediate": best, "result": r3, "others": others,
                                             "verdict": verdict([r3], +1)}
    # 4. larger M costs more
    r4 = paired(runs, names[ms[-1]], names[default_m], lambda r: r.get("cpu_s"))
    out["claims"]["costlier"] = {"result": r4, "verdict": verdict([r4], +1)}
    # per problem, each M minus naive (late)
    out["per_problem"] = {}
    for p in out["problems"]:
        sub = {k: v for k, v in runs.items() if k[1] == p}
        out["per_problem"][p] = {f"M={m}": {"naive": paired(sub, names[m], naive, late),
                                            "M1": paired(sub, names[m], names[m1], late) if m != m1 else None}
                                 for m in ms}
    out["cycle"] = cycle_diagnostic(runs, [(f"M={m}", names[m]) for m in ms]
                                    + ([(f"M={default_m} β=0", beta0)] if extra else []))
    out["_runs"] = runs
    return out


def markdown(res: dict, sources: list[str]) -> str:
    c = res["claims"]
    lines = ["# DeMP's meta-episodes M with learners that learn", "",
             f"Made by `python -m dpp study m_ablation` from {', '.join(f'`{s}`' for s in sources)}: "
             f"{res['n_pairs']} (problem, seed) pairs whose every method finished ({', '.join(res['problems'])}). "
             "Paired by run, 95 % Student-t intervals; the claims and verdicts as `results/learning/M-ABLATION.md` "
             "wrote them before the runs.", "",
             "## Means over the runs", "",
             "| method | P(G*) 1-50 | 151-200 | 351-400 | all | cost ratio | CPU s / run |", "|---|---|---|---|---|---|---|"]
    for label, d in res["means"].items():
        f = lambda v, p=3: "–" if v is None else f"{v:.{p}f}"  # noqa: E731
        lines.append(f"| {label} | {f(d['1-50'])} | {f(d['151-200'])} | {f(d['351-400'])} | {f(d['all'])} | "
                     f"{f(d['cost_ratio'])} | {f(d['cpu_s'], 0)} |")
    lines += ["", "## Each M against frozen and naive (P(G*) over episodes 351-400)", "",
              "| M | − frozen | − naive | − frozen (all 400) |", "|---|---|---|---|"]
    for label, d in res["vs"].items():
        lines.append(f"| {label} | {_fmt(d['frozen'])} | {_fmt(d['naive'])} | {_fmt(d['frozen_all'])} |")
        if "beta0" in d:
            lines.append(f"| {label} − its β = 0 control | {_fmt(d['beta0'])} | | |")
    lines += ["", "## The paper's claims", "",
              f"1. *M = 1 approximates naive* (M1 − naive within ±{res['margin']}): {_fmt(c['m1_naive']['result'])} — "
              f"**{c['m1_naive']['verdict']}**; *with M = 1 deception decreases* (351-400 minus 1-50 within a run): "
              f"{_fmt(c['m1_degrades']['result'])} — **{c['m1_degrades']['verdict']}**.",
              "2. *Larger M maintains or improves deception* (M − M1): "
              + "; ".join(f"{k} {_fmt(v)}" for k, v in c["larger_m_better"]["results"].items())
              + f" — **{c['larger_m_better']['verdict']}**.",
              f"3. *An intermediate M is best; an excessive M deteriorates* (largest − M={c['largest_deteriorates']['best_intermediate']}, "
              f"the intermediate of lowest mean): {_fmt(c['largest_deteriorates']['result'])} — "
              f"**{c['largest_deteriorates']['verdict']}**"
              + "".join(f" (against {k}: {_fmt(v)})" for k, v in c["largest_deteriorates"]["others"].items()) + ".",
              f"4. *Larger M costs more computation* (CPU s per run, largest − default): {_fmt(c['costlier']['result'])} — "
              f"**{c['costlier']['verdict']}**.", "",
              "## Per problem: each M minus naive (351-400)", ""]
    cyc = res.get("cycle") or {}
    ms = list(next(iter(res["per_problem"].values())).keys()) if res["per_problem"] else []
    lines += ["| problem | " + " | ".join(ms) + " |", "|---|" + "---|" * len(ms)]
    for p, d in res["per_problem"].items():
        lines.append(f"| {p} | " + " | ".join(f"{_fmt(d[m]['naive'])} ({d[m]['naive']['runs']})" for m in ms) + " |")
    if cyc:
        lines += ["", "## Where in DeMP's cycle (post hoc, not one of the plan's claims)", "",
                  "A cycle is M episodes (M + 1 with `meta_query=next`, the query episode walked with θ(M)); its "
                  "first episode is walked with the block's initial parameters θ(0), the others with adapted "
                  "ones. P(G*) over episodes 351-400, mean over the runs:", "",
                  f"| M | cycle | share of θ(0) episodes | P(G*) θ(0) episodes | P(G*) adapted episodes | adapted − {cyc['reference']}'s adapted |",
                  "|---|---|---|---|---|---|"]
        for label, d in cyc["means"].items():
            f = lambda v: "–" if v is None else f"{v:.3f}"  # noqa: E731
            vs = cyc["adapted_vs_reference"].get(label)
            lines.append(f"| {label} | {d['cycle']} | {f(d['share_theta0'])} | {f(d['theta0'])} | {f(d['adapted'])} | "
                         f"{_fmt(vs) if vs else '–'} |")
    if "pairing" in res:
        lines += _claims.pairing_text(res["pairing"])
    return "\n".join(lines) + "\n"


#: The windows of episodes of the figure's right panel (the windows the claims are read over).
FIGURE_WINDOWS = ("1-50", "151-200", "351-400")


def _series_styles(res: dict) -> list[tuple[str, str, dict]]:
    """``(label, method, matplotlib style)`` of every curve: M on one sequential scale (dark: small M), naive
    and frozen in their colours of the project's palette (:mod:`dpp.game.palette`, as in Figure 5)."""
    import matplotlib

    from dpp.game.palette import method_colour

    ms = list(res["methods"])
    out = [(f"M={m}", meth, dict(color=matplotlib.colormaps["viridis"](0.85 * i / max(1, len(ms) - 1))))
           for i, (m, meth) in enumerate(res["methods"].items())]
    out.append(("naive", res["naive"], dict(color=method_colour(res["naive"]) or "tab:orange", lw=2)))
    out.append(("frozen", res["frozen"], dict(color=method_colour(res["frozen"]) or "0.4", lw=2, ls="--")))
    return out


def draw(res: dict, path: Path, window: int = 25) -> None:
    """The paper's Figure 7b with its controls, in two panels.

    Left: P(G*|ζ) per episode (each run's running mean over ``window`` episodes), the mean over the runs of
    every M, naive and frozen with its 95 % Student-t band over the runs (:func:`dpp.game.figures.plot_band`),
    from the run records where they are there.  Right: P(G*|ζ) over each window of :data:`FIGURE_WINDOWS`
    (each run's mean over the window, from the runs' summaries: ``runs.csv`` suffices), the mean over the
    runs with its 95 % Student-t interval: the numbers the claims are judged on.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from dpp.game.figures import BAND_MIN_RUNS, ci_half_width, ci_title, plot_band
    from dpp.game.protocol import read_records

    runs = res["_runs"]
    series = _series_styles(res)
    records = any(r.get("file") and Path(r["file"]).is_file() for r in runs.values())
    if records:
        fig, (ax, bx) = plt.subplots(1, 2, figsize=(12.5, 4.6), width_ratios=(1.6, 1.0), layout="constrained")
    else:  # only the runs' summaries (a committed runs.csv): the per-window panel alone, and the figure says so
        fig, bx = plt.subplots(figsize=(9.0, 4.6), layout="constrained")
        ax = None
    n_curves = 0
    for label, meth, style in (series if records else []):
        curves = []
        for (mm, _, _), r in sorted(runs.items()):
            if mm == meth and r.get("file") and Path(r["file"]).is_file():
                curves.append(np.array([rec.p_true for rec in read_records(r["file"])[1]], dtype=np.float64))
        if not curves:
            continue
        n = min(c.size for c in curves)
        k = min(window, n)
        smooth = np.array([np.convolve(c[:n], np.ones(k) / k, mode="valid") for c in curves])
        plot_band(ax, np.arange(k, n + 1), smooth, f"{label} ({len(curves)} runs)", style["color"])
        if style.get("ls"):
            ax.lines[-1].set_linestyle(style["ls"])
        n_curves = max(n_curves, len(curves))
    if ax is not None:
        ax.set_xlabel("episode")
        ax.set_ylabel(f"P(G*|ζ), running mean of {window} episodes")
        ax.set_title("per episode", fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, title=ci_title(n_curves, "run"), title_fontsize=8)
    x = np.arange(len(FIGURE_WINDOWS), dtype=float)
    width = 0.8 / max(1, len(series))
    n_runs = 0
    for i, (label, meth, style) in enumerate(series):
        vals = [[r["p_true"].get(w) for (mm, _, _), r in sorted(runs.items()) if mm == meth] for w in FIGURE_WINDOWS]
        vals = [np.array([v for v in vs if v is not None], dtype=np.float64) for vs in vals]
        if not any(v.size for v in vals):
            continue
        n_runs = max(n_runs, max(v.size for v in vals))
        mean = np.array([v.mean() if v.size else np.nan for v in vals])
        half = np.array([float(ci_half_width(v)) if v.size >= BAND_MIN_RUNS else 0.0 for v in vals])
        bx.errorbar(x + (i - (len(series) - 1) / 2) * width, mean, yerr=half, fmt="o", ms=4, capsize=3,
                    color=style["color"], label=f"{label} ({max(v.size for v in vals)} runs)",
                    mfc="white" if style.get("ls") else style["color"])
    bx.set_xticks(x, [f"episodes {w}" for w in FIGURE_WINDOWS])
    bx.set_ylabel("P(G*|ζ), mean over the window")
    bx.set_title("per window (the windows of the claims; each method's own interval: the claims' paired\n"
                 "differences, in ablation.md, are narrower)" + ("" if records else
                 "\ndrawn from the runs' summaries: no run records here, so no per-episode panel"), fontsize=9)
    bx.grid(alpha=0.3, axis="y")
    if bx.lines or bx.collections:
        bx.legend(fontsize=8, title=("error bars: " + ci_title(n_runs, "run")).replace("\n", " "), title_fontsize=8,
                  loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0)
    fig.suptitle("DeMP's meta-episodes M (adaptive profile) beside naive and frozen", fontsize=11)
    fig.savefig(path, dpi=130)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m dpp study m_ablation", description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("--runs", action="append", default=[], metavar="CSV",
                    help="a runs.csv of an earlier analysis (repeatable; the committed summaries, whose run records "
                         "may be gone: the figure then has its per-window panel only, and the post-hoc cycle table, "
                         "which needs the records, is left out)")
    ap.add_argument("--figure-only", action="store_true",
                    help="write OUT/ablation_M.png only (e.g. redraw it from a committed runs.csv)")
    ap.add_argument("--experiment", action="append", default=[], metavar="DIR",
                    help="an experiment folder (repeatable; a run (method, problem, seed) is taken from the last folder holding it; the runs of one (problem, seed) must share one observer)")
    ap.add_argument("--demp", default=BASE, help=f"DeMP at its default M (default {BASE})")
    ap.add_argument("--m", default="1,2,4,8", help="the values of M (default 1,2,4,8)")
    ap.add_argument("--default-m", type=int, default=DEFAULT_M, help="the M of --demp itself (default 2)")
    ap.add_argument("--naive", default="naive:profile=adaptive")
    ap.add_argument("--frozen", default="frozen")
    ap.add_argument("--margin", type=float, default=0.05, help="claim 1's equivalence margin (default 0.05)")
    _claims.add_pairing_arg(ap)
    ap.add_argument("--out", required=True, metavar="DIR")
    args = ap.parse_args(argv)
    try:
        ms = sorted({int(v) for v in args.m.split(",") if v.strip()})
    except ValueError:
        ap.error(f"--m {args.m!r} must be integers separated by commas")
    if args.default_m not in ms or any(m < 1 for m in ms):
        ap.error(f"--m must hold positive values including the default M {args.default_m}")
    if not args.runs and not args.experiment:
        ap.error("no runs: give --experiment DIR or --runs CSV")
    runs: dict = {}
    for p in args.runs:
        runs.update(_claims.runs_from_csv(Path(p)))
    for p in args.experiment:
        runs.update(runs_from_experiment(Path(p)))
    runs, pairing = _claims.pair_by_observer(runs, args.allow_mixed_observers)
    res = ablation(runs, args.demp, ms, args.naive, args.frozen, args.margin, args.default_m)
    res["pairing"] = pairing
    if not res["n_pairs"]:
        print("error: no (problem, seed) pair has every method finished", file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    draw(res, out / "ablation_M.png")
    if args.figure_only:
        print(out / "ablation_M.png")
        return 0
    write_outputs(out, "ablation", res, lambda r: markdown(r, args.runs + args.experiment))
    return 0


def write_outputs(out: Path, stem: str, res: dict, to_markdown) -> None:
    """``OUT/runs.csv`` (every run used: ``res["_runs"]``, removed), ``OUT/<stem>.json`` and
    ``OUT/<stem>.md`` (``to_markdown(res)``, also printed)."""
    write_runs_csv(res.pop("_runs"), out / "runs.csv")  # every run used, with its observer hash and folder
    (out / f"{stem}.json").write_text(json.dumps(res, indent=1, default=str))
    md = to_markdown(res)
    (out / f"{stem}.md").write_text(md)
    print(md)


if __name__ == "__main__":
    raise SystemExit(main())
