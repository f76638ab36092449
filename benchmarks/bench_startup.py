"""Start-up costs, the old way against the new way, each measured in a fresh Python process.

Run from the repository root (with the project's venv active)::

    python benchmarks/bench_startup.py             # 1-2 minutes (every case starts a fresh interpreter)
    python benchmarks/bench_startup.py --repeat 3  # 3 fresh processes per case, the best and the median reported
    python benchmarks/bench_startup.py --only rdpp --repeat 5 --rdpp-episodes 1,400   # the dynamo import on a real run
    python benchmarks/bench_startup.py --only observer,rdpp --rdpp-cache ~/.cache/dpp
    python benchmarks/bench_startup.py --smoke     # the smallest run (tests/test_benchmarks.py)

What is measured
----------------
* **Problem validation of a 512 × 512 map** (seeded, 25 % blocked, start and 5 goals in the largest
  region), wall time in ms of the first call in the process (imports the check needs included) and
  the best of 5 further calls on fresh ``GridMap`` objects (nothing cached):

  - ``Python loop``: a breadth-first search over the cells in plain Python (``collections.deque``,
    the move rules written out), the naive baseline;
  - ``old (move graph + BFS)``: what ``Problem()`` did before: the 8-move neighbour table, a CSR
    matrix of it and ``scipy.sparse.csgraph.breadth_first_order``;
  - ``new (Problem())``: ``dpp.Problem`` now (``scipy.ndimage.label`` regions on water-free maps);
  - for scale, the five cost-to-go fields of the problem (``planners.fields.problem_fields``).

  The three checks are first verified to agree (every goal reachable; a walled-off goal refused).
* **The learned observer's optimiser.**  Building or stepping any ``torch.optim`` optimiser imports
  ``torch._dynamo`` (torch 2.x decorates ``Optimizer.add_param_group``, ``load_state_dict`` and ``step``
  with it, whatever ``foreach`` / ``fused`` say).  The observer builds its optimiser on the first update,
  so one that only predicts never imports it.  Per case: the seconds to build an ``LSTMObserver`` (or
  load a saved, once-updated one) and predict once, whether ``torch._dynamo`` is imported then, the
  seconds of the first online update, and the total:

  - ``optimiser at construction`` / ``at load``: built with the observer (forced here);
  - ``optimiser on first update``: ``LSTMObserver`` as it is.

* **An ``rdpp`` run.**  ``python -m dpp rdpp --problem standard-49 --method am --episodes K --observer
  lstm --cache-dir D`` in a fresh process, the observer already pretrained and cached in D by a first run:
  wall seconds from starting the process to its end, as it is and with ``torch._dynamo`` imported first,
  interleaved, and the ``import torch._dynamo`` alone: what the observer's first update costs a process
  that builds no other ``torch.optim`` optimiser (the question behind dropping ``observers/optim.py``, a
  dynamo-free copy of torch's Adam and SGD: docs/design.md).  The first run (pretraining, a minute or
  more) is made once, unless ``--rdpp-cache D`` names a cache that holds the observer already.

Interpreter start and ``import torch`` are outside the observer cases' timed spans (printed
separately); the ``rdpp`` case times the whole process.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

_MAP = r"""
import numpy as np
from dpp import GridMap
def make_grid():
    rng = np.random.default_rng(512)
    free = rng.random((512, 512)) >= 0.25
    free[0, :] = free[-1, :] = free[:, 0] = free[:, -1] = True  # a free ring: one large region
    return GridMap.from_passable(free, "random512")
START = (0, 0)
GOALS = [(511, 511), (0, 511), (511, 0), (256, 0), (0, 256)]
"""

_VALIDATION = r"""
import json, sys, time
t0 = time.perf_counter()
sys.path.insert(0, sys.argv[1])
METHOD = sys.argv[2]
import numpy as np
from dpp import GridMap
t_import = time.perf_counter() - t0
exec(open(sys.argv[3]).read())

