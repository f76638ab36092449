"""Benchmark of the continuous domain, each part beside a peer measured in the same process.

Run from the repository root (with the project's venv active)::

    python benchmarks/bench_continuous.py            # every section, 400 RDPP episodes
    python benchmarks/bench_continuous.py --quick    # fewer repeats, 60 RDPP episodes
    python benchmarks/bench_continuous.py --smoke    # the smallest run (tests/test_benchmarks.py)
    python benchmarks/bench_continuous.py --json     # one JSON object per row as well

Sections (targets of issue 15, on the project machine's 2 shared cores)
-----------------------------------------------------------------------
``graph``
    Visibility graph and the 5-goal cost-to-go of one ``drl-N-c`` problem per map, from a fresh world
    (``VisibilityGraph.build`` + ``cost_to_go``: corners, every node pair's segment test in Numba, one
    ``scipy.sparse.csgraph.dijkstra`` per goal), best of ``--repeat``; peer: the same graph built by
    shapely (vectorised ``intersects`` on the union of the obstacle squares) and networkx Dijkstra,
    the tests' independent construction.  The two agree to 1e-9 before anything is timed.  Target
    ≤ 250 ms per map.
``posterior``
    The AM observer's posterior after every prefix of a 150-step point trajectory for 5 goals
    (``drl-37-c``, ``100_maze``: a noisy-honest walk cut to 150 steps); peer: the grid AM observer on
    a 150-step path of ``drl-37``.  Target ≤ 50 ms.
``am``
    Continuous AM (64 headings, κ = 0.35; its memo cleared) on the eight 100 × 100 five-goal problems
    ``drl-29..32-c``, ``drl-37..40-c``; peer: grid AM on ``drl-N`` with its field cache cleared.
    Target ≤ 2 s per problem.
``rdpp``
    A ``--episodes`` run of the RDPP protocol on ``drl-13-c`` and on ``drl-13`` (honest, AM and DEAM
    agents against the static AM observer and against the learned LSTM observer, whose update is part of
    every episode); ratio continuous / grid.  Target ≤ 2×.

Times are wall clock (``time.perf_counter``) after JIT warm-up; the machine is shared, so compare
within one run.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from dpp.drl import BENCHMARK_MAPS  # noqa: E402
from dpp.continuous import OccupancyWorld, VisibilityGraph  # noqa: E402
from dpp.builtin_problems import builtin_problem  # noqa: E402

#: One five-goal problem per map (the graph section): its goals are the Dijkstra sources.
GRAPH_PROBLEMS = {"empty": 5, "49_low": 13, "49_high": 21, "100_island": 29, "100_maze": 37}
HUNDRED = (*range(29, 33), *range(37, 41))


def _best(fn, repeat: int, cpu: list | None = None) -> float:
    """Best wall time of ``repeat`` calls; with ``cpu`` (a list) the best process CPU time is appended
    to it (on a loaded machine the wall clock counts other jobs' time slices, the CPU time does not)."""
    best, best_cpu = np.inf, np.inf
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        best = min(best, time.perf_counter() - t0)
        best_cpu = min(best_cpu, time.process_time() - c0)
    if cpu is not None:
        cpu.append(best_cpu)
    return best


def _peer_graph(world: OccupancyWorld, goals: np.ndarray) -> np.ndarray:
    """The visibility graph and D_g by shapely + networkx (the tests' oracle construction)."""
    import networkx as nx
    import shapely
    from shapely.geometry import box

    ys, xs = np.nonzero(world.blocked)
    w, h = world.width, world.height
    geom = shapely.union_all([box(x, y, x + 1, y + 1) for x, y in zip(xs, ys)] + [box(-1, -1, w + 1, h + 1).difference(box(0, 0, w, h))])
    shapely.prepare(geom)
    nodes, _, _ = world.corners
    n = len(nodes)
    a, b = np.triu_indices(n, 1)
    free = ~shapely.intersects(geom, shapely.linestrings(np.stack([nodes[a], nodes[b]], axis=1))) if n > 1 else np.zeros(0, bool)
    G = nx.Graph()
    G.add_nodes_from(range(n))
    G.add_weighted_edges_from((int(i), int(j), float(np.hypot(*(nodes[i] - nodes[j])))) for i, j in zip(a[free], b[free]))
    out = np.full((len(goals), n), np.inf)
    for k, g in enumerate(goals):
        H = G.copy()
        H.add_node("goal")
        vis = ~shapely.intersects(geom, shapely.linestrings(np.stack([np.repeat([g], n, axis=0), nodes], axis=1))) if n else []
        H.add_weighted_edges_from(("goal", int(v), float(np.hypot(*(nodes[v] - g)))) for v in np.flatnonzero(vis))
        for v, d in nx.single_source_dijkstra_path_length(H, "goal").items():
            if v != "goal":
                out[k, v] = d
    return out


def bench_graph(repeat: int) -> list[dict]:
    from dpp.drl import benchmark_map

    rows = []
    for name in BENCHMARK_MAPS:
        problem = builtin_problem(f"drl-{GRAPH_PROBLEMS[name]}-c")
        goals = np.asarray(problem.goals)
        grid = benchmark_map(name)

        def ours():
            return VisibilityGraph.build(OccupancyWorld(grid)).cost_to_go(goals)

        ctg = ours()
        peer = _peer_graph(OccupancyWorld(grid), goals)
        fin = np.isfinite(peer)
        assert np.array_equal(fin, np.isfinite(ctg.node_dist)) and np.abs(ctg.node_dist[fin] - peer[fin]).max(initial=0.0) < 1e-9
        cpu: list = []
        t_ours = _best(ours, repeat, cpu)
        t_peer = _best(lambda: _peer_graph(OccupancyWorld(grid), goals), max(1, repeat // 10), cpu)
        rows.append({"section": "graph", "map": name, "nodes": ctg.graph.n_nodes, "edges": int(len(ctg.graph.edges)),
                     "ours_ms": t_ours * 1e3, "peer_ms": t_peer * 1e3, "speedup": t_peer / t_ours,
                     "ours_cpu_ms": cpu[0] * 1e3, "peer_cpu_ms": cpu[1] * 1e3})
    return rows


def bench_posterior(repeat: int) -> list[dict]:
    from observers.cost_based import AMObserver
    from planners import am_path, honest_path

    pc = builtin_problem("drl-37-c")
    walk = honest_path(pc, beta=1.0, rng=np.random.default_rng(0), max_steps=400)
    walk = walk.prefix(150) if len(walk) >= 150 else walk
    pg = builtin_problem("drl-37")
    gpath = am_path(pg)
    gpath = gpath.prefix(150)
    oc, og = AMObserver(pc), AMObserver(pg)
    oc.posterior(walk), og.posterior(gpath)
    cpu: list = []
    t_c = _best(lambda: oc.posterior(walk), repeat, cpu)
    t_g = _best(lambda: og.posterior(gpath), repeat, cpu)
    return [{"section": "posterior", "problem": "drl-37-c", "steps": len(walk), "goals": pc.n_goals,
             "ours_ms": t_c * 1e3, "grid_ms": t_g * 1e3, "ratio_to_grid": t_c / t_g, "ours_cpu_ms": cpu[0] * 1e3,
             "grid_cpu_ms": cpu[1] * 1e3}]


def bench_am(repeat: int) -> list[dict]:
    from planners import am_path
    from planners import fields as F
    from planners.continuous import am as CA

    rows = []
    for n in HUNDRED:
        pc, pg = builtin_problem(f"drl-{n}-c"), builtin_problem(f"drl-{n}")

        def cont():
            CA._PATHS.clear()
            return am_path(pc)

        def grid():
            F._FIELD_CACHE.clear()
            return am_path(pg)

        path = cont()
        cpu: list = []
        t_c = _best(cont, repeat, cpu)
        t_g = _best(grid, repeat, cpu)
        rows.append({"section": "am", "problem": f"drl-{n}-c", "steps": len(path),
                     "cost_ratio": path.cost() / pc.optimal_cost(), "ours_s": t_c, "ours_cpu_s": cpu[0], "grid_s": t_g,
                     "grid_cpu_s": cpu[1], "ratio_to_grid": t_c / t_g})
    return rows


def bench_rdpp(episodes: int, observer: str = "am") -> list[dict]:
    from dpp.game.protocol import run_rdpp
    from dpp.game.registry import make_agent, make_cost_observer
    from planners.continuous import am as CA

    def make_observer(p):
        if observer == "lstm":  # untrained weights cost what trained ones do
            import torch

            from observers.lstm import LSTMObserver

            torch.set_num_threads(1)
            return LSTMObserver(p)
        return make_cost_observer(observer, p)

    rows = []
    # A static observer's episode costs about a millisecond: best of 3 runs.  A learned one's run is
    # long enough for one.  Each (agent, domain) first runs 2 untimed episodes (JIT, torch's first calls).
    reps = 1 if observer == "lstm" else 3
    for method in ("honest", "am", "deam"):
        times = {}
        for name in ("drl-13-c", "drl-13"):
            p = builtin_problem(name)
            run_rdpp(p, make_agent(method, p, 0), make_observer(p), 2, seed=0)
            best = (np.inf, np.inf)
            for _ in range(reps):
                CA._PATHS.clear()
                obs = make_observer(p)
                t0, c0 = time.perf_counter(), time.process_time()
                recs = run_rdpp(p, make_agent(method, p, 0), obs, episodes, seed=0)
                best = (min(best[0], time.perf_counter() - t0), min(best[1], time.process_time() - c0))
            times[name] = (best[0], best[1], float(np.mean([r.p_true for r in recs])))
        (tc, cc, pc), (tg, cg, pg) = times["drl-13-c"], times["drl-13"]
        rows.append({"section": "rdpp", "agent": method, "observer": observer, "episodes": episodes, "ours_s": tc, "grid_s": tg,
                     "ratio_to_grid": tc / tg, "ours_cpu_s": cc, "grid_cpu_s": cg, "cpu_ratio_to_grid": cc / cg,
                     "p_true_cont": pc, "p_true_grid": pg})
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="fewer repeats, 60 RDPP episodes")
    parser.add_argument("--smoke", action="store_true",
                        help="the smallest run: one repeat, 3 RDPP episodes against the static AM observer")
    parser.add_argument("--repeat", type=int, default=20, help="repeats of the fast sections (best of)")
    parser.add_argument("--episodes", type=int, default=400, help="RDPP episodes per run")
    parser.add_argument("--sections", default="graph,posterior,am,rdpp")
    parser.add_argument("--rdpp-observers", default="am,lstm",
                        help="observers of the rdpp section: am (static), lstm (learned, untrained weights)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    if args.smoke:
        args.rdpp_observers = "am"
    repeat = 1 if args.smoke else 5 if args.quick else args.repeat
    episodes = 3 if args.smoke else 60 if args.quick else args.episodes
    sections = args.sections.split(",")
    load = ", load average %.1f" % __import__("os").getloadavg()[0] if hasattr(__import__("os"), "getloadavg") else ""
    print(f"python {platform.python_version()}, numpy {np.__version__}, {platform.machine()}; best of {repeat}{load}")
    # JIT warm-up (not timed)
    from planners import am_path

    warm = builtin_problem("drl-9-c")
    am_path(warm)
    rows: list[dict] = []
    if "graph" in sections:
        print(f"\n[graph] visibility graph + 5-goal cost-to-go, fresh world (target <= 250 ms)")
        print(f"{'map':<12}{'nodes':>6}{'edges':>7}{'ours ms':>10}{'(cpu)':>8}{'shapely+nx ms':>15}{'(cpu)':>9}{'speedup':>9}")
        for r in bench_graph(repeat):
            rows.append(r)
            print(f"{r['map']:<12}{r['nodes']:>6}{r['edges']:>7}{r['ours_ms']:>10.2f}{r['ours_cpu_ms']:>8.2f}"
                  f"{r['peer_ms']:>15.1f}{r['peer_cpu_ms']:>9.1f}{r['speedup']:>8.0f}x")
    if "posterior" in sections:
        print(f"\n[posterior] AM observer after every prefix, 5 goals (target <= 50 ms)")
        for r in bench_posterior(repeat):
            rows.append(r)
            print(f"{r['problem']}: {r['steps']} steps: continuous {r['ours_ms']:.2f} ms (cpu {r['ours_cpu_ms']:.2f}), "
                  f"grid (drl-37) {r['grid_ms']:.3f} ms (cpu {r['grid_cpu_ms']:.3f}), ratio {r['ratio_to_grid']:.0f}x")
    if "am" in sections:
        print(f"\n[am] continuous AM on the 100x100 five-goal problems (target <= 2 s)")
        print(f"{'problem':<11}{'steps':>6}{'cost ratio':>11}{'ours s':>9}{'(cpu)':>8}{'grid s':>9}{'(cpu)':>8}{'ratio':>8}")
        am_rows = bench_am(max(1, repeat // 5))
        for r in am_rows:
            rows.append(r)
            print(f"{r['problem']:<11}{r['steps']:>6}{r['cost_ratio']:>11.3f}{r['ours_s']:>9.3f}{r['ours_cpu_s']:>8.3f}"
                  f"{r['grid_s']:>9.4f}{r['grid_cpu_s']:>8.4f}{r['ratio_to_grid']:>7.0f}x")
        print(f"max {max(r['ours_s'] for r in am_rows):.3f} s (cpu {max(r['ours_cpu_s'] for r in am_rows):.3f}), "
              f"median {np.median([r['ours_s'] for r in am_rows]):.3f} s")
    for obs_name in [o for o in args.rdpp_observers.split(",") if "rdpp" in sections]:
        print(f"\n[rdpp] {episodes} episodes, observer {obs_name}, drl-13-c vs drl-13 (target <= 2x)")
        print(f"{'agent':<8}{'continuous s':>13}{'(cpu)':>8}{'grid s':>9}{'(cpu)':>8}{'ratio':>8}{'cpu ratio':>10}"
              f"{'P(G*) cont':>12}{'P(G*) grid':>12}")
        for r in bench_rdpp(episodes, obs_name):
            rows.append(r)
            print(f"{r['agent']:<8}{r['ours_s']:>13.2f}{r['ours_cpu_s']:>8.2f}{r['grid_s']:>9.2f}{r['grid_cpu_s']:>8.2f}"
                  f"{r['ratio_to_grid']:>7.1f}x{r['cpu_ratio_to_grid']:>9.1f}x{r['p_true_cont']:>12.3f}{r['p_true_grid']:>12.3f}")
    if args.json:
        for r in rows:
            print(json.dumps(r))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
