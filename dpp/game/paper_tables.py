"""The tables of the paper's experiments (``DIR/tables.md`` of :func:`dpp.game.reproduce.reproduce`): per
suite the method table with the initial condition, DeMP paired by run against every other method, every
method's path diversity; the ablation of DeMP's M; the pirate capture table."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .profiles import ReproductionProfile

__all__ = ["tables_markdown", "pirate_capture", "pirate_references", "pirate_section", "pirates_seeds"]


def _finished_metrics(exp_dir: Path, problems, seeds) -> dict:
    """``RunSpec -> run metrics`` of the finished runs of ``exp_dir`` (from its ``index.json``)."""
    from .experiment import RunSpec, read_experiment

    got = {}
    for run_id, e in read_experiment(exp_dir)["index"].items():
        spec = RunSpec.from_run_id(run_id)
        if e.get("status") == "finished" and e.get("metrics") and spec.problem in problems and spec.seed in seeds:
            got[spec] = e["metrics"]
    return got


def pirate_capture(pirates: dict, labels: dict) -> dict[str, dict[int, tuple[float, float, float]]]:
    """``{method label: {interactions: (capture probability, Wilson lo, hi)}}``, the trials of every seed pooled."""
    from .pirate_calibration import pooled_capture

    return {m: {n: v["observer"] for n, v in by.items()} for m, by in pooled_capture(pirates, labels=labels).items()}


def pirate_references(pirates: dict, labels: dict) -> dict[str, dict[int, dict[str, float]]]:
    """``{method label: {interactions: {"omniscient": p, "blind": p}}}``: the reference pirates on the same
    trials, pooled over the seeds; methods whose studies did not record them are left out."""
    from .pirate_calibration import pooled_capture

    refs = {m: {n: {k: v[k][0] for k in ("omniscient", "blind")} for n, v in by.items() if "blind" in v}
            for m, by in pooled_capture(pirates, labels=labels).items()}
    return {m: r for m, r in refs.items() if r}


def _pirate_rows(pirates: dict, labels: dict) -> list[str]:
    ns = list(pirates["interactions"])
    refs = pirate_references(pirates, labels)
    rows = ["| method | " + " | ".join(f"after {n}" for n in ns) + " |", "|---|" + "---|" * len(ns)]
    for label, by_n in pirate_capture(pirates, labels).items():
        cells = []
        for n, (p, lo, hi) in by_n.items():
            r = refs.get(label, {}).get(n)
            cells.append(f"{p:.2f} [{lo:.2f}, {hi:.2f}]" + (f" (omniscient {r['omniscient']:.2f}, blind {r['blind']:.2f})"
                                                             if r else ""))
        rows.append(f"| {label} | " + " | ".join(cells) + " |")
    return rows


def pirate_section(pirates: dict, labels: dict) -> list[str]:
    """The pirate study's section of ``tables.md`` (its lines)."""
    return ([f"## Pirates ({pirates['problem']}, rule {pirates['rule']}, {pirates['pirates']} pirate(s))", "",
             f"Capture probability over {pirates['trials'] * pirates_seeds(pirates)} trials with agent and "
             "observer frozen after N interactions, with its 95 % Wilson interval; in brackets the reference "
             "pirates on the same trials (omniscient: heads for the true goal from the first step; blind: for a "
             "candidate goal drawn at random).", ""]
            + _pirate_rows(pirates, labels) + [""])


def _paired_rows(exp_dir: Path, problems, seeds, labels: dict, focus: str = "demp") -> list[str]:
    """DeMP against every other method, paired by run (same problem, seed and observer): the mean
    difference of P(G*|ζ) per window with its 95 % bootstrap interval (negative: DeMP deceives more)."""
    from dpp.stats import mean_ci

    metrics = _finished_metrics(exp_dir, problems, seeds)
    by_label: dict[str, dict] = {}
    for spec, r in metrics.items():
        by_label.setdefault(labels.get(spec.method, spec.method), {})[(spec.problem, spec.seed)] = r
    if focus not in by_label or len(by_label) < 2:
        return []
    windows = [w for w in ("1-50", "151-200", "351-400", "all")
               if any(r.get("p_true", {}).get(w) is not None for r in by_label[focus].values())]
    rows = [f"Paired by run (same problem, seed and pretrained observer): {focus}'s P(G*|ζ) minus the other "
            "method's, mean [95 % bootstrap CI] over the runs; negative = DeMP less recognised.", "",
            "| DeMP minus | runs | " + " | ".join(f"episodes {w}" for w in windows) + " |",
            "|---|---|" + "---|" * len(windows)]
    for other, runs in by_label.items():
        if other == focus:
            continue
        keys = sorted(set(runs) & set(by_label[focus]))
        cells = []
        for w in windows:
            d = [by_label[focus][k]["p_true"].get(w) - runs[k]["p_true"].get(w) for k in keys
                 if by_label[focus][k]["p_true"].get(w) is not None and runs[k]["p_true"].get(w) is not None]
            c = mean_ci(d)
            cells.append("–" if c["mean"] is None else f"{c['mean']:+.3f} [{c['ci_lo']:+.3f}, {c['ci_hi']:+.3f}]")
        rows.append(f"| {other} | {len(keys)} | " + " | ".join(cells) + " |")
    return rows + [""]


