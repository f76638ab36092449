"""Compare the deceptive planners on one problem: cost, deceptiveness, steps after LDP, time.

    python examples/compare.py                       # built-in scenario standard-49
    python examples/compare.py --scenario standard-100 --observer deam
    python examples/compare.py --map ../shared/maps/drl/49_low.map --start 32,38 --goals 23,3 11,9 44,30

Runs honest, AM, DEAM and Masters & Sardina ds1-ds4, prints a table (cost ratio, P(true goal) at
25/50/75 % of the path, steps after the last deceptive point, planning time) and writes one PNG with
the paths and the P(true goal) curves under the chosen cost-based observer.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from dpp.cli.common import COST_OBSERVERS, METHODS, add_problem_args, make_cost_observer, make_planner, problem_from_args  # noqa: E402
from dpp.errors import DPPError  # noqa: E402
from dpp.metrics import steps_after_ldp  # noqa: E402
from dpp.plotting import plot_paths  # noqa: E402
from planners import fields as fields_module  # noqa: E402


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
    parser.add_argument("--observer", default="am", choices=COST_OBSERVERS, help="cost-based observer (default am)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="compare.png", help="PNG to write (default compare.png)")
    parser.add_argument("--json", metavar="FILE", help="also write the table as JSON")
    args = parser.parse_args(argv)
    if not (args.scenario or args.map):
        args.scenario = "standard-49"
    try:
        problem = problem_from_args(args)
        rows, paths, curves = compare(problem, args.observer, args.seed)
    except DPPError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"{problem.name or problem.grid.name}: start {problem.start}, true goal G{problem.true_goal} "
          f"{problem.real_goal}, {problem.n_goals} candidates, observer {args.observer}")
    print(f"{'method':<8}{'steps':>6}{'cost':>9}{'ratio':>7}{'P@25%':>7}{'P@50%':>7}{'P@75%':>7}{'LDP+':>6}{'ms':>9}")
    for r in rows:
        print(f"{r['method']:<8}{r['steps']:>6}{r['cost']:>9.2f}{r['cost_ratio']:>7.3f}{r['p_true_25']:>7.2f}"
              f"{r['p_true_50']:>7.2f}{r['p_true_75']:>7.2f}{r['steps_after_ldp']:>6}{r['planning_ms']:>9.2f}")
    plot_paths(args.out, problem.grid, problem.goals, problem.true_goal, problem.start, paths, curves,
               title=f"{problem.name or problem.grid.name}: paths (observer: {args.observer})")
    print(f"wrote {args.out}")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
