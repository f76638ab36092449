"""Benchmark of the cost-to-go kernels: our Numba Dijkstra vs scipy and networkx, AM, compile times.

Run from the repository root (with the project's venv active)::

    python benchmarks/bench_fields.py            # full run (about a minute)
    python benchmarks/bench_fields.py --quick    # fewer repeats
    python benchmarks/bench_fields.py --smoke    # the smallest run: 1 repeat, no compile subprocesses (tests)

What is measured, side by side in one process on the same maps and goals
-------------------------------------------------------------------------
* **5-goal cost fields** on 49x49 and 100x100 maps (``49_high.map``, ``100_maze.map`` with the goals
  of a 5-candidate ``drl.GR`` problem, and a seeded random map of each size with 5 seeded goals in
  its largest component):

  - ``ours kernel``: ``planners.kernels.dijkstra_to_targets`` on the cached predecessor table;
  - ``ours API``: ``planners.cost_to_go`` (input validation and output allocation included);
  - ``scipy``: ``scipy.sparse.csgraph.dijkstra(csr, indices=goals)`` on a prebuilt CSR matrix of the
    reversed move graph (the build is not timed);
  - ``networkx``: ``single_source_dijkstra_path_length`` per goal on a prebuilt reversed ``DiGraph``.

  All after JIT warm-up; results are checked equal (to 1e-9) before timing.  Targets: ours >= 2x
  faster than scipy and >= 20x faster than networkx.
* **One AM path** (``planners.am.am_path``) on the 100x100 ``drl.GR`` problems with 5 candidates,
  with the field cache cleared before every call (fields included) and with the fields cached.
  Target: < 5 ms.
* **Masters & Sardina ds1–ds4 paths** (``planners.masters_sardina.ds_path``) on all 40 ``drl.GR``
  problems, the deception plan (rmp, target) computed once per problem and not timed; best of 3 per
  problem, then the median and the worst over the problems.  Target: worst < 1 s (this was once an
  assertion in the tests; speed belongs here).
* **First-call compile time** of the kernels, in a fresh subprocess with ``NUMBA_CACHE_DIR`` set to
  a new temporary directory (cold: Numba compiles), then again with the same directory (warm cache).

Timings are wall-clock (``time.perf_counter``), best-of-N and median, in milliseconds.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import networkx as nx
import numpy as np
import scipy
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components, dijkstra

import numba

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from dpp import GridMap, MapHeaderWarning, read_problems  # noqa: E402
from dpp.moves import move_costs  # noqa: E402
from planners import kernels as K  # noqa: E402
from planners import am_path, cost_to_go, problem_fields  # noqa: E402
from planners import fields as F  # noqa: E402

from dpp.drl import benchmark_dir  # noqa: E402

DRL = benchmark_dir()
DIAG = 1.414


def timeit(fn, repeat: int) -> tuple[float, float]:
    """(best, median) wall time of ``fn()`` in ms over ``repeat`` calls."""
    ts = np.empty(repeat)
    for i in range(repeat):
        t0 = time.perf_counter()
        fn()
        ts[i] = time.perf_counter() - t0
    return float(ts.min() * 1e3), float(np.median(ts) * 1e3)


def reversed_csr(grid: GridMap, diagonal_cost: float) -> csr_matrix:
    """CSR of the reversed move graph: an edge j -> i of cost c for every legal move i -> j."""
    nbr = grid.neighbours(8, False)
    rows, acts = np.nonzero(nbr >= 0)
    c = move_costs(diagonal_cost)[acts]
    return csr_matrix((c, (nbr[rows, acts], rows)), shape=(grid.n_cells, grid.n_cells))


def random_case(size: int, seed: int, density: float = 0.25):
    rng = np.random.default_rng(seed)
    grid = GridMap.from_passable(rng.random((size, size)) >= density, name=f"random{size}")
    _, labels = connected_components(reversed_csr(grid, DIAG), directed=True, connection="strong")
    free = np.flatnonzero(grid.passable.ravel())
    biggest = np.bincount(labels[free]).argmax()
    comp = free[labels[free] == biggest]
    goals = [grid.cell(int(i)) for i in rng.choice(comp, 5, replace=False)]
    return grid, goals


def drl_case(records, map_name: str):
    rec = next(r for r in records if r.map_name == map_name and r.problem.n_goals == 5)
    return rec.problem.grid, list(rec.problem.goals)


def bench_fields(cases, repeat: int) -> list[dict]:
    out = []
    costs = move_costs(DIAG)
    for label, grid, goals in cases:
        targets = np.array([grid.index(g) for g in goals], dtype=np.int64)
        pred = F._pred_table(grid, 8, False)
        buf = np.empty((len(goals), grid.n_cells))
        csr = reversed_csr(grid, DIAG)
        graph = nx.DiGraph()
        graph.add_nodes_from(range(grid.n_cells))
        coo = csr.tocoo()
        graph.add_weighted_edges_from(zip(coo.row.tolist(), coo.col.tolist(), coo.data.tolist()))

        def ours_kernel():
            K.dijkstra_to_targets(pred, costs, targets, buf)

        def ours_api():
            return cost_to_go(grid, goals, DIAG)

        def sp():
            return dijkstra(csr, directed=True, indices=targets)

        def nxd():
            return [nx.single_source_dijkstra_path_length(graph, int(t)) for t in targets]

        # Warm-up (JIT) and agreement check.
        ours = ours_api().reshape(len(goals), -1)
        ours_kernel()
        ref = sp()
        assert np.array_equal(np.isinf(ours), np.isinf(ref)) and np.allclose(ours[np.isfinite(ref)], ref[np.isfinite(ref)], rtol=0, atol=1e-9)
        assert np.array_equal(buf, ours)
        for gi, lengths in enumerate(nxd()):
            assert len(lengths) == int(np.isfinite(ours[gi]).sum())
            assert max(abs(ours[gi, v] - d) for v, d in lengths.items()) <= 1e-9
        row = {
            "map": label,
            "size": f"{grid.width}x{grid.height}",
            "free": int(grid.passable.sum()),
            "kernel": timeit(ours_kernel, repeat),
            "api": timeit(ours_api, repeat),
            "scipy": timeit(sp, repeat),
            "networkx": timeit(nxd, max(3, repeat // 10)),
        }
        out.append(row)
    return out


def bench_am(records, repeat: int) -> list[dict]:
    out = []
    for rec in records:
        p = rec.problem
        if p.grid.height != 100 or p.n_goals != 5:
            continue
        am_path(p)  # warm-up

        def with_fields():
            F._FIELD_CACHE.clear()
            return am_path(p)

        def cached():
            return am_path(p)

        full = timeit(with_fields, repeat)
        problem_fields(p)
        fast = timeit(cached, repeat)
        path = am_path(p)
        out.append({"row": rec.row, "map": rec.map_name, "steps": len(path), "full": full, "cached": fast})
    return out


def bench_ds(records, repeat: int) -> dict:
    from planners.masters_sardina import deception_plan, ds_path

    times = {k: [] for k in (1, 2, 3, 4)}
    for rec in records:
        plan = deception_plan(rec.problem)
        for k in times:
            ds_path(rec.problem, k, plan)  # warm-up
            times[k].append(timeit(lambda: ds_path(rec.problem, k, plan), repeat)[0])
    return {k: np.array(v) for k, v in times.items()}


_COMPILE_SCRIPT = r"""
import json, sys, time, warnings
t0 = time.perf_counter()
sys.path.insert(0, sys.argv[1])
from dpp import GridMap, Problem, Trajectory
from planners import am_path, cost_to_go, problem_fields
t_import = time.perf_counter() - t0
grid = GridMap.from_string(".....\n.T...\n.....")
p = Problem(grid, (0, 0), [(4, 2), (0, 2), (4, 0)], diagonal_cost=1.414)
steps = {}
def step(name, fn):
    t = time.perf_counter(); fn(); steps[name] = time.perf_counter() - t
