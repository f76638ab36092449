"""Every figure of the paper's experiments, in one command.

    python examples/reproduce.py --quick                 # all figures in minutes (small observer, few runs)
    python examples/reproduce.py --paper --workers 16    # the full grid (hours of CPU)
    python examples/reproduce.py --paper --scheduler tcp://10.0.0.1:8786 --out /shared/repro

The experiments, the figures and the tables are :func:`dpp.game.reproduce.reproduce` of a profile
(:mod:`dpp.game.profiles`: ``--quick``, the default, or ``--paper``); this script is their command line.
Output folder ``--out DIR`` (created, its parent must exist; default ``out/reproduce-quick`` or
``out/reproduce-paper``, ``out/`` made too): ``experiments/<suite>/``, ``experiments/ablation-M/``,
``pirates/``, ``tables.md`` and ``figures/`` (see :mod:`dpp.game.reproduce`).  The other options override
single settings of either profile (e.g. a tiny dry run of the paper grid:
``--paper --episodes 4 --seeds 1 --max-problems 1``).
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

from dpp.errors import DPPError
from dpp.game.profiles import PAPER, QUICK, ReproductionProfile
from dpp.game.reproduce import reproduce

__all__ = ["Profile", "QUICK", "PAPER", "reproduce", "main"]

#: The older name of :class:`dpp.game.profiles.ReproductionProfile`.
Profile = ReproductionProfile


def _ints(text: str, what: str) -> tuple[int, ...]:
    try:
        vals = tuple(int(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise DPPError(f"{what} {text!r} must be integers separated by commas") from None
    if any(v < 0 for v in vals):
        raise DPPError(f"{what} {text!r} must be non-negative")
    return vals


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--quick", action="store_true", help="all figures in minutes (the default)")
    mode.add_argument("--paper", action="store_true", help="the full grid: 400 episodes, 20 seeds, both suites")
    parser.add_argument("--out", metavar="DIR", help="output folder (created; its parent must exist; default "
                                                     "out/reproduce-quick or out/reproduce-paper)")
    ex = parser.add_mutually_exclusive_group()
    ex.add_argument("--workers", type=int, metavar="W", help="local worker processes (default: the cores; 0: this process)")
    ex.add_argument("--scheduler", metavar="ADDRESS", help="a Dask scheduler (tcp://host:8786) instead of local workers")
    o = parser.add_argument_group("overrides of single settings of --quick / --paper")
    o.add_argument("--episodes", type=int, metavar="K")
    o.add_argument("--seeds", type=int, metavar="N")
    o.add_argument("--max-problems", type=int, metavar="P", help="keep the first P problems of each suite")
    o.add_argument("--suites", metavar="S,S", help="suites (default drl-49 for --quick, drl-49,drl-100 for --paper)")
    o.add_argument("--methods", metavar="M,M", help="methods (default honest,am,deam,frozen,naive,demp; "
                                                    "the learned ones with settings in the name, e.g. naive:profile=adaptive)")
    o.add_argument("--learners", choices=("paper", "adaptive"),
                   help="the learned agents: 'paper' (the paper's literal rates: frozen, naive, demp; the default) or "
                        "'adaptive' (the learners that learn: frozen, naive:profile=adaptive, "
                        "demp:profile=adaptive:meta_query=next and its beta=0 control); with the baselines "
                        "honest, am, deam; not with --methods")
    o.add_argument("--observer", help="lstm, lstm-quick or a cost-based observer (am, deam, ms-...)")
    o.add_argument("--ablation-m", metavar="M,M", help="values of DeMP's M (default 1,2,4,8; empty: no ablation)")
    o.add_argument("--pirate-interactions", metavar="N,N", help="pirate checkpoints (empty: no pirate study)")
    o.add_argument("--pirate-trials", type=int, metavar="T", help="pirate trials per method and seed")
    o.add_argument("--pirate-seeds", type=int, metavar="N", help="seeds of the pirate study (0 .. N-1)")
    o.add_argument("--window", type=int, metavar="W", help="episodes per heatmap window")
    o.add_argument("--learner-settings", metavar="KEY=VALUE:...",
                   help="settings appended to every learned method (smoke runs, e.g. hidden=8:bc_steps=2)")
    parser.add_argument("--extend", action="store_true",
                        help="grow the experiment folders of an earlier run of other settings (more seeds, episodes, "
                             "methods) on purpose; without it such a run is refused, naming the difference")
    parser.add_argument("--quiet", "--no-progress", dest="quiet", action="store_true", help="no progress bars on stderr")
    args = parser.parse_args(argv)
    profile = PAPER if args.paper else QUICK
    try:
        from dpp.cli.common import output_dir

        changes = {}
        if args.episodes is not None:
            changes["episodes"] = args.episodes
        if args.seeds is not None:
            changes["seeds"] = args.seeds
        if args.max_problems is not None:
            if args.max_problems < 1:
                raise DPPError(f"--max-problems must be at least 1, got {args.max_problems}")
            changes["max_problems"] = args.max_problems
        if args.suites:
            changes["suites"] = tuple(s.strip() for s in args.suites.split(",") if s.strip())
            changes["problems"] = {s: v for s, v in profile.problems.items() if s in changes["suites"]}
        if args.methods and args.learners:
            raise DPPError("--learners names a set of methods; give either it or --methods, not both")
        if args.methods:
            changes["methods"] = tuple(m.strip() for m in args.methods.split(",") if m.strip())
        if args.learners:
            from dpp.game.profiles import methods_with_learners

            changes["methods"] = methods_with_learners(args.learners)
        if args.observer:
            changes["observer"] = args.observer
        if args.ablation_m is not None:
            changes["ablation_m"] = _ints(args.ablation_m, "--ablation-m")
        if args.pirate_interactions is not None:
            changes["pirate_interactions"] = _ints(args.pirate_interactions, "--pirate-interactions")
        if args.pirate_trials is not None:
            changes["pirate_trials"] = args.pirate_trials
        if args.pirate_seeds is not None:
            if args.pirate_seeds < 1:
                raise DPPError(f"--pirate-seeds must be at least 1, got {args.pirate_seeds}")
            changes["pirate_seeds"] = args.pirate_seeds
        if args.window is not None:
            changes["window"] = args.window
        if args.learner_settings:
            from dpp.game.registry import method_settings, parse_method

            settings = args.learner_settings.strip(":")
            if {"M", "meta_episodes"} & set(parse_method(f"demp:{settings}")[1]):
                raise DPPError("--learner-settings may not set M (meta_episodes): the ablation varies it")
            method_settings(f"demp:{settings}")  # bad keys or values: one line, exit 2
            changes["learner_settings"] = settings
        profile = replace(profile, **changes)
        if not profile.suites:
            raise DPPError("--suites lists no suite")
        if args.out is None:  # the default lies under the examples' output root, out/: made too
            output_dir("out", "--out")
        out = output_dir(args.out or f"out/reproduce-{profile.name}", "--out")
        import torch

        torch.set_num_threads(1)
        info = reproduce(profile, out, args.workers, args.scheduler, args.quiet, args.extend)
    except DPPError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        print(f"\n{exc or 'interrupted'}; rerun the same command to resume", file=sys.stderr)
        return 130
    for c in info["figures"]:
        print(f"{out / 'figures' / c['file']}: {c['figure']}")
    for n in info["notes"]:
        print(f"note: {n}")
    print(f"{len(info['figures'])} figures in {out / 'figures'} (captions in README.md) in {info['wall_s']:.0f} s; "
          f"load average {info['load_average_start'][0]:.1f} -> {info['load_average_end'][0]:.1f} on {info['cpus']} CPUs")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
