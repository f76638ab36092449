"""The pirate study of ``examples/reproduce.py`` alone, with the calibration of every pirate rule.

    python -m dpp study pirate_study --quick                    # minutes: 1 seed, lstm-quick, 10/30/60
    python -m dpp study pirate_study --paper --workers 2        # reproduce.py --paper's study: 5 seeds, lstm

Runs the profile's pirate study (:func:`dpp.game.experiment.run_pirate_experiment`, resumable: a
finished study is read back, a torn one resumes) with ``calibrate=True``: every rule of
:data:`dpp.game.pirate.PIRATE_RULES` on the same trials, each with the omniscient and blind reference
pirates and the pirates told the true goal after a share φ of the walk.  Then applies the criterion
of ``results/pirates/CRITERION.md`` (:mod:`dpp.game.pirate_calibration`).

``DIR/`` (``--out``; default ``out/pirate-study-<profile>``):

* ``pirates/``: the studies (``<method>-seed<S>.json``, ``pirates.json``), the records, the observers;
* ``calibration.md`` / ``calibration.json``: the calibration table (every rule × method: observer-guided,
  omniscient and blind capture with 95 % Wilson intervals, the told pirates, φ½), the criterion's
  verdict per rule and the chosen rule, the capture table of ``--rule`` per checkpoint, and what its
  capture tracks (correlation with the step of the last deceptive point, per method);
* ``figures/pirate_capture.png`` (``--rule``, with the reference pirates) and
  ``figures/pirate_calibration.png`` (the told curves of every rule).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path


from dpp.errors import DPPError

__all__ = ["run", "read_studies", "redraw", "main"]


def _capture_rows(pooled: dict) -> list[str]:
    ns = sorted({n for by in pooled.values() for n in by})
    rows = ["| method | " + " | ".join(f"after {n}: observer / omniscient / blind" for n in ns) + " |",
            "|---|" + "---|" * len(ns)]
    for m, by in pooled.items():
        cells = []
        for n in ns:
            o, a, b = by[n]["observer"], by[n]["omniscient"], by[n]["blind"]
            cells.append(f"{o[0]:.2f} [{o[1]:.2f}, {o[2]:.2f}] / {a[0]:.2f} / {b[0]:.2f}")
        rows.append(f"| {m} | " + " | ".join(cells) + " |")
    return rows


def run(profile, out: Path, methods, rule: str, workers: int | None = None, quiet: bool = False,
        cache_dir=None) -> dict:
    """Run (or resume) the calibrated pirate study of ``profile`` into ``out``; write its tables and figures.

    Returns
    -------
    dict
        ``calibration.json``'s content: ``rows``, ``choice``, ``correlation``, ``capture`` and the settings.
    """
    from dpp.game import figures as F
    from dpp.game.experiment import ExperimentConfig, run_pirate_experiment
    from dpp.game.pirate_calibration import (calibration_rows, capture_for_figure, choose_rule, format_calibration,
                                             format_ldp_correlation, ldp_correlation, pooled_capture)
    from dpp.builtin_problems import builtin_problem
    from dpp.game.reproduce import _Stage, _available

    t0 = time.perf_counter()
    notes: list[str] = []
    methods = _available(methods, notes)
    config = ExperimentConfig(observer=profile.observer)
    stage = _Stage(f"pirates on {profile.pirate_problem}", len(methods) * profile.pirate_seeds, quiet)
    try:
        pirates = run_pirate_experiment(profile.pirate_problem, methods, profile.pirate_seeds,
                                        profile.pirate_interactions, profile.pirate_trials, out / "pirates",
                                        config=config, rule=rule, workers=workers,
                                        cache_dir=Path(cache_dir) if cache_dir else out / "pirates",
                                        log=stage.log, calibrate=True)
    finally:
        stage.close()
    notes += [f"study {f['run']} failed: {f['error']}" for f in pirates["failed"]]
    problem = builtin_problem(profile.pirate_problem)
    rows = calibration_rows(pirates)
    choice = choose_rule(rows, problem.n_goals)
    corr = ldp_correlation(pirates, rule)
    pooled = pooled_capture(pirates, rule)
    trials = profile.pirate_trials * profile.pirate_seeds
    seeds = f"seeds 0-{profile.pirate_seeds - 1}" if profile.pirate_seeds > 1 else "seed 0"
    figs = out / "figures"
    figs.mkdir(exist_ok=True)
    capture, refs, words = capture_for_figure(pirates, rule)
    F.plot_pirate_capture(capture, figs / "pirate_capture.png", trials, title=profile.pirate_problem,
                          note=f"rule {rule}, 1 pirate; observer {profile.observer}; {seeds}",
                          references=refs, interval=words)
    F.plot_pirate_calibration(rows, figs / "pirate_calibration.png",
                              title=f"{profile.pirate_problem}: capture of a pirate told G* after a share φ of the "
                                    f"walk, per rule ({trials} trials × {len(profile.pirate_interactions)} "
                                    f"checkpoints per method)")
    check = pirates.get("observer_checks") or {}
    text = [f"# Pirate rules on {profile.pirate_problem}: calibration ({profile.name} profile)", "",
            f"Made by `python -m dpp study pirate_study --{profile.name}`: methods {', '.join(methods)}; observer "
            f"{profile.observer} ({seeds}; rational-observer check: "
            f"{check.get('failed', '?')} of {check.get('observers', '?')} failed); "
            f"{profile.pirate_trials} trials per seed after {', '.join(map(str, profile.pirate_interactions))} "
            "interactions. Every rule ran on the same trials (the same walks and beliefs). Figures pooled over "
            "the seeds and checkpoints; 95 % Wilson intervals in brackets. Criterion: `results/pirates/CRITERION.md`.",
            "", "## Calibration (every rule × method) and the criterion", "",
            format_calibration(rows, choice), f"## Capture under `{rule}` per checkpoint "
            f"({trials} trials each: observer-guided [95 % Wilson] / omniscient / blind)", ""]
    text += _capture_rows(pooled) + ["", f"## What the capture under `{rule}` tracks", "",
                                     "Point-biserial correlation over the trials (all seeds and checkpoints) of being "
                                     "captured with the step of the last deceptive point (LDP) of the observer's "
                                     "beliefs along the walk, with the steps after it and with the walk's moves; "
                                     "95 % bootstrap intervals over the trials.", ""]
    text += [format_ldp_correlation(corr)]
    if notes:
        text += ["", "Notes:", ""] + [f"* {n}" for n in notes]
    (out / "calibration.md").write_text("\n".join(text).rstrip() + "\n")
    info = {"profile": profile.name, "problem": profile.pirate_problem, "methods": methods, "rule": rule,
            "seeds": profile.pirate_seeds, "interactions": list(profile.pirate_interactions),
            "trials": profile.pirate_trials, "observer": profile.observer, "rows": rows, "choice": choice,
            "correlation": corr, "capture": {m: {str(n): v for n, v in by.items()} for m, by in pooled.items()},
            "notes": notes, "wall_s": time.perf_counter() - t0}
    (out / "calibration.json").write_text(json.dumps(info, indent=1, default=str) + "\n")
    return info


def read_studies(sources) -> dict:
    """One ``pirates.json`` content from finished studies: folders (their ``pirates.json`` and every
    ``<method>-seed<S>.json``), ``.json`` files or ``.tar.xz`` archives of them (``results/paper/pirates.tar.xz``,
    ``results/pirates/demp-next/studies.tar.xz``); studies after the first ``pirates.json`` are added to it
    (:func:`dpp.game.pirate_calibration.merge_pirate_studies`: they must share its problem, checkpoints,
    trials and rule).  Nothing is run.

    Raises
    ------
    DPPError
        No ``pirates.json`` among the sources, or a source that is none of the above.
    """
    import tarfile

    from dpp.game.pirate_calibration import merge_pirate_studies

    docs: list[tuple[str, dict]] = []
    for src in map(Path, sources):
        if src.is_dir():
            docs += [(f.name, json.loads(f.read_text())) for f in sorted(src.glob("*.json"))]
        elif src.name.endswith(".tar.xz") and src.is_file():
            with tarfile.open(src, "r:xz") as tar:
                for mem in sorted((m for m in tar.getmembers() if m.isfile() and m.name.endswith(".json")),
                                  key=lambda m: m.name):
                    docs.append((Path(mem.name).name, json.loads(tar.extractfile(mem).read())))
        elif src.suffix == ".json" and src.is_file():
            docs.append((src.name, json.loads(src.read_text())))
        else:
            raise DPPError(f"{src}: not a folder, .json or .tar.xz of pirate studies")
    bases = [d for name, d in docs if name == "pirates.json"]
    if not bases:
        raise DPPError("no pirates.json among the sources: give the folder or archive of a pirate study "
                       "(python -m dpp study pirate_study --out DIR writes DIR/pirates/pirates.json)")
    base = bases[0]
    extra = [d for name, d in docs if name != "pirates.json" and "identity" in d
             and str(d["identity"]["seed"]) not in base["results"].get(d["identity"]["method"], {})]
    return merge_pirate_studies(base, extra)


def redraw(sources, out: Path, focus: str, rule: str | None = None) -> dict:
    """``OUT/pirate_capture.png`` and ``OUT/capture-by-seed.md`` / ``.json`` from finished studies
    (:func:`read_studies`): every method's capture per checkpoint with the 95 % Student-t interval over
    the seeds, and ``focus`` minus every other method paired by seed (the same observer and trial
    streams per seed).  Nothing is run."""
    from dpp.game import figures as F
    from dpp.game.pirate_calibration import capture_for_figure, paired_seed_difference, seed_capture
    from dpp.studies.learning_claims import LABELS

    pirates = read_studies(sources)
    if focus not in pirates["results"]:
        raise DPPError(f"--focus {focus!r} has no studies here; they hold {', '.join(pirates['results'])}")
    rule = rule or pirates["rule"]
    labels = {m: LABELS.get(m, m) for m in pirates["results"]}
    seeds = max(len(by) for by in pirates["results"].values())
    capture, refs, words = capture_for_figure(pirates, rule)
    out.mkdir(parents=True, exist_ok=True)
    F.plot_pirate_capture(capture, out / "pirate_capture.png", pirates["trials"] * seeds, title=pirates["problem"],
                          labels=labels, references=refs, interval=words,
                          note=f"rule {rule}, {pirates['pirates']} pirate(s); observer {pirates['config']['observer']}; "
                               f"seeds {', '.join(sorted({s for by in pirates['results'].values() for s in by}, key=int))}")
    by_seed = seed_capture(pirates, rule)
    diffs = {o: paired_seed_difference(pirates, focus, o, rule) for o in pirates["results"] if o != focus}
    ns = list(pirates["interactions"])
    lines = [f"# Pirate capture on {pirates['problem']} with the seeds as the units", "",
             f"Made by `python -m dpp study pirate_study --from-studies ...` (rule `{rule}`, {pirates['trials']} "
             f"trials per seed and checkpoint). Each seed's study is one learned agent against one observer, so "
             "the seed is the unit: a method's capture is the mean over its seeds with the 95 % Student-t "
             "interval over them (the Wilson intervals over the pooled trials, in `calibration.md`, treat the "
             "trials of one agent as independent and are narrower).", "",
             "| method | seeds | " + " | ".join(f"after {n}" for n in ns) + " | per seed after " + str(ns[-1]) + " |",
             "|---|---|" + "---|" * (len(ns) + 1)]
    for m, by in by_seed.items():
        per = [pirates["results"][m][s]["results"][str(ns[-1])] if rule == pirates["rule"] else None
               for s in sorted(pirates["results"][m], key=int)]
        per_txt = ", ".join(f"{r['captured'] / r['trials']:.2f}" for r in per if r) or "–"
        lines.append(f"| {labels[m]} | {len(pirates['results'][m])} | "
                     + " | ".join(f"{v[0]:.3f} [{v[1]:.3f}, {v[2]:.3f}]" for v in by.values()) + f" | {per_txt} |")
    lines += ["", f"## {labels[focus]} minus every other method, paired by seed (95 % Student-t over the seeds)", "",
              "| other method | " + " | ".join(f"after {n}" for n in ns) + " |", "|---|" + "---|" * len(ns)]
    for o, d in diffs.items():
        lines.append(f"| {labels[o]} | " + " | ".join(f"{v[0]:+.3f} [{v[1]:+.3f}, {v[2]:+.3f}] ({v[3]})"
                                                       for v in d.values()) + " |")
    (out / "capture-by-seed.md").write_text("\n".join(lines) + "\n")
    info = {"problem": pirates["problem"], "rule": rule, "trials": pirates["trials"], "interactions": ns,
            "focus": focus, "capture": {m: {str(n): v for n, v in by.items()} for m, by in by_seed.items()},
            "paired": {o: {str(n): v for n, v in d.items()} for o, d in diffs.items()}}
    (out / "capture-by-seed.json").write_text(json.dumps(info, indent=1) + "\n")
    return info


def main(argv=None) -> int:
    from dpp.game.pirate import DEFAULT_PIRATE_RULE, PIRATE_RULES
    from dpp.game.profiles import PAPER, QUICK

    parser = argparse.ArgumentParser(prog="python -m dpp study pirate_study", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--quick", action="store_true", help="1 seed, lstm-quick, 10/30/60 interactions (the default)")
    mode.add_argument("--paper", action="store_true", help="reproduce.py --paper's study: 5 seeds, lstm, 50/200/400")
    parser.add_argument("--out", metavar="DIR", help="output folder (created; its parent must exist)")
    parser.add_argument("--methods", metavar="M,M", help="methods (default: the profile's; unknown ones left out)")
    parser.add_argument("--rule", default=DEFAULT_PIRATE_RULE,
                        help=f"the rule of the capture table and figure (default {DEFAULT_PIRATE_RULE}; every rule is "
                             "calibrated anyway)")
    parser.add_argument("--seeds", type=int, metavar="N", help="seeds 0 .. N-1 (default: the profile's)")
    parser.add_argument("--interactions", metavar="N,N", help="checkpoints (default: the profile's; 0: before any)")
    parser.add_argument("--trials", type=int, metavar="T", help="trials per checkpoint and seed (default: the profile's)")
    parser.add_argument("--cache-dir", metavar="DIR", help="where the pretrained observers live (default DIR/pirates)")
    parser.add_argument("--workers", type=int, metavar="W", help="local worker processes (default: the cores; 0: inline)")
    parser.add_argument("--quiet", action="store_true", help="no progress bars on stderr")
    parser.add_argument("--from-studies", nargs="+", metavar="SRC",
                        help="run nothing: redraw OUT/pirate_capture.png (intervals over the seeds) and write "
                             "OUT/capture-by-seed.md from finished studies (folders, .json files or .tar.xz "
                             "archives; the first pirates.json is the base, other per-seed studies join it)")
    parser.add_argument("--focus", default="demp:profile=adaptive:meta_query=next",
                        help="with --from-studies: the method paired by seed against every other "
                             "(default demp:profile=adaptive:meta_query=next)")
    args = parser.parse_args(argv)
    if args.from_studies:
        if not args.out:
            parser.error("--from-studies needs --out DIR")
        try:
            info = redraw(args.from_studies, Path(args.out), args.focus,
                          None if args.rule == DEFAULT_PIRATE_RULE else args.rule)
        except DPPError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        print(f"{Path(args.out) / 'capture-by-seed.md'}: {len(info['capture'])} methods")
        return 0
    from dataclasses import replace

    profile = PAPER if args.paper else QUICK
    try:
        from dpp.cli.common import output_dir

        if args.rule not in PIRATE_RULES:
            raise DPPError(f"unknown --rule {args.rule!r}; choose one of {', '.join(PIRATE_RULES)}")
        if args.seeds is not None:
            if args.seeds < 1:
                raise DPPError(f"--seeds must be at least 1, got {args.seeds}")
            profile = replace(profile, pirate_seeds=args.seeds)
        if args.interactions is not None:
            from dpp.cli.rdpp import parse_interactions  # the rule of `python -m dpp rdpp --interactions`

            profile = replace(profile, pirate_interactions=tuple(parse_interactions(args.interactions)))
        if args.trials is not None:
            if args.trials < 1:
                raise DPPError(f"--trials must be at least 1, got {args.trials}")
            profile = replace(profile, pirate_trials=args.trials)
        methods = (tuple(m.strip() for m in args.methods.split(",") if m.strip()) if args.methods
                   else profile.methods)
        if args.out is None:
            output_dir("out", "--out")
        out = output_dir(args.out or f"out/pirate-study-{profile.name}", "--out")
        import torch

        torch.set_num_threads(1)
        info = run(profile, out, methods, args.rule, args.workers, args.quiet, args.cache_dir)
    except DPPError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"{out / 'calibration.md'}: {info['choice']['reason']} ({info['wall_s']:.0f} s)")
    for n in info["notes"]:
        print(f"note: {n}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
