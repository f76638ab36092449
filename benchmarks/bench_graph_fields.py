"""Benchmark of the graph domain's Dijkstra: csr_dijkstra vs scipy and networkx on a 10^5-node road graph,
an AM walk on a 1,000-node road graph, and the grid's two-queue kernel vs csr_dijkstra on the grid's graph.

Run from the repository root (with the project's venv active)::

    python benchmarks/data/get_road_graph.py      # once: fetch the road graph (benchmarks/data/README.md)
    python benchmarks/bench_graph_fields.py       # full run (one to two minutes)
    python benchmarks/bench_graph_fields.py --graph NY --repeat 10
    python benchmarks/bench_graph_fields.py --smoke   # the smallest run: checks the script works

What is measured, side by side in one process, after JIT warm-up; results checked equal (bit for bit) first
--------------------------------------------------------------------------------------------------------------
* **5-goal cost-to-go fields on the road graph** (``NY`` or ``usroads-48`` of ``benchmarks/data/``; 5 seeded
  goals in its largest strongly connected component):

  - ``ours kernel``: ``planners.kernels.csr_dijkstra`` on the reversed graph's CSR arrays (``RoadGraph.reverse``),
    which renumbers a copy of the graph in breadth-first order on every call (N >= 65536, 2+ sources);
  - ``ours API``: ``planners.graph.graph_cost_to_go`` (validation and output allocation included);
  - ``binary heap``: the kernel this one replaced (a lazy binary heap on int64 indices, the
    ``planners.kernels._heap_push`` / ``_heap_pop`` that the grid kernel keeps), for the record;
  - ``4-ary, as numbered``: its 4-ary heap loop without the renumbering (``_csr_dijkstra_plain``, int32
    heads), what the renumbering buys;
  - ``4-ary, RCM copy``: that loop on a copy renumbered in advance, untimed, in reverse Cuthill-McKee order
    (``scipy.sparse.csgraph.reverse_cuthill_mckee``): a graph stored in a local numbering, no per-call cost;
  - ``scipy``: ``scipy.sparse.csgraph.dijkstra(csr, indices=goals)`` on a prebuilt CSR matrix of the
    reversed graph;
  - ``networkx``: ``single_source_dijkstra_path_length`` per goal on a prebuilt reversed ``DiGraph``.

  Targets: ours at least as fast as scipy, >= 20x faster than networkx.  The calls are interleaved
  (one of each per round) so that a burst of load on the shared machine hits all of them.
* **One AM walk** (``planners.graph.graph_am_path``) on a road graph of 1,000+ nodes: the strongly
  connected core of a breadth-first ball of the big graph (``benchmarks/road_graphs.py: local_subgraph``),
  start and 5 goals seeded.  With the field cache cleared before every call (the 5 fields included), with
  a fresh ``RoadGraph`` as well (its reversed CSR and padded out-edges rebuilt: a graph's first problem),
  and with the fields cached.  Target: < 10 ms with the fields.
* **The grid's kernel vs csr_dijkstra on the grid's own graph**: ``planners.kernels.dijkstra_to_targets``
  (two FIFO queues, one per move cost) against ``csr_dijkstra`` on the CSR arrays of the same reversed
  8-move graph (and scipy on it), 5 goals, on the maps of ``bench_fields.py`` (``49_high``, ``100_maze`` with
  a 5-candidate ``drl.GR`` problem's goals; seeded random 49x49 and 100x100 maps).

Timings are wall-clock (``time.perf_counter``) and this thread's CPU time (``time.thread_time``), best and
median over the rounds, in milliseconds (on the shared 2-core machine the wall clock also counts other jobs'
time slices, and their cache use slows the memory-bound kernels' CPU time).  The verdicts use paired ratios:
the median over rounds of the CPU-time ratio of two calls made back to back in one round.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
import warnings
from pathlib import Path

import networkx as nx
import numba
import numpy as np
import scipy
from numba import njit
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components, dijkstra, reverse_cuthill_mckee

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench_fields import DIAG, drl_case, random_case, reversed_csr  # noqa: E402
from road_graphs import GRAPHS, load_benchmark_graph, local_subgraph, sha256  # noqa: E402

from dpp import MapHeaderWarning, read_problems  # noqa: E402
from dpp.drl import benchmark_dir  # noqa: E402
from dpp.errors import PlanningError  # noqa: E402
from dpp.graphs import GraphProblem, RoadGraph  # noqa: E402
from dpp.moves import move_costs  # noqa: E402
from planners import fields as F  # noqa: E402
from planners import kernels as K  # noqa: E402
from planners.graph import fields as GF  # noqa: E402
from planners.graph import graph_am_path, graph_cost_to_go  # noqa: E402

SEED = 0


@njit(cache=True)
def binary_heap_dijkstra(indptr, heads, weights, sources, out):
    """The csr_dijkstra of commit ed85919 (lazy binary heap, int64 nodes): the baseline of the 4-ary heap."""
    n = indptr.shape[0] - 1
    cap = heads.shape[0] + 1
    hkeys = np.empty(cap, dtype=np.float64)
    hnodes = np.empty(cap, dtype=np.int64)
    for k in range(sources.shape[0]):
        d = out[k]
        for i in range(n):
            d[i] = np.inf
        t = sources[k]
        d[t] = 0.0
        size = K._heap_push(hkeys, hnodes, 0, 0.0, t)
        while size > 0:
            du, u, size = K._heap_pop(hkeys, hnodes, size)
            if du != d[u]:
                continue
            for e in range(indptr[u], indptr[u + 1]):
                v = heads[e]
                nd = du + weights[e]
                if nd < d[v]:
                    d[v] = nd
                    size = K._heap_push(hkeys, hnodes, size, nd, v)
    return out


def interleaved(fns: dict, repeat: int, every: dict | None = None, raw: dict | None = None) -> dict:
    """Wall-clock and CPU time of each ``fns[name]()`` over ``repeat`` rounds of one call each (``every[name] = k``:
    only every k-th round, at least once): ``{name: (wall best, wall median, cpu best, cpu median)}`` in ms.
    The CPU time is this thread's (``time.thread_time``): on the shared machine it leaves out the time slices
    other jobs took, which the wall clock counts.  ``raw``, if given, receives ``{name: {round: cpu ms}}``."""
    every = every or {}
    wall: dict = {k: [] for k in fns}
    cpu: dict = {k: {} for k in fns}
    for r in range(repeat):
        for k, fn in fns.items():
            if r % every.get(k, 1):
                continue
            c0, t0 = time.thread_time(), time.perf_counter()
            fn()
            wall[k].append(time.perf_counter() - t0)
            cpu[k][r] = (time.thread_time() - c0) * 1e3
    if raw is not None:
        raw.update(cpu)
    return {k: (float(np.min(wall[k]) * 1e3), float(np.median(wall[k]) * 1e3), float(min(cpu[k].values())),
                float(np.median(list(cpu[k].values())))) for k in fns}


def paired(raw: dict, a: str, b: str) -> float:
    """Median over the rounds that timed both of CPU time ``a`` / CPU time ``b``: the ratio with the load of each
    round cancelled (both calls ran back to back)."""
    return float(np.median([raw[a][r] / raw[b][r] for r in raw[a] if r in raw[b]]))


def fmt(t: tuple) -> str:
    """'wall best / median' of an :func:`interleaved` entry."""
    return f"{t[0]:9.2f} / {t[1]:9.2f}"


def fmt_cpu(t: tuple) -> str:
    return f"{t[2]:9.2f} / {t[3]:9.2f}"


def largest_scc(graph: RoadGraph) -> np.ndarray:
    m = csr_matrix((graph.weights, graph.heads, graph.indptr), shape=(graph.n_nodes,) * 2)
    _, labels = connected_components(m, directed=True, connection="strong")
    return np.flatnonzero(labels == np.bincount(labels).argmax())


def bench_road(graph: RoadGraph, repeat: int, nx_every: int) -> dict:
    rng = np.random.default_rng(SEED)
    goals = np.sort(rng.choice(largest_scc(graph), 5, replace=False)).astype(np.int64)
    ip, hd, w = graph.reverse
    mat = csr_matrix((w, hd, ip), shape=(graph.n_nodes,) * 2)
    G = nx.DiGraph()
    G.add_nodes_from(range(graph.n_nodes))
    tails = np.repeat(np.arange(graph.n_nodes), np.diff(ip))
    G.add_weighted_edges_from(zip(tails.tolist(), hd.tolist(), w.tolist()))
    out = np.empty((goals.size, graph.n_nodes))
    out2 = np.empty_like(out)
    # The same graph renumbered in advance (untimed) in reverse Cuthill-McKee order: what storing graphs in a
    # local numbering would buy over csr_dijkstra's per-call breadth-first renumbering.
    perm = reverse_cuthill_mckee(mat, symmetric_mode=False)
    inv = np.empty_like(perm)
    inv[perm] = np.arange(perm.size)
    pm = mat[perm][:, perm].tocsr()
    pm.sort_indices()
    p_ip, p_hd, p_w = pm.indptr.astype(np.int64), pm.indices.astype(np.int32), pm.data.astype(np.float64)
    hd32 = hd.astype(np.int32)
    out4 = np.empty_like(out)
    p_goals = inv[goals].astype(np.int64)
    out3 = np.empty_like(out)

    fns = {
        "ours kernel": lambda: K.csr_dijkstra(ip, hd, w, goals, out),
        "ours API": lambda: graph_cost_to_go(graph, goals),
        "4-ary, as numbered": lambda: K._csr_dijkstra_plain(ip, hd32, w, goals, out4),
        "4-ary, RCM copy": lambda: K._csr_dijkstra_plain(p_ip, p_hd, p_w, p_goals, out3),
        "binary heap": lambda: binary_heap_dijkstra(ip, hd, w, goals, out2),
        "scipy": lambda: dijkstra(mat, directed=True, indices=goals),
        "networkx": lambda: [nx.single_source_dijkstra_path_length(G, int(g)) for g in goals],
    }
    # Warm-up (JIT) and agreement, bit for bit.
    ours = fns["ours API"]()
    fns["ours kernel"]()
    fns["binary heap"]()
    ref = fns["scipy"]()
    assert np.array_equal(ours, ref), "csr_dijkstra differs from scipy"
    fns["4-ary, RCM copy"]()
    fns["4-ary, as numbered"]()
    assert np.array_equal(out, ref) and np.array_equal(out2, ref) and np.array_equal(out4, ref)
    assert np.array_equal(out3[:, inv], ref)
    for k, lengths in enumerate(fns["networkx"]()):
        assert len(lengths) == int(np.isfinite(ours[k]).sum())
        assert all(ours[k, v] == d for v, d in lengths.items()), "csr_dijkstra differs from networkx"
    raw: dict = {}
    times = interleaved(fns, repeat, {"networkx": nx_every}, raw)
    pair = {k: paired(raw, k, "ours API") for k in fns}
    return {"goals": goals.tolist(), "reached": int(np.isfinite(ours).all(axis=0).sum()), "times": times,
            "paired": pair}


def paired_kernel(r: dict) -> float:
    return r["paired"]["binary heap"] / r["paired"]["ours kernel"]


def am_problem(graph: RoadGraph, n_nodes: int) -> GraphProblem:
    """A 5-goal problem on the strongly connected core (>= n_nodes nodes) of a seeded breadth-first ball, the
    first seed whose AM walk does not dead-end."""
    rng = np.random.default_rng(SEED)
    core = largest_scc(graph)
    for _ in range(50):
        centre = int(rng.choice(core))
        want = n_nodes
        sub = local_subgraph(graph, centre, want)
        while sub.n_nodes < n_nodes and want < 4 * n_nodes:
            want = int(want * 1.1) + 1
            sub = local_subgraph(graph, centre, want)
        picks = rng.choice(sub.n_nodes, 6, replace=False)
        p = GraphProblem(sub, int(picks[0]), tuple(int(x) for x in picks[1:]), 0, name=f"{sub.name}-am")
        try:
            graph_am_path(p)
        except PlanningError:
            continue
        return p
    raise RuntimeError("no AM problem without a dead end in 50 seeded tries")


def bench_am(p: GraphProblem, repeat: int) -> dict:
    g = p.graph

    def fields_included():
        GF._FIELD_CACHE.clear()
        return graph_am_path(p)

    def cached():
        return graph_am_path(p)

    path = graph_am_path(p)
    t_fields = interleaved({"f": fields_included}, repeat)["f"]
    wall, cpu = [], []
    for _ in range(repeat):
        # A new RoadGraph of the same arrays (built untimed): its reverse and padded are rebuilt in the call.
        GF._FIELD_CACHE.clear()
        g2 = RoadGraph(g.indptr, g.heads, g.weights, g.node_ids, g.coords, g.name)
        p2 = GraphProblem(g2, p.start, p.goals, p.true_goal, p.name)
        c0, t0 = time.thread_time(), time.perf_counter()
        graph_am_path(p2)
        wall.append(time.perf_counter() - t0)
        cpu.append(time.thread_time() - c0)
    t_fresh = tuple(float(f(x) * 1e3) for x in (wall, cpu) for f in (np.min, np.median))
    graph_am_path(p)
    t_cached = interleaved({"c": cached}, repeat)["c"]
    return {"nodes": g.n_nodes, "edges": g.n_edges, "steps": len(path.vertices) - 1, "fields": t_fields,
            "fresh": t_fresh, "cached": t_cached}


def bench_grid(cases, repeat: int) -> list[dict]:
    rows = []
    costs = move_costs(DIAG)
    for label, grid, goals in cases:
        targets = np.array([grid.index(g) for g in goals], dtype=np.int64)
        pred = F._pred_table(grid, 8, False)
        mat = reversed_csr(grid, DIAG)
        mat.sort_indices()
        ip, hd, w = mat.indptr.astype(np.int64), mat.indices.astype(np.int64), mat.data.astype(np.float64)
        a = np.empty((targets.size, grid.n_cells))
        b = np.empty_like(a)
        fns = {
            "grid kernel": lambda: K.dijkstra_to_targets(pred, costs, targets, a),
            "csr_dijkstra": lambda: K.csr_dijkstra(ip, hd, w, targets, b),
            "scipy": lambda: dijkstra(mat, directed=True, indices=targets),
        }
        ref = fns["scipy"]()
        fns["grid kernel"]()
        fns["csr_dijkstra"]()
        assert np.array_equal(a, ref) and np.array_equal(b, ref), f"{label}: the kernels differ from scipy"
        rows.append({"map": label, "size": f"{grid.width}x{grid.height}", "free": int(grid.passable.sum()),
                     "times": interleaved(fns, repeat)})
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--graph", choices=sorted(GRAPHS), help="the road graph (default: the first one present, "
                    f"in the order {', '.join(GRAPHS)})")
    ap.add_argument("--repeat", type=int, default=20, help="rounds per measurement (networkx: a fifth as many)")
    ap.add_argument("--am-nodes", type=int, default=1000, help="nodes of the AM walk's road graph (at least)")
    ap.add_argument("--smoke", action="store_true",
                    help="the smallest run (1 round): checks the script works, times nothing worth quoting")
    args = ap.parse_args(argv)
    repeat = 1 if args.smoke else args.repeat
    print(f"python {platform.python_version()}, numpy {np.__version__}, scipy {scipy.__version__}, "
          f"networkx {nx.__version__}, numba {numba.__version__}; {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} CPUs; repeat {repeat}")

    t0 = time.perf_counter()
    found = load_benchmark_graph(args.graph)
    if found is None:
        wanted = args.graph or " or ".join(GRAPHS)
        print(f"\nroad graph {wanted}: not in benchmarks/data/ -- the road-graph sections are skipped. "
              f"Fetch it with: python benchmarks/data/get_road_graph.py {args.graph or 'usroads-48'} "
              f"(benchmarks/data/README.md)")
    else:
        graph, paths = found
        print(f"\nroad graph {graph.name}: {graph.n_nodes:,} nodes, {graph.n_edges:,} arcs, read in "
              f"{time.perf_counter() - t0:.1f} s from " + ", ".join(f"{p.name} (SHA-256 {sha256(p)[:16]}…)" for p in paths))
        print(f"\n5-goal cost-to-go fields on {graph.name}, ms, of {repeat} interleaved rounds "
              f"(networkx: {max(1, -(-repeat // 5))})")
        r = bench_road(graph, repeat, 5)
        t = r["times"]
        print(f"goals {r['goals']} (node indices, seed {SEED}); {r['reached']:,} nodes reach all five; "
              f"all results equal bit for bit")
        hdr = (f"{'implementation':<19}| {'wall best / median':>21} | {'CPU best / median':>21} | "
               f"{'/ ours API: wall best, CPU best, CPU median, paired CPU':>56}")
        print(hdr)
        print("-" * len(hdr))
        pr = r["paired"]
        for k, v in t.items():
            o = t["ours API"]
            print(f"{k:<19}| {fmt(v)} | {fmt_cpu(v)} | {v[0] / o[0]:12.2f}x {v[2] / o[2]:12.2f}x {v[3] / o[3]:12.2f}x "
                  f"{pr[k]:12.2f}x")
        sp, nxr = t["scipy"][2] / t["ours API"][2], t["networkx"][2] / t["ours API"][2]
        print(f"'paired': the median over rounds of the two calls' CPU-time ratio within a round.  Best CPU times: "
              f"scipy/ours {sp:.2f}x (kernel alone {t['scipy'][2] / t['ours kernel'][2]:.2f}x), networkx/ours {nxr:.1f}x; "
              f"paired: scipy/ours {pr['scipy']:.2f}x (target >= 1: {'met' if pr['scipy'] >= 1 else 'MISSED'}), "
              f"networkx/ours {pr['networkx']:.1f}x (target >= 20x: {'met' if pr['networkx'] >= 20 else 'MISSED'}); "
              f"the binary heap it replaced takes {paired_kernel(r):.2f}x csr_dijkstra's time (paired)")

        p = am_problem(graph, args.am_nodes)
        am = bench_am(p, max(repeat, 1) * (5 if not args.smoke else 1))
        print(f"\nOne AM walk (graph_am_path) on {p.graph.name} ({am['nodes']:,} nodes, {am['edges']:,} arcs; start "
              f"{p.start}, goals {list(p.goals)}, {am['steps']} steps), ms, best / median")
        print(f"{'':<40} | {'wall best / median':>21} | {'CPU best / median':>21}")
        for label, key in [("fields included", "fields"), ("fresh RoadGraph (reverse, padded too)", "fresh"),
                           ("fields cached", "cached")]:
            print(f"{label:<40} | {fmt(am[key])} | {fmt_cpu(am[key])}")
        worst = max(am["fields"][1], am["fresh"][1])
        print(f"target < 10 ms with the fields (wall median): {'met' if worst < 10 else 'MISSED'}")

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MapHeaderWarning)
        records = read_problems(benchmark_dir() / "drl.GR", diagonal_cost=DIAG)
    cases = []
    for size, map_name, seed in [(49, "49_high", 49), (100, "100_maze", 100)]:
        g, goals = drl_case(records, map_name)
        cases.append((map_name, g, goals))
        g, goals = random_case(size, seed)
        cases.append((f"random{size} (seed {seed})", g, goals))
    print(f"\nThe grid's kernel vs csr_dijkstra on the grid's own reversed 8-move graph, 5 goals, ms, wall best / median "
          f"of {5 * repeat} interleaved rounds (all equal to scipy bit for bit)")
    hdr = (f"{'map':<22}{'size':>8}{'free':>6} | {'grid kernel':>21} | {'csr_dijkstra':>21} | {'scipy':>21} | "
           f"{'csr/grid (wall, CPU)':>20}")
    print(hdr)
    print("-" * len(hdr))
    for r in bench_grid(cases, repeat * 5):
        t = r["times"]
        print(f"{r['map']:<22}{r['size']:>8}{r['free']:>6} | {fmt(t['grid kernel'])} | {fmt(t['csr_dijkstra'])} | "
              f"{fmt(t['scipy'])} | {t['csr_dijkstra'][0] / t['grid kernel'][0]:8.2f}x "
              f"{t['csr_dijkstra'][2] / t['grid kernel'][2]:8.2f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
