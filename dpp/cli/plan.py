"""``python -m dpp maps`` and ``python -m dpp plan``."""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from dpp.domain import domain_of
from dpp.metrics import steps_after_ldp
from dpp.problem import Problem, read_problems
from dpp.builtin_problems import list_builtins
from dpp.suites import GOALS_PREFIX, list_suites

from .common import (
    COST_OBSERVERS,
    METHODS,
    CLIError,
    add_problem_args,
    make_cost_observer,
    make_planner,
    output_file,
    print_json,
    problem_from_args,
    problems_file,
)

__all__ = ["register", "plan_record"]


def register(sub) -> None:
    p = sub.add_parser("maps", help="list the generated problems, benchmark problems, road networks and suites",
                       description="List the generated problems (start, goals, true goal) and their maps, the drl.GR "
                       "benchmark problems drl-1 .. drl-40, the shipped OpenStreetMap road networks (nodes, edges) "
                       "and their problems road-NAME-K, and the named suites of 'python -m dpp experiment'.")
    p.add_argument("--json", action="store_true",
                   help="one JSON object per generated problem, benchmark problem, road network, road problem and suite "
                        "(key 'kind': generated, benchmark, road-network, road, suite)")
    p.set_defaults(func=_cmd_maps)

    p = sub.add_parser(
        "plan",
        help="plan one deceptive path and score it with a cost-based observer",
        description="Plan a path with a deceptive (or honest) planner and report its cost and the observer's "
        "P(true goal) after every prefix.",
        epilog="examples:\n  python -m dpp plan --problem standard-49 --method am --json\n"
        "  python -m dpp plan --map my.map --start 3,40 --goals 37,39 23,38 36,9 --method ds4 --plot out/p.png\n"
        "  python -m dpp plan --problems drl --method am --json\n"
        "  python -m dpp plan --problem road-oakland-1 --method am --plot out/road.png",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_problem_args(p)
    p.add_argument("--problems", metavar="FILE", help="a drl.GR-style file: run every problem in it ('drl': the benchmark shipped with the package)")
    p.add_argument("--method", required=True, choices=METHODS,
                   help="planner (deam: test-time DEAM, argmax selection with pruning constant c = 0; "
                        "ties are broken at random from --seed)")
    p.add_argument("--observer", default="am", choices=COST_OBSERVERS, help="cost-based observer (default am)")
    p.add_argument("--seed", type=int, default=0, help="seed of every random choice (default 0)")
    p.add_argument("--json", action="store_true", help="print one JSON object (one per line with --problems)")
    p.add_argument("--plot", metavar="FILE.png",
                   help="draw the map (a road network: its streets), goals and the path coloured by P(true goal)")
    p.set_defaults(func=_cmd_plan)


def _benchmark_rows() -> list[dict]:
    from dpp.drl import benchmark_records

    rows = []
    for n, r in enumerate(benchmark_records(), start=1):
        p = r.problem
        rows.append({"kind": "benchmark", "name": f"drl-{n}", "map": r.map_name, "width": p.grid.width,
                     "height": p.grid.height, "start": list(p.start), "goals": [list(g) for g in p.goals],
                     "true_goal": p.true_goal, "optimal_cost": r.optcost})
    return rows


def _cmd_maps(args) -> int:
    from dpp.roads import list_road_graphs

    everything = list_builtins()
    rows = [r for r in everything if "domain" not in r]  # the generated grid problems
    roads = [r for r in everything if r.get("domain") == "graph"]
    networks = list_road_graphs()
    bench = _benchmark_rows()
    suites = list_suites()
    if args.json:
        for r in rows:
            print_json({"kind": "generated", **r})
        for r in bench:
            print_json(r)
        for r in networks:
            print_json({"kind": "road-network", **r})
        for r in roads:
            print_json({"kind": "road", **r})
        for r in suites:
            print_json({"kind": "suite", **r})
        return 0
    print(f"{'problem':<14}{'map':<15}{'size':<10}{'blocked':>8}  start     true goal  goals")
    for r in rows:
        goals = " ".join(f"{g[0]},{g[1]}" for g in r["goals"])
        tg = r["goals"][r["true_goal"]]
        print(f"{r['name']:<14}{r['map']:<15}{r['width']}x{r['height']:<7}{r['blocked_fraction']:>8.3f}  "
              f"{r['start'][0]},{r['start'][1]:<7} {tg[0]},{tg[1]} (G{r['true_goal']})  {goals}")
    print("\nbenchmark problems (drl.GR, diagonal cost 1.414; the true goal is goal 0):")
    by_map: dict[tuple[str, int], list[int]] = {}
    for r in bench:
        by_map.setdefault((r["map"], len(r["goals"])), []).append(int(r["name"][4:]))
    for (m, g), ns in by_map.items():
        span = f"drl-{ns[0]}..{ns[-1]}"
        print(f"  {span:<12} {m:<11} {g} candidate goals")
    print("\nroad networks (OpenStreetMap, © OpenStreetMap contributors, ODbL; costs in metres):")
    for r in networks:
        print(f"  {r['name']:<15} {r['nodes']:>5} nodes {r['edges']:>5} edges {r['length_km']:>7.1f} km  {r['title']}")
    print("road problems (node ids 0..N-1 of the network):")
    for r in roads:
        goals = " ".join(str(g) for g in r["goals"])
        print(f"  {r['name']:<22} {r['map']:<15} start {r['start']:<5} true goal {r['goals'][r['true_goal']]} "
              f"(G{r['true_goal']})  C* {r['optimal_cost']:7.1f} m  goals {goals}")
    print("\nsuites (python -m dpp experiment --suite NAME):")
    for r in suites:
        print(f"  {r['name']:<9} {len(r['problems']):>2} problems: {r['description']}")
    print(f"  any problem name above is a one-problem suite; NAME/gK makes goal K (0-based) the true goal;\n"
          f"  {GOALS_PREFIX}NAME runs every candidate goal of suite or problem NAME as the true goal "
          f"(e.g. {GOALS_PREFIX}drl-13 = drl-13/g0 .. drl-13/g4)")
    return 0


def plan_record(problem: Problem, method: str, observer: str = "am", seed: int = 0) -> tuple[dict, object, np.ndarray]:
    """Plan and score one problem: the JSON record, the trajectory and the posterior (T + 1, G)."""
    from dpp.game.protocol import optimal_cost

    planner = make_planner(method)
    rng = np.random.default_rng(seed)
    t0 = time.perf_counter()
    traj = planner.plan(problem, rng)
    elapsed = time.perf_counter() - t0
    post = make_cost_observer(observer, problem).posterior(traj)
    optimal = optimal_cost(problem)
    domain = domain_of(problem)
    cost = domain.path_cost(problem, traj)  # continuous: the Euclidean length
    p_true = post[:, problem.true_goal]
    record = {
        "problem": problem.name,
        "method": method,
        "observer": observer,
        "start": domain.plain_position(problem.start),
        "goals": [domain.plain_position(g) for g in problem.goals],
        "true_goal": problem.true_goal,
        "path": traj.to_list(),
        "steps": len(traj),
        "cost": cost,
        "optimal_cost": optimal,
        "cost_ratio": cost / optimal,
        "p_true": p_true.tolist(),
        "steps_after_ldp": steps_after_ldp(post, problem.true_goal),
        "planning_time_ms": elapsed * 1e3,
    }
    # a grid record carries no domain (as before there were two); another domain's says which it is,
    # and its parameters ("path" then holds e.g. the walk's points in map units, not cells)
    if domain.kind_entry():
        record["domain"] = domain.name
        record.update(domain.parameters(problem))
    for key in ("truncated", "rmp", "target"):
        if key in traj.info:
            record[key] = traj.info[key]
    return record, traj, post


def _summary(rec: dict) -> str:
    p = np.asarray(rec["p_true"])
    quarts = [p[int(np.floor(f * (len(p) - 1)))] for f in (0.25, 0.5, 0.75)]
    return (
        f"{rec['problem']}: {rec['method']} path of {rec['steps']} steps, cost {rec['cost']:.3f} "
        f"(optimal {rec['optimal_cost']:.3f}, ratio {rec['cost_ratio']:.3f}); "
        f"P(true goal) at 25/50/75% = {quarts[0]:.2f}/{quarts[1]:.2f}/{quarts[2]:.2f}; "
        f"steps after LDP {rec['steps_after_ldp']}; planned in {rec['planning_time_ms']:.1f} ms"
    )


def _cmd_plan(args) -> int:
    if args.problems:
        if args.problem or args.map or args.start or args.goals:
            raise CLIError("--problems runs a whole file; do not combine it with --problem/--map/--start/--goals")
        diag = 1.414 if args.diagonal_cost is None else args.diagonal_cost
        records = read_problems(problems_file(args.problems), diagonal_cost=diag)
        if args.plot:
            raise CLIError("--plot draws one problem; leave it out with --problems")
        for r in records:
            rec, _, _ = plan_record(r.problem, args.method, args.observer, args.seed)
            rec["row"] = r.row
            rec["map"] = r.map_name
            print_json(rec) if args.json else print(_summary(rec))
        return 0
    if args.plot:
        output_file(args.plot, "--plot")
    problem = problem_from_args(args)
    rec, traj, post = plan_record(problem, args.method, args.observer, args.seed)
    if args.plot:
        from dpp.plotting import plot_problem_paths

        plot_problem_paths(args.plot, problem, {args.method: traj}, {args.method: post[:, problem.true_goal]},
                           title=f"{problem.name or 'problem'}: {args.method}")
    if args.json:
        print_json(rec)
    else:
        print(_summary(rec))
        if args.plot:
            print(f"wrote {args.plot}", file=sys.stderr)
    return 0
