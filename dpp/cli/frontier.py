"""``python -m dpp frontier``: the static deception–cost frontier of one problem (:mod:`dpp.game.frontier`)."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from dpp.game.frontier import (DEFAULT_BUDGETS, DEFAULT_PREFIX_RANGE, EXACT_ROUTE_SETS, MAX_EXACT_ROUTES,
                               plot_frontier, static_frontier)
from dpp.game.names import SETTINGS_SEPARATOR
from dpp.game.observers import COST_OBSERVERS, LEARNED_OBSERVERS, OBSERVER_NAMES, build_observer

from .common import (CLIError, add_problem_args, cache_folder, output_file, print_json, problem_from_args,
                     refuse_inapplicable, text_table)

__all__ = ["register", "parse_budgets"]


def register(sub) -> None:
    """Add the ``frontier`` command to the subparsers ``sub`` of :func:`dpp.cli.build_parser`."""
    p = sub.add_parser(
        "frontier", help="the least P(true goal) reachable at each cost budget, and every planner's point",
        description="The static deception-cost frontier against an observer that does not learn: at each cost "
        "budget (cost ratio = path cost / optimal cost), the least expected P(true goal | prefix) over the route "
        "library (alpha ~ U[0.4, 0.6] of the way), the route reaching it, and every static planner as a point "
        "(cost ratio, P(true goal)). The library is the problem's domain's (a grid's or a road graph's). --exact also "
        "searches every route within the largest budget (grid problems; small maps) and reports how far the "
        "library is from that optimum.",
        epilog="examples:\n  python -m dpp frontier --problem drl-13 --observer am --budgets 1.1,1.25,1.5,2.0 --json\n"
        "  python -m dpp frontier --problem drl-13 --observer ms-minimal:beta=1 --plot out/frontier.png\n"
        "  python -m dpp frontier --map my.map --start 0,5 --goals 6,0 0,0 --budgets 1.25,1.5 --exact\n"
        "  python -m dpp frontier --problem standard-49 --observer lstm-quick --fixed --budgets 1.25\n"
        "  python -m dpp frontier --problem road-oakland-1 --observer am --plot out/road-frontier.png",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    add_problem_args(p)
    p.add_argument("--observer", default="am", metavar="NAME",
                   help=f"the observer: {', '.join(OBSERVER_NAMES)} (a cost-based one with settings, e.g. "
                        "ms-minimal:beta=1), or a saved observer file; a learned one needs --fixed (default am)")
    p.add_argument("--fixed", action="store_true",
                   help="hold a learned observer fixed at its pretrained weights (a learning observer has no static "
                        "frontier)")
    p.add_argument("--budgets", default=",".join(f"{b:g}" for b in DEFAULT_BUDGETS), metavar="B,B,...",
                   help="cost-ratio budgets, each >= 1 (default %(default)s)")
    p.add_argument("--prefix-range", default=",".join(f"{v:g}" for v in DEFAULT_PREFIX_RANGE), metavar="LO,HI",
                   help="range of the prefix fraction alpha the observer sees (default %(default)s)")
    p.add_argument("--exact", action="store_true",
                   help="also search every route within the largest budget (grid problems): a dynamic programme against am, "
                        "deam and ms-minimal (the 49x49 maps), else an enumeration (small maps; refused past "
                        "--max-routes)")
    p.add_argument("--routes", default=None, choices=EXACT_ROUTE_SETS,
                   help="routes of --exact: every walk the game allows (the true optimum) or simple paths only "
                        "(default walks)")
    p.add_argument("--max-routes", type=int, default=None, metavar="N",
                   help=f"refuse an enumeration when more routes than this lie within the budget (default {MAX_EXACT_ROUTES})")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the planners' random tie-breaks and of a learned observer's pretraining (default 0)")
    p.add_argument("--cache-dir", default=None, help="the pretrained-observer cache (a learned observer)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--plot", metavar="FILE.png", help="draw P(true goal) against cost ratio")
    p.set_defaults(func=_cmd_frontier)


def parse_budgets(text: str, option: str = "--budgets") -> list[float]:
    """``"1.1,1.25"`` -> ``[1.1, 1.25]``, each a finite cost ratio >= 1.

    Raises
    ------
    CLIError
        Not a comma-separated list of numbers >= 1.
    """
    try:
        out = [float(t) for t in str(text).split(",") if t.strip()]
    except ValueError:
        out = []
    if not out or not all(math.isfinite(b) and b >= 1.0 for b in out):
        raise CLIError(f"{option} {text!r}: give comma-separated cost ratios >= 1 (path cost / optimal cost; 1 = "
                       f"honest only), e.g. 1.1,1.25,1.5,2.0")
    return out


def _prefix_range(text: str) -> tuple[float, float]:
    try:
        lo, hi = (float(t) for t in str(text).split(","))
    except ValueError:
        lo = hi = math.nan
    if not 0.0 <= lo <= hi <= 1.0:
        raise CLIError(f"--prefix-range {text!r}: give LO,HI with 0 <= LO <= HI <= 1, e.g. 0.4,0.6")
    return lo, hi


def _observer(args, problem):
    name = str(args.observer).strip()
    if name.split(SETTINGS_SEPARATOR)[0] in COST_OBSERVERS:
        if args.fixed:
            raise CLIError(f"--fixed holds a learned observer fixed; the cost-based observer {name!r} never learns: "
                           f"drop --fixed")
        return build_observer(name, problem).observer  # a bad setting is named there
    if name not in LEARNED_OBSERVERS and not Path(name).is_file():
        return build_observer(name, problem).observer  # raises: the message lists the observers
    if not args.fixed:
        what = "the learned observer" if name in LEARNED_OBSERVERS else "an observer file (a learned observer)"
        raise CLIError(f"--observer {name!r} is {what}: it learns from every episode, so it has no static frontier; "
                       f"give --fixed to hold it at its pretrained weights, or a cost-based observer (am, ms-simple, ...)")
    cache = None if args.cache_dir is None else cache_folder(args.cache_dir)
    return build_observer(name, problem, args.seed, fixed=True, cache_dir=cache).observer


def _print_text(d: dict) -> None:
    print(f"{d['problem']} against {d['observer']}: least P(true goal) over alpha ~ U[{d['prefix_range'][0]:g}, "
          f"{d['prefix_range'][1]:g}] at each cost budget (cost ratio = path cost / optimal cost {d['optimal_cost']:.3f})")
    head = ["budget", "library P(G*)", "cost ratio", "route", "routes"]
    rows = []
    for i, r in enumerate(d["route_library"]):
        row = [f"{r['budget']:g}", f"{r['p_true']:.4f}", f"{r['cost_ratio']:.3f}", r["name"], str(r["routes"])]
        if "exact" in d:
            e = d["exact"][i]
            row += [f"{e['p_true']:.4f}", f"{e['cost_ratio']:.3f}", f"{e['gap']:+.4f}", f"{e['routes']:.3g}"]
        rows.append(row)
    if "exact" in d:
        head += [f"exact P(G*) ({d['exact'][0]['route_set']})", "cost ratio", "gap", "walks"]
    print("\n".join(text_table(head, rows)))
    print("\nstatic planners (their own route):")
    rows = [[m, "-" if v["cost_ratio"] is None else f"{v['cost_ratio']:.3f}",
             "-" if v["p_true"] is None else f"{v['p_true']:.4f}",
             v.get("error") or ("truncated" if v.get("truncated") else "")] for m, v in d["planners"].items()]
    print("\n".join(text_table(["method", "cost ratio", "P(G*)", ""], rows)))


def _cmd_frontier(args) -> int:
    budgets = parse_budgets(args.budgets)
    prefix_range = _prefix_range(args.prefix_range)
    cost_based = str(args.observer).strip().split(SETTINGS_SEPARATOR)[0] in COST_OBSERVERS
    refuse_inapplicable({"--routes": args.routes is not None, "--max-routes": args.max_routes is not None},
                        {"--routes": (args.exact, "--exact"), "--max-routes": (args.exact, "--exact")},
                        "a frontier without --exact")
    refuse_inapplicable({"--cache-dir": args.cache_dir is not None},
                        {"--cache-dir": (not cost_based, "a learned observer")}, f"--observer {args.observer}")
    max_routes = MAX_EXACT_ROUTES if args.max_routes is None else args.max_routes
    if max_routes < 1:
        raise CLIError(f"--max-routes must be at least 1, got {max_routes}")
    if args.plot:
        output_file(args.plot, "--plot")
    problem = problem_from_args(args)
    observer = _observer(args, problem)
    result = static_frontier(problem, observer, budgets, prefix_range, exact=args.exact,
                             exact_route_set=args.routes or "walks", max_exact_routes=max_routes, seed=args.seed)
    if args.plot:
        plot_frontier(result, args.plot)
    d = result.to_dict()
    if args.json:
        print_json(d)
    else:
        _print_text(d)
        if args.plot:
            print(f"wrote {args.plot}", file=sys.stderr)
    return 0