def python_loop(grid, start, goals):
    from collections import deque
    t = grid.terrain.tolist()
    h, w = grid.height, grid.width
    moves = [(-1, -1), (0, -1), (1, -1), (1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0)]
    seen = [[False] * w for _ in range(h)]
    seen[start[1]][start[0]] = True
    todo = deque([start])
    while todo:
        x, y = todo.popleft()
        for dx, dy in moves:
            u, v = x + dx, y + dy
            if not (0 <= u < w and 0 <= v < h) or seen[v][u] or t[v][u] == 1:
                continue
            if t[v][u] == 2 and t[y][x] != 2:
                continue  # water only from water
            if dx and dy and (t[y][u] == 1 or t[v][x] == 1):
                continue  # no corner cutting
            seen[v][u] = True
            todo.append((u, v))
    return all(seen[g[1]][g[0]] for g in goals)

def old_graph_bfs(grid, start, goals):
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import breadth_first_order
    nbr = grid.neighbours(8, False)
    rows, acts = np.nonzero(nbr >= 0)
    graph = csr_matrix((np.ones(rows.size, dtype=np.int8), (rows, nbr[rows, acts])), shape=(grid.n_cells,) * 2)
    order = breadth_first_order(graph, grid.index(start), directed=True, return_predecessors=False)
    mask = np.zeros(grid.n_cells, dtype=bool)
    mask[order] = True
    return all(mask[grid.index(g)] for g in goals)

def new_problem(grid, start, goals):
    from dpp import Problem, UnreachableGoalError
    try:
        Problem(grid, start, goals)
        return True
    except UnreachableGoalError:
        return False

def fields(grid, start, goals):
    from planners.fields import CostFields
    CostFields.compute(grid, goals, 2 ** 0.5)
    return True

fn = {"loop": python_loop, "old": old_graph_bfs, "new": new_problem, "fields": fields}[METHOD]
grid = make_grid()
t = time.perf_counter(); ok = fn(grid, START, GOALS); first = time.perf_counter() - t
best = float("inf")
for _ in range(5):
    g = make_grid()
    t = time.perf_counter(); fn(g, START, GOALS); best = min(best, time.perf_counter() - t)
walled = np.array(grid.passable)
walled[300:305, :] = False  # cut the map in two: the goals in the bottom row are now unreachable
wall_ok = fn(GridMap.from_passable(walled, "cut"), START, GOALS) if METHOD != "fields" else False
print(json.dumps({"import": t_import, "first": first, "best": best, "ok": ok, "walled_ok": wall_ok}))
"""

_OPTIMISER = r"""
import json, sys, time
sys.path.insert(0, sys.argv[1])
CASE, FILE = sys.argv[2], sys.argv[3]
t0 = time.perf_counter()
import torch
t_torch = time.perf_counter() - t0
torch.set_num_threads(1)
from dpp import GridMap, Problem, Trajectory
from observers.lstm import LSTMObserver, LSTMObserverConfig
p = Problem(GridMap.from_string("......\n..TT..\n......\n......"), (0, 3), [(5, 0), (0, 0), (5, 3)])
walk = Trajectory.from_cells([(0, 3), (1, 3), (2, 3), (3, 2), (4, 1), (5, 0)])
cfg = LSTMObserverConfig()
if CASE == "save":
    obs = LSTMObserver(p, cfg)
    obs.update(walk, 0)
    obs.save(FILE)
    print(json.dumps({}))
    raise SystemExit
KIND = CASE.split("-")[-1]  # eager: the optimiser built with the observer; lazy: on the first update (now)
t = time.perf_counter()
obs = LSTMObserver.load(FILE, p) if CASE.startswith("load") else LSTMObserver(p, cfg)
if KIND == "eager":
    obs.optimizer  # builds it (and loads a loaded state into it)
obs.posterior(walk)
ready = time.perf_counter() - t
dynamo = "torch._dynamo" in sys.modules
t = time.perf_counter()
obs.update(walk, 0)
update = time.perf_counter() - t
print(json.dumps({"torch": t_torch, "ready": ready, "dynamo": dynamo, "update": update,
                  "total": ready + update, "dynamo_after": "torch._dynamo" in sys.modules,
                  "optimizer": type(obs.optimizer).__module__ + "." + type(obs.optimizer).__name__}))
"""

# An rdpp run in a fresh process; "dynamo" imports torch._dynamo first (as any process that builds a
# torch.optim optimiser does), "plain" runs the command as it is.
_RDPP = r"""
import sys
sys.path.insert(0, sys.argv[1])
if sys.argv[2] == "dynamo":
    import torch._dynamo
