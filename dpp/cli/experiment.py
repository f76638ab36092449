"""``python -m dpp experiment``: a suite × methods × seeds grid of RDPP runs, resumable, and its summary."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from dpp.game.experiment import ExperimentConfig, ExperimentSpec, run_experiment
from dpp.game.observers import COST_OBSERVERS, LEARNED_OBSERVERS, RDPP_REHEARSAL, cost_observer_settings, is_cost_observer
from dpp.game.registry import DEAM_RDPP_WARMUP, PAPER_METHODS, UnknownMethodError, agent_methods
from dpp.suites import GOALS_PREFIX, SUITES

from dpp.game.experiment.tables import format_initial_condition, format_method_table, format_tables, observer_check_text

from .common import (CLIError, add_quiet_arg, add_seeds_arg, cache_folder, check_episodes, check_free_space, output_dir,
                     parse_seeds, print_json, refuse_inapplicable)
from .rdpp import parse_prefix

__all__ = ["register", "format_tables", "format_method_table", "format_initial_condition", "observer_check_text"]

_EPILOG = f"""\
suites: {', '.join(SUITES)}, any problem name (standard-49, drl-13, drl-13/g2, ...), or {GOALS_PREFIX}NAME
(every candidate goal of suite or problem NAME as the true goal); 'python -m dpp maps' lists them.

examples:
  python -m dpp experiment --suite drl-49 --methods honest,am,deam --seeds 2 --episodes 50 --out out/exp49
  python -m dpp experiment --suite goals:drl-13 --methods honest,am --seeds 3 --episodes 400 --out out/g13 --workers 2
  python -m dpp experiment --suite drl-100 --methods honest,am --seeds 10 --episodes 400 --out out/exp100 \\
      --scheduler tcp://10.0.0.1:8786 --json

Each (method, problem, seed) is one run with its own JSON-lines file in OUT/runs/; rerunning the same
command skips finished runs and resumes torn ones (Ctrl-C stops cleanly: exit 130).  A folder holds one
experiment: another observer or settings are refused; another grid (episodes, methods, problems, seeds)
is refused too, naming the difference, unless --extend grows the folder's grid to the union of both.  OUT/summary.json, summary.csv, runs.csv and
initial_condition.csv hold the results.  Each (problem, seed) observer is checked against AM's cost-based
observer (the rational-observer check); a run behind an observer that fails it is run and flagged.

Methods may carry settings: demp:M=4 is DeMP with M = 4 episodes per meta-update (run files
demp_M=4-seedS.jsonl); keys are the fields of learners.LearnerConfig, M short for meta_episodes.

