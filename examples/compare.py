"""Compare the deceptive planners on one problem: cost, deceptiveness, steps after LDP, time.

    python examples/compare.py                       # built-in problem standard-49 (seconds): out/compare.png
    python examples/compare.py --problem standard-100 --observer deam
    python examples/compare.py --map dpp/data/drl/49_low.map --start 32,38 --goals 23,3 11,9 44,30
    python examples/compare.py --json --out results  # results/compare.png and results/compare.json
    python examples/compare.py --repeated            # + the repeated comparison (RDPP, a few minutes): out/repeated/
    python examples/compare.py --paper --workers 2   # + the paper's 400 episodes x 5 seeds

Single shot: runs honest, AM, DEAM and Masters & Sardina ds1-ds4, prints a table (cost ratio,
P(true goal) at 25/50/75 % of the path, steps after the last deceptive point, planning time) and
writes one PNG with the paths and the P(true goal) curves under the chosen cost-based observer.

Repeated (``--repeated`` / ``--paper``): honest, AM, DEAM, ds4, the frozen control, the naive adapter and DeMP for K episodes of the RDPP protocol
against the learned LSTM observer, which is fine-tuned after every episode; writes the paper's
Figure 5 panels as PNGs (``--learned-observer`` picks that observer, while ``--observer`` stays the
single shot's cost-based one; see ``examples/rdpp_compare.py``, whose options ``--episodes``, ``--seeds``,
``--workers``, ``--methods``, ``--rehearsal``, ``--replace``, ... are passed through).

Everything goes under one folder, ``--out DIR`` (default ``out``; created if missing, its parent must
exist): ``DIR/compare.png``, ``DIR/compare.json`` (``--json``; ``--json FILE`` writes the table to FILE
instead) and, with ``--repeated``, ``DIR/repeated/`` (records, observers, figures; a passed-through
``--out-dir`` picks another folder).  The older form ``--out FILE.png`` still names the figure itself
(its folder must exist; the other outputs go next to it).  A second ``--repeated`` run with other
settings into the same folder is refused, naming the difference, unless ``--replace`` is passed.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from dpp.cli.common import COST_OBSERVERS, METHODS, add_problem_args, is_cost_observer, make_cost_observer, make_planner, problem_from_args
from dpp.cli.common import output_dir, output_file, text_table
from dpp.errors import DPPError
from dpp.metrics import steps_after_ldp
from dpp.plotting import plot_paths
from planners import fields as fields_module


def compare(problem, observer: str = "am", seed: int = 0, methods=METHODS) -> tuple[list[dict], dict, dict]:
    """Plan with every method; returns (rows, paths, p_true curves)."""
    rows, paths, curves = [], {}, {}
    for method in methods:
        planner = make_planner(method)
        planner.plan(problem, np.random.default_rng(seed))  # JIT warm-up, so the timing is the planner's
        fields_module._FIELD_CACHE.clear()  # each planner pays for its own cost fields
        t0 = time.perf_counter()
        traj = planner.plan(problem, np.random.default_rng(seed))
        elapsed = time.perf_counter() - t0
        post = make_cost_observer(observer, problem).posterior(traj)
        p_true = post[:, problem.true_goal]
        optimal = fields_module.problem_fields(problem).optimal_cost(problem.start, problem.true_goal)
        at = {f: float(p_true[int(np.floor(f * len(traj)))]) for f in (0.25, 0.5, 0.75)}
        rows.append(
            {
                "method": method,
                "steps": len(traj),
                "cost": traj.cost(problem.diagonal_cost),
                "cost_ratio": traj.cost(problem.diagonal_cost) / optimal,
                "p_true_25": at[0.25],
                "p_true_50": at[0.5],
                "p_true_75": at[0.75],
                "steps_after_ldp": steps_after_ldp(post, problem.true_goal),
                "planning_ms": elapsed * 1e3,
            }
        )
        paths[method] = traj
        curves[method] = p_true
    return rows, paths, curves


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_problem_args(parser)
    parser.add_argument("--observer", default="am", metavar="NAME",
                        help=f"the single shot's cost-based observer: {', '.join(COST_OBSERVERS)} (default am; the "
                             "repeated comparison's learned observer is --learned-observer)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="out", metavar="DIR",
                        help="output folder: compare.png, compare.json (--json), repeated/ (--repeated); created if "
                        "missing, its parent must exist (default out; a FILE.png names the figure itself, the older form)")
    parser.add_argument("--json", nargs="?", const=True, default=None, metavar="FILE",
                        help="also write the table as JSON: DIR/compare.json, or FILE if given")
    parser.add_argument("--repeated", action="store_true",
                        help="also run the repeated comparison against the learned observer (a few minutes)")
    parser.add_argument("--paper", action="store_true", help="the repeated comparison at the paper's 400 episodes x 5 seeds")
    parser.add_argument("--learned-observer", default="lstm", metavar="SPEC",
                        help="observer of the repeated comparison: lstm (pretrained per seed), lstm-quick, or a file")
    args, passthrough = parser.parse_known_args(argv)
    repeated = args.repeated or args.paper
    if passthrough and not repeated:
        parser.error(f"unrecognized arguments: {' '.join(passthrough)} (options of the repeated comparison need --repeated)")
    if not is_cost_observer(args.observer):
        parser.error(f"--observer {args.observer!r}: the single shot scores paths with a cost-based observer "
                     f"({', '.join(COST_OBSERVERS)}); the learned observer of --repeated is --learned-observer")
    if not (args.problem or args.map):
        args.problem = "standard-49"
    try:
        out_dir, png, table = _output_paths(args)  # checked before the work
        problem = problem_from_args(args)
        rows, paths, curves = compare(problem, args.observer, args.seed)
    except DPPError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"{problem.name or problem.grid.name}: start {problem.start}, true goal G{problem.true_goal} "
          f"{problem.real_goal}, {problem.n_goals} candidates, observer {args.observer}")
    print("\n".join(text_table(
        ["method", "steps", "cost", "ratio", "P@25%", "P@50%", "P@75%", "LDP+", "ms"],
        [[r["method"], str(r["steps"]), f"{r['cost']:.2f}", f"{r['cost_ratio']:.3f}", f"{r['p_true_25']:.2f}",
          f"{r['p_true_50']:.2f}", f"{r['p_true_75']:.2f}", str(r["steps_after_ldp"]), f"{r['planning_ms']:.2f}"]
         for r in rows])))
    plot_paths(png, problem.grid, problem.goals, problem.true_goal, problem.start, paths, curves,
               title=f"{problem.name or problem.grid.name}: paths (observer: {args.observer})")
    print(f"wrote {png}")
    if table is not None:
        table.write_text(json.dumps(rows, indent=1))
        print(f"wrote {table}")
    if repeated:
        import rdpp_compare  # beside this script: Python puts the folder of the script it runs on sys.path

        print()
        extra = ["--observer", args.learned_observer] + (["--paper"] if args.paper else [])
        # DIR/repeated unless the passed-through options name another --out-dir (the last one wins)
        return rdpp_compare.main(_problem_argv(args) + ["--out", str(out_dir / "repeated")] + passthrough + extra)
    return 0


def _output_paths(args) -> tuple[Path, Path, Path | None]:
    """The output folder, the figure and the JSON table (None without ``--json``), by the CLI's one rule."""
    if args.out.lower().endswith(".png"):  # the older form: --out names the figure
        png = output_file(args.out, "--out")
        out_dir = png.parent
    else:
        out_dir = output_dir(args.out, "--out")
        png = out_dir / "compare.png"
    if args.json is None:
        table = None
    elif args.json is True:
        table = out_dir / "compare.json"
    else:
        table = output_file(args.json, "--json")
    return out_dir, png, table


def _problem_argv(args) -> list[str]:
    """The problem options again, for the repeated comparison."""
    out = ["--problem", args.problem] if args.problem else ["--map", args.map, "--start", args.start, "--goals", *args.goals]
    if args.true_goal is not None:
        out += ["--true-goal", str(args.true_goal)]
    if args.diagonal_cost is not None:
        out += ["--diagonal-cost", str(args.diagonal_cost)]
    return out


if __name__ == "__main__":
    raise SystemExit(main())