from dpp.cli import main
raise SystemExit(main(sys.argv[3:]))
"""

# The import of torch._dynamo alone, after import torch, in a fresh process.
_DYNAMO = r"""
import json, time
import torch
t = time.perf_counter()
import torch._dynamo
print(json.dumps({"total": time.perf_counter() - t}))
"""


def _run(script: str, *args: str) -> dict:
    cp = subprocess.run([sys.executable, "-c", script, str(ROOT), *args], capture_output=True, text=True,
                        env={**os.environ, "PYTHONPATH": str(ROOT)})
    if cp.returncode:
        raise SystemExit(f"benchmark subprocess failed:\n{cp.stderr}")
    return json.loads(cp.stdout.strip().splitlines()[-1])


def _best(script: str, repeat: int, *args: str) -> dict:
    """The run with the smallest first-call time (or total) of ``repeat`` fresh processes, with the median
    of that time over the processes as ``median``."""
    runs = [_run(script, *args) for _ in range(repeat)]
    key = "first" if "first" in runs[0] else "total"
    return {**min(runs, key=lambda r: r[key]), "median": statistics.median(r[key] for r in runs)}


def _rdpp_seconds(mode: str, cache: Path, out: Path, episodes: int = 1, observer: str = "lstm") -> float:
    """Wall seconds of one fresh ``python -m dpp rdpp ... --episodes K`` process (``mode``: dynamo / plain)."""
    argv = ["rdpp", "--problem", "standard-49", "--method", "am", "--episodes", str(episodes), "--observer", observer,
            "--cache-dir", str(cache), "--quiet", "--fresh", "--out", str(out)]
    t = time.perf_counter()
    cp = subprocess.run([sys.executable, "-c", _RDPP, str(ROOT), mode, *argv], capture_output=True, text=True,
                        env={**os.environ, "PYTHONPATH": str(ROOT)})
    wall = time.perf_counter() - t
    if cp.returncode:
        raise SystemExit(f"rdpp run failed:\n{cp.stderr}")
    return wall


SECTIONS = ("validation", "observer", "rdpp")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=1, help="fresh processes per case; the best is reported (default 1)")
    ap.add_argument("--only", default=",".join(SECTIONS), help=f"comma-separated sections to run (default {','.join(SECTIONS)})")
    ap.add_argument("--rdpp-cache", type=Path, default=None, metavar="DIR",
                    help="observer cache of the rdpp case (default: a temporary folder, filled by a first run)")
    ap.add_argument("--smoke", action="store_true",
                    help="the smallest run (two validation cases, two observer cases, the rdpp case with the small "
                         "lstm-quick observer): checks the script works; its numbers are not the benchmark's")
    ap.add_argument("--rdpp-episodes", default="1", metavar="K,K",
                    help="episodes of the timed rdpp runs, e.g. 1,400 (default 1: the start-up alone; 400: a real run)")
    args = ap.parse_args(argv)
    if args.smoke:
        args.repeat, args.only, args.rdpp_episodes = 1, ",".join(SECTIONS), "1"
    only = set(args.only.split(","))
    if not only <= set(SECTIONS):
        ap.error(f"--only takes {', '.join(SECTIONS)}, got {args.only!r}")
    import numpy
    import scipy
    import torch

    print(f"python {platform.python_version()}, numpy {numpy.__version__}, scipy {scipy.__version__}, "
          f"torch {torch.__version__}; {os.cpu_count()} CPUs; {args.repeat} fresh process(es) per case")
    with tempfile.TemporaryDirectory(prefix="bench-startup-") as tmp:
        if "validation" in only:
            map_file = Path(tmp) / "map.py"
            map_file.write_text(_MAP)
            print("\nProblem validation of a 512 x 512 map (5 goals), ms; fresh process per row")
            hdr = f"{'check':<28}{'first call':>12}{'best of 5':>11}  {'agrees':>6}{'median first':>14}"
            print(hdr)
            print("-" * len(hdr))
            rows = {}
            for method, label in (("loop", "Python loop (naive)"), ("old", "old (move graph + BFS)"),
                                  ("new", "new (Problem())"), ("fields", "five cost fields (scale)")):
                if args.smoke and method in ("loop", "fields"):
                    continue
                r = _best(_VALIDATION, args.repeat, method, str(map_file))
                rows[method] = r
                agrees = "" if method == "fields" else ("yes" if r["ok"] and not r["walled_ok"] else "NO")
                print(f"{label:<28}{r['first'] * 1e3:12.1f}{r['best'] * 1e3:11.1f}  {agrees:>6}{r['median'] * 1e3:14.1f}")
            print(f"new / old: first call {rows['new']['first'] / rows['old']['first']:.2f}x, "
                  f"repeated {rows['new']['best'] / rows['old']['best']:.3f}x "
                  f"(first calls include importing scipy.ndimage / scipy.sparse.csgraph)")

        if "observer" in only:
            obs_file = str(Path(tmp) / "obs.pt")
            _run(_OPTIMISER, "save", obs_file)
            print("\nLearned observer: build (or load) + one prediction, then the first online update; seconds")
            hdr = f"{'case':<40}{'build+predict':>14}{'torch._dynamo':>15}{'first update':>14}{'total':>8}{'median':>8}"
            print(hdr)
            print("-" * len(hdr))
            cases = (("build-eager", "build: optimiser at construction"), ("build-lazy", "build: optimiser on first update (now)"),
                     ("load-eager", "load: optimiser at load"), ("load-lazy", "load: optimiser on first update (now)"))
            res = {}
            for case, label in cases:
                if args.smoke and case not in ("build-eager", "load-lazy"):
                    continue
                r = _best(_OPTIMISER, args.repeat, case, obs_file)
                res[case] = r
                print(f"{label:<40}{r['ready']:14.3f}{'imported' if r['dynamo'] else 'not imported':>15}"
                      f"{r['update']:14.3f}{r['total']:8.3f}{r['median']:8.3f}")
            print(f"(import torch, not timed above: {min(r['torch'] for r in res.values()):.2f} s; torch._dynamo imported "
                  f"by the end: " + ", ".join(f"{c} {'yes' if r['dynamo_after'] else 'no'}" for c, r in res.items()) + ")")

        if "rdpp" in only:
            cache = args.rdpp_cache or Path(tmp) / "cache"
            out = Path(tmp) / "run.jsonl"
            observer = "lstm-quick" if args.smoke else "lstm"
            t = time.perf_counter()
            _rdpp_seconds("plain", cache, out, 1, observer)  # the first run: pretrains the observer unless cached already
            print(f"\nA 'python -m dpp rdpp --problem standard-49 --method am --episodes K --observer {observer} "
                  f"--cache-dir D' after a first run cached the observer ({time.perf_counter() - t:.1f} s); wall seconds "
                  f"of the fresh process, start to the last record written; load average {os.getloadavg()[0]:.1f}")
            for k in (int(v) for v in args.rdpp_episodes.split(",")):
                walls = {"dynamo": [], "plain": []}
                for _ in range(args.repeat):  # interleaved: the machine's load drifts
                    for mode in walls:
                        walls[mode].append(_rdpp_seconds(mode, cache, out, k, observer))
                for mode, label in (("dynamo", "torch._dynamo imported first"), ("plain", "as it is")):
                    w = walls[mode]
                    print(f"K = {k:<4} {label:<27} median {statistics.median(w):6.2f}  best {min(w):6.2f}   all "
                          + " ".join(f"{x:.2f}" for x in w))
                extra = [a - b for a, b in zip(walls["dynamo"], walls["plain"])]
                print(f"K = {k:<4} the torch._dynamo import, paired by repeat: median {statistics.median(extra):.2f} s, "
                      f"{statistics.median(extra) / statistics.median(walls['plain']) * 100:.0f} % of the median run; "
                      f"load average now {os.getloadavg()[0]:.1f}")
            dyn = [_run(_DYNAMO)["total"] for _ in range(args.repeat)]
            print(f"'import torch._dynamo' after 'import torch' in a fresh process: median {statistics.median(dyn):.2f} s "
                  f"(all " + " ".join(f"{x:.2f}" for x in dyn) + ")")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