OUT/experiment.json is the experiment's spec (format dpp-experiment/1: 'config' the observer and protocol
settings, 'invocation' the grid); '--spec OUT/experiment.json' reruns or resumes it (OUT by default),
'--spec FILE.json --out DIR' runs a spec file written elsewhere (dpp.game.experiment.ExperimentSpec.save).
"""

#: The options that say what the experiment is (a --spec file says all of it) -> their argparse dest.
_SPEC_OPTIONS = {"--suite": "suite", "--methods": "methods", "--seeds": "seeds", "--episodes": "episodes",
                 "--problems": "problems", "--observer": "observer", "--prefix": "prefix", "--prefix-by": "prefix_by",
                 "--rehearsal": "rehearsal", "--update-lr": "update_lr", "--update-steps": "update_steps",
                 "--fixed-observer": "fixed_observer", "--step-cap": "step_cap", "--deam-warmup": "deam_warmup"}


def _observer_name(text: str) -> str:
    if text in LEARNED_OBSERVERS or is_cost_observer(text):
        return text
    if text.split(":")[0] in COST_OBSERVERS:  # a cost-based name with a bad setting: say which
        try:
            cost_observer_settings(text)
        except UnknownMethodError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
    raise argparse.ArgumentTypeError(f"invalid choice: {text!r} (choose from {', '.join(LEARNED_OBSERVERS + COST_OBSERVERS)}; "
                                     "a cost-based one may carry its rationality, e.g. ms-minimal:beta=1)")

def register(sub) -> None:
    p = sub.add_parser(
        "experiment",
        help="run a suite x methods x seeds grid of RDPP runs (resumable) and summarise it",
        description="Run every (method, problem, seed) of a suite as one RDPP run against a learned observer "
        "pretrained once per (problem, seed), on a local process pool or a Dask cluster; then write suite-level "
        "means with 95% bootstrap intervals over problems x seeds, per method.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--spec", metavar="FILE.json",
                   help="the whole experiment from a spec file, e.g. an experiment folder's OUT/experiment.json "
                        "(rerun or resume it; --out defaults to that folder); it says what the experiment is, so "
                        "leave out the grid (--suite ... --problems), the observer and the protocol options")
    p.add_argument("--suite", help="suite name (see below); required without --spec")
    p.add_argument("--methods", metavar="M,M,...",
                   help=f"comma-separated agents: {', '.join(agent_methods())} (the paper's: {', '.join(PAPER_METHODS)}); "
                        "the learned ones take settings in the name, e.g. demp:M=1,demp:M=4 (NAME:KEY=VALUE[:KEY=VALUE])")
    add_seeds_arg(p, extra=" per problem")
    p.add_argument("--episodes", type=int, metavar="K", help="episodes per run")
    p.add_argument("--out", metavar="DIR", help="output folder (created; its parent must exist); required "
                                                "without --spec")
    p.add_argument("--problems", metavar="P,P,...", help="run only these problems of the suite")
    ex = p.add_mutually_exclusive_group()
    ex.add_argument("--workers", type=int, metavar="W",
                    help="local worker processes (default: the number of cores; 0 = in this process)")
    ex.add_argument("--scheduler", metavar="ADDRESS", help="a Dask scheduler, e.g. tcp://host:8786, instead of local workers")
    p.add_argument("--observer", default=None, type=_observer_name, metavar="NAME",
                   help="the observer: a learned one pretrained per problem and seed, 'lstm' (default), 'gru', "
                        "'transformer', 'memory' or 'bayes' (each also as NAME-quick: small, for smoke runs; docs/observers.md), "
                        f"or a static cost-based one: {', '.join(COST_OBSERVERS)}, optionally with its "
                        "rationality, e.g. ms-minimal:beta=1 (deam takes T)")
    p.add_argument("--prefix", default=None, metavar="LO,HI", help="range of the observed prefix fraction α (default 0.4,0.6)")
    p.add_argument("--prefix-by", choices=("steps", "length"), default=None,
                   help="the observed prefix: floor(α T) steps (default, the paper's) or the steps within arc length "
                        "α L (as rdpp --prefix-by; for continuous problems)")
    p.add_argument("--rehearsal", type=float, metavar="R",
                   help=f"pretraining paths rehearsed per online update (default {RDPP_REHEARSAL:g}; 0 = the paper's literal protocol)")
    p.add_argument("--update-lr", type=float, help="online learning rate of the learned observer")
    p.add_argument("--update-steps", type=int, help="gradient steps per online update of the learned observer")
    p.add_argument("--fixed-observer", action="store_true",
                   help="hold the learned observer fixed: pretrained and checked as usual, never fine-tuned online "
                        "(a fixed observer that is not cost-based, for testing whether a learner learns)")
    p.add_argument("--step-cap", type=float, default=None, metavar="F",
                   help="cut an episode after F x the optimal cost in moves (default 8)")
    p.add_argument("--deam-warmup", type=int, default=None, metavar="N",
                   help=f"method deam: its schedules start as after N reference training episodes (default {DEAM_RDPP_WARMUP})")
    p.add_argument("--cache-dir", metavar="DIR",
                   help="pretrained-observer cache of a learned observer (default: OUT itself, i.e. OUT/observers/, so "
                        "that the folder carries its observers, e.g. to a cluster's shared file system; 'rdpp' uses "
                        "one cache for all its runs instead, $DPP_CACHE_DIR or ~/.cache/dpp)")
    p.add_argument("--observers-from", metavar="DIR|BUNDLE",
                   help="use the pretrained observers in DIR (DIR/observers/<key>.pt or DIR/<key>.pt, e.g. another "
                        "experiment folder) or in a bundle (.tar.xz of 'python -m dpp observer bundle') instead of "
                        "pretraining: the runs face those very weights (their headers' observer_weights_sha256); a "
                        "missing one, or one whose weights are not those its manifest or runs recorded, is refused "
                        "before any run")
    p.add_argument("--extend", action="store_true",
                   help="OUT holds an experiment of another grid (episodes, methods, problems, seeds): grow it on "
                        "purpose to the union of both at the larger episode count, run all of it and summarise all "
                        "of it (without --extend such a run is refused, naming the difference)")
    add_quiet_arg(p, "no progress bar or progress lines on stderr")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object: runs, runs_skipped, runs_failed, executor, summary, out, wall_s")
    p.set_defaults(func=_cmd_experiment, resumable=True)


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _spec_from_args(args) -> ExperimentSpec:
    """The experiment the options (or ``--spec``) describe, parsed and validated once."""
    if args.workers is not None and args.workers < 0:
        raise CLIError(f"--workers must be >= 0, got {args.workers}")
    if args.spec is not None:
        given = [opt for opt, dest in _SPEC_OPTIONS.items() if getattr(args, dest) not in (None, False)]
        if given:
            raise CLIError(f"--spec {args.spec} says the whole experiment; drop {', '.join(given)} (or --spec)")
        return ExperimentSpec.load(args.spec)
    missing = [opt for opt in ("--suite", "--methods", "--seeds", "--episodes") if getattr(args, opt[2:]) is None]
    if missing:
        raise CLIError(f"{', '.join(missing)} {'is' if len(missing) == 1 else 'are'} required (or --spec FILE.json, "
                       f"e.g. an experiment folder's experiment.json)")
    check_episodes(args.episodes)
    seeds = parse_seeds(args.seeds)
    config = ExperimentConfig(observer=args.observer or "lstm", prefix_range=parse_prefix(args.prefix or "0.4,0.6"),
                              prefix_by=args.prefix_by or "steps", step_cap_factor=8.0 if args.step_cap is None else args.step_cap,
                              rehearsal=args.rehearsal, update_lr=args.update_lr, update_steps=args.update_steps,
                              fixed_observer=args.fixed_observer,
                              deam_warmup=DEAM_RDPP_WARMUP if args.deam_warmup is None else args.deam_warmup)
    problems = args.problems.split(",") if args.problems else None
    # bad suite/method/problem: exit 2 before any folder is made
    return ExperimentSpec(args.suite, args.methods.split(","), seeds, args.episodes, problems, config)


def _out_of(args) -> str:
    """``--out``, or with ``--spec DIR/experiment.json`` (or ``--spec DIR``) that folder."""
    if args.out is not None:
        return args.out
    if args.spec is not None:
        spec = Path(args.spec)
        if spec.is_dir() or spec.name == "experiment.json":
            return str(spec if spec.is_dir() else spec.parent)
        raise CLIError(f"--spec {args.spec} is not an experiment folder's experiment.json; give --out DIR")
    raise CLIError("--out is required")


def _cmd_experiment(args) -> int:
    spec = _spec_from_args(args)
    config = spec.config
    refuse_inapplicable({"--deam-warmup": args.deam_warmup is not None, "--cache-dir": args.cache_dir is not None,
                         "--observers-from": args.observers_from is not None},
                        {"--deam-warmup": (any(m.name == "deam" for m in spec.methods), "method deam"),
                         "--cache-dir": (config.learned, "a learned observer (--observer lstm, gru, transformer, memory, bayes, ...-quick)"),
                         "--observers-from": (config.learned, "a learned observer (--observer lstm, gru, transformer, memory, bayes, ...-quick)")},
                        f"--methods {','.join(spec.method_names)}, --observer {config.observer}")
    out = output_dir(_out_of(args), "--out")
    check_free_space(out, spec.episodes * len(spec.runs))
    cache_dir = cache_folder(args.cache_dir) if args.cache_dir is not None else None
    result = run_experiment(spec, out, workers=args.workers, scheduler=args.scheduler, cache_dir=cache_dir,
                            log=None if args.quiet else _log, extend=args.extend, progress=not args.quiet,
                            observers_from=args.observers_from)
    if args.json:
        print_json(result.to_dict())
        if result.summary.get("observer_checks", {}).get("failed"):
            print(observer_check_text(result.summary), file=sys.stderr)
    else:
        print(format_tables(result.summary))
        print(f"\n{result.runs} run(s) done, {result.runs_skipped} skipped (finished before), "
              f"{len(result.runs_failed)} failed; {result.executor}; {result.wall_s:.1f} s; results in {out}")
    for f in result.runs_failed:
        print(f"error: run {f['run']} failed: {f['error']}", file=sys.stderr)
    return 1 if result.runs_failed else 0