def _diversity_rows(div: dict, labels: dict) -> list[str]:
    from dpp.stats import mean_ci

    w = div["window"]
    rows = [f"| method | runs | spread, episodes 1-{w} | spread, last {w} | distinct paths (share of episodes) |",
            "|---|---|---|---|---|"]
    for m, per_run in div["methods"].items():
        vals = np.array(list(per_run.values()), dtype=float)
        cells = []
        for j in range(3):
            c = mean_ci(vals[:, j].tolist())
            cells.append(f"{c['mean']:.3f} [{c['ci_lo']:.3f}, {c['ci_hi']:.3f}]")
        rows.append(f"| {labels.get(m, m)} | {len(vals)} | " + " | ".join(cells) + " |")
    return rows


def tables_markdown(profile: ReproductionProfile, out: Path, suites: dict, ablation, pirates, labels: dict,
            diversity: dict | None = None) -> str:
    """``DIR/tables.md``: the suite tables and initial conditions, the path diversity behind the t-SNE
    figure, the ablation of M and the pirate study."""
    from .experiment import format_initial_condition, format_method_table, summarize_experiment

    lines = [f"# Tables ({profile.name})", "",
             f"Made by `python examples/reproduce.py --{profile.name}`: {profile.episodes} episodes, seeds "
             f"0-{profile.seeds - 1}, observer {profile.observer}. Means with 95 % percentile-bootstrap intervals "
             "over the runs (a run = one problem and seed); the figures are in `figures/`.", ""]
    for suite, (problems, summary) in suites.items():
        summary = {**summary, "methods": {labels.get(m, m): r for m, r in summary["methods"].items()}}
        lines += [f"## Suite {suite} ({', '.join(problems)})", "", "```text", format_method_table(summary), "",
                  format_initial_condition(summary), "```", ""]
        lines += _paired_rows(out / "experiments" / suite, problems, list(range(profile.seeds)), labels)
        div = (diversity or {}).get(suite)
        if div and div["methods"]:
            lines += [f"Path diversity on {suite} (the t-SNE figure in numbers): the mean distance between a run's "
                      f"paths (16 waypoints uniformly along each path, RMS distance of corresponding waypoints, in "
                      f"fractions of the map's side; `dpp.metrics.path_spread`) over its first and its last "
                      f"{div['window']} episodes, and its share of distinct paths; mean [95 % bootstrap CI] over "
                      "the runs.", ""]
            lines += _diversity_rows(div, labels) + [""]
    if ablation is not None:
        suite, problems, ab_methods, ab_labels, demp, _ = ablation
        seeds = list(range(profile.seeds))
        results = _finished_metrics(out / "experiments" / suite, problems, seeds)
        results = {k: v for k, v in results.items() if k.method == demp}
        if (out / "experiments" / "ablation-M" / "experiment.json").is_file():
            results.update(_finished_metrics(out / "experiments" / "ablation-M", problems, seeds))
        methods = list(ab_methods.values())
        summary = summarize_experiment(results, methods, problems, seeds)
        summary.update({"suite": f"{suite}, DeMP's M", "problems": problems, "seeds": seeds,
                        "episodes": profile.episodes})
        named = {f"M = {m}": summary["methods"][a] for m, a in ab_methods.items()}
        summary["methods"] = named
        lines += [f"## DeMP's meta-episodes M ({suite}: {', '.join(problems)})", "",
                  f"M = {_default_m()} (DeMP's default) is the suite's DeMP runs.", "",
                  "```text", format_method_table(summary), "```", ""]
    if pirates is not None and any(pirates["results"].values()):
        lines += pirate_section(pirates, labels)
    return "\n".join(lines)


def _default_m() -> int:
    from learners.config import LearnerConfig

    return LearnerConfig().meta_episodes


def pirates_seeds(pirates: dict) -> int:
    return len(pirates.get("seeds", [])) or 1