step("cost_to_go (predecessor_table, dijkstra_to_targets)", lambda: cost_to_go(grid, [(4, 2)]))
step("am_path (am_walk)", lambda: am_path(p))
f = problem_fields(p)
step("q_values", lambda: f.q_values(0))
step("optimal_path (greedy_path)", lambda: f.optimal_path((0, 0), 0))
step("q_differences (q_differences_along)", lambda: f.q_differences(f.optimal_path((0, 0), 0)))
print(json.dumps({"import": t_import, "steps": steps, "total": time.perf_counter() - t0}))
"""


def bench_compile() -> dict:
    res = {}
    with tempfile.TemporaryDirectory(prefix="numba-cache-") as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        for label in ("cold", "warm"):
            t0 = time.perf_counter()
            cp = subprocess.run(
                [sys.executable, "-c", _COMPILE_SCRIPT, str(ROOT)], env=env, capture_output=True, text=True, check=True
            )
            wall = time.perf_counter() - t0
            r = json.loads(cp.stdout.strip().splitlines()[-1])
            r["wall"] = wall
            res[label] = r
        res["cache_files"] = sum(len(fs) for _, _, fs in os.walk(cache))
    return res


def fmt(t: tuple[float, float]) -> str:
    return f"{t[0]:8.3f} / {t[1]:8.3f}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=100, help="timed calls per measurement (networkx: a tenth)")
    ap.add_argument("--quick", action="store_true", help="20 repeats")
    ap.add_argument("--no-compile", action="store_true", help="skip the compile-time subprocesses")
    ap.add_argument("--smoke", action="store_true",
                    help="the smallest run (1 repeat, no compile subprocesses): checks the script works, times nothing")
    args = ap.parse_args(argv)
    if args.smoke:
        args.repeat, args.quick, args.no_compile = 1, False, True
    repeat = 20 if args.quick else args.repeat

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MapHeaderWarning)
        records = read_problems(DRL / "drl.GR", diagonal_cost=DIAG)
    print(
        f"python {platform.python_version()}, numpy {np.__version__}, scipy {scipy.__version__}, "
        f"networkx {nx.__version__}, numba {numba.__version__}; {platform.processor() or platform.machine()}, "
        f"{os.cpu_count()} CPUs; diagonal cost {DIAG}; repeat {repeat}"
    )
    cases = []
    for size, map_name, seed in [(49, "49_high", 49), (100, "100_maze", 100)]:
        g, goals = drl_case(records, map_name)
        cases.append((map_name, g, goals))
        g, goals = random_case(size, seed)
        cases.append((f"random{size} (seed {seed}, 25% blocked)", g, goals))

    print("\n5-goal cost-to-go fields, ms, best / median (networkx: best of a tenth as many runs)")
    hdr = f"{'map':<32}{'size':>8}{'free':>6} | {'ours kernel':>19} | {'ours API':>19} | {'scipy':>19} | {'networkx':>19} | {'scipy/ours':>10} {'nx/ours':>8}"
    print(hdr)
    print("-" * len(hdr))
    rows = bench_fields(cases, repeat)
    worst_sp = worst_nx = np.inf
    for r in rows:
        sp_ratio = r["scipy"][0] / r["api"][0]
        nx_ratio = r["networkx"][0] / r["api"][0]
        worst_sp, worst_nx = min(worst_sp, sp_ratio), min(worst_nx, nx_ratio)
        print(
            f"{r['map']:<32}{r['size']:>8}{r['free']:>6} | {fmt(r['kernel'])} | {fmt(r['api'])} | {fmt(r['scipy'])} | "
            f"{fmt(r['networkx'])} | {sp_ratio:9.2f}x {nx_ratio:7.1f}x"
        )
    kernel_sp = min(r["scipy"][0] / r["kernel"][0] for r in rows)
    print(
        f"ratios use best times and 'ours API' (kernel alone: scipy/ours >= {kernel_sp:.2f}x). "
        f"Worst scipy/ours {worst_sp:.2f}x (target >= 2x: {'met' if worst_sp >= 2 else 'MISSED'}), "
        f"worst networkx/ours {worst_nx:.1f}x (target >= 20x: {'met' if worst_nx >= 20 else 'MISSED'})"
    )

    print("\nOne AM path (am_path) on the 100x100 drl.GR problems with 5 candidates, ms, best / median")
    hdr = f"{'row':>4} {'map':<12}{'steps':>6} | {'fields included':>19} | {'fields cached':>19}"
    print(hdr)
    print("-" * len(hdr))
    am = bench_am(records, repeat)
    for r in am:
        print(f"{r['row']:>4} {r['map']:<12}{r['steps']:>6} | {fmt(r['full'])} | {fmt(r['cached'])}")
    worst_full = max(r["full"][1] for r in am)
    worst_cached = max(r["cached"][1] for r in am)
    print(
        f"worst median: {worst_full:.3f} ms with fields, {worst_cached:.3f} ms cached "
        f"(target < 5 ms: {'met' if worst_full < 5 else 'MISSED'} / {'met' if worst_cached < 5 else 'MISSED'})"
    )

    print("\nMasters & Sardina paths (ds_path, plan precomputed) on the 40 drl.GR problems, ms, best of 3 per problem")
    hdr = f"{'strategy':<10}{'median':>10}{'worst':>10}"
    print(hdr)
    print("-" * len(hdr))
    ds = bench_ds(records, 3)
    for k, t in ds.items():
        print(f"{'ds' + str(k):<10}{np.median(t):10.3f}{t.max():10.3f}")
    worst_ds = max(t.max() for t in ds.values())
    print(f"worst {worst_ds:.3f} ms (target < 1000 ms: {'met' if worst_ds < 1000 else 'MISSED'})")

    if not args.no_compile:
        print("\nFirst calls in a fresh process, NUMBA_CACHE_DIR = a new temporary directory, seconds")
        c = bench_compile()
        names = list(c["cold"]["steps"])
        print(f"{'':<52}{'cold cache':>12}{'warm cache':>12}")
        print(f"{'import dpp, planners':<52}{c['cold']['import']:12.3f}{c['warm']['import']:12.3f}")
        for n in names:
            print(f"{n:<52}{c['cold']['steps'][n]:12.3f}{c['warm']['steps'][n]:12.3f}")
        cold_k = sum(c["cold"]["steps"].values())
        warm_k = sum(c["warm"]["steps"].values())
        print(f"{'all first calls':<52}{cold_k:12.3f}{warm_k:12.3f}")
        print(f"{'subprocess wall time (interpreter start included)':<52}{c['cold']['wall']:12.3f}{c['warm']['wall']:12.3f}")
        print(f"({c['cache_files']} files in the Numba cache after the cold run)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
