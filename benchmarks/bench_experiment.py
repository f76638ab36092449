"""Wall time of the experiment runner against the number of workers: measured, and projected.

Run from the repository root (with the project's venv active)::

    python benchmarks/bench_experiment.py                      # measure a small grid, 1 and 2 workers (~3 min)
    python benchmarks/bench_experiment.py --workers 1,2,4      # on a machine with 4 cores
    python benchmarks/bench_experiment.py --smoke              # the smallest run (tests/test_benchmarks.py)
    python benchmarks/bench_experiment.py --skip-measure --project out/reproduce-paper/experiments/drl-49 \\
        out/reproduce-paper/experiments/drl-100 --seeds 20      # project the paper grid from finished runs

What is measured
----------------
**Measured scaling.**  One small grid (``--suite``, default ``drl-49`` restricted to ``drl-13`` and
``drl-21``; methods honest, AM, DEAM, naive, DeMP; 2 seeds; 40 episodes; the small learned observer
``lstm-quick``) run from scratch in a fresh folder once per executor: in this process (``workers=0``),
local process pools of each ``--workers`` count, and a real Dask ``LocalCluster`` with two one-thread
worker processes.  Printed per executor: wall seconds of :func:`dpp.game.experiment.run_experiment`
(pretraining included), the summed task times (CPU seconds of every pretraining and run task, from
``index.json``), the speed-up over one worker and the parallel efficiency (speed-up / workers).  Every
executor must give the same summary (the runs are seeded; the executor only decides where they run):
the script checks it before printing.

**Projection.**  The runner submits one pretraining task per (problem, seed) observer first and the
runs of a (problem, seed) when its observer is ready; workers take tasks first come, first served.
``--project DIR ...`` reads the task durations of finished experiments (``index.json``: every run's
and every pretraining's CPU seconds; runs written before CPU times were recorded give wall seconds, an
observer whose pretraining was not recorded takes the mean of its problem's recorded ones, else
``--pretrain-s``), replays that schedule for W workers (an event simulation of the same queue; one
stage per folder in the order given, as ``reproduce.py`` runs its experiments one after the other with
one observer cache, so an observer is pretrained in the first stage that needs it) and prints the
projected wall time, speed-up and efficiency for W = 1, 2, 4, ..., 64.  ``--seeds N`` projects a grid of N seeds per problem by reusing the measured
seeds' task durations in turn (seed s takes the durations of measured seed s mod n).  A projection,
not a measurement: it assumes every worker runs as fast as the measured ones (no memory-bandwidth or
start-up contention) and ignores the runner's own few seconds.

The machine this ran on is printed with its load average before and after; compare numbers only
within one run.
"""

from __future__ import annotations

import argparse
import heapq
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def _summary_key(summary: dict) -> str:
    """The part of a summary that must not depend on the executor (its numbers, not its timings)."""
    keep = {k: summary[k] for k in ("methods", "initial_condition") if k in summary}
    return json.dumps(keep, sort_keys=True, default=str)


def _task_s(entry: dict) -> float:
    """A task's seconds from its ``index.json`` entry: CPU time, or wall time in folders written before
    CPU times were recorded."""
    return float(entry.get("cpu_s") or entry.get("wall_s") or 0.0)


def _task_seconds(out: Path) -> tuple[float, int]:
    from dpp.game.experiment import read_experiment

    exp = read_experiment(out)
    tasks = [_task_s(e) for e in exp["index"].values() if e.get("status") == "finished"]
    tasks += [_task_s(e) for e in exp["pretrainings"].values()]
    return float(sum(tasks)), len(tasks)


def measure(suite: str, problems: list[str], methods: list[str], seeds: int, episodes: int, worker_counts: list[int],
            dask: bool, keep: Path | None = None) -> list[dict]:
    """Run the grid once per executor; ``keep``: write the first executor's folder there (kept)."""
    from dpp.game.experiment import ExperimentConfig, run_experiment

    config = ExperimentConfig(observer="lstm-quick")
    cases: list[tuple[str, dict]] = [("this process (workers=0)", {"workers": 0})]
    cases += [(f"local pool, {w} worker{'s' if w != 1 else ''}", {"workers": w}) for w in worker_counts]
    if dask:
        cases.append(("Dask LocalCluster, 2 workers", {"dask": 2}))
    rows, reference = [], None
    for name, kw in cases:
        with tempfile.TemporaryDirectory(prefix="bench-exp-") as tmp:
            out = keep if keep is not None and not rows else Path(tmp) / "exp"
            cluster = client = None
            if "dask" in kw:
                from dask.distributed import Client, LocalCluster

                cluster = LocalCluster(n_workers=kw["dask"], threads_per_worker=1, processes=True,
                                       dashboard_address=None)
                client = Client(cluster)
                run_kw = {"scheduler": client}
                workers = kw["dask"]
            else:
                run_kw = {"workers": kw["workers"]}
                workers = max(1, kw["workers"])
            try:
                t0 = time.perf_counter()
                res = run_experiment(suite, methods, seeds, episodes, out, problems=problems, config=config,
                                     log=lambda _m: None, **run_kw)
                wall = time.perf_counter() - t0
            finally:
                if client is not None:
                    client.close()
                    cluster.close()
            if res.runs_failed:
                raise SystemExit(f"{name}: runs failed: {res.runs_failed}")
            key = _summary_key(res.summary)
            if reference is None:
                reference = key
            elif key != reference:
                raise SystemExit(f"{name}: the summary differs from the first executor's: results must not depend on it")
            task_s, tasks = _task_seconds(out)
            rows.append({"executor": name, "workers": workers, "wall_s": wall, "task_s": task_s, "tasks": tasks})
        print(f"  {name}: {rows[-1]['wall_s']:.1f} s", file=sys.stderr, flush=True)
    base = next((r["wall_s"] for r in rows if r["executor"].startswith("local pool, 1 ")), rows[0]["wall_s"])
    for r in rows:
        r["speedup"] = base / r["wall_s"]
        r["efficiency"] = r["speedup"] / r["workers"]
    return rows


# -- projection ------------------------------------------------------------------------------------
def read_tasks(dirs: list[Path], pretrain_s: float | None) -> tuple[list[dict], dict, list[int]]:
    """The measured tasks of finished experiment folders.

    Returns ``(groups, pretrain, seeds)``: ``groups`` one entry ``{"folder", "problem", "seed", "runs":
    [seconds ...]}`` per (folder, problem, seed) with finished runs; ``pretrain`` ``(problem, seed) ->
    seconds`` of its observer's pretraining — recorded in any folder's ``index.json``, else the mean of
    the problem's recorded pretrainings, else ``pretrain_s``; ``seeds`` the seeds seen.
    """
    from dpp.game.experiment import RunSpec, read_experiment

    groups: dict[tuple, dict] = {}
    recorded: dict[tuple[str, int], float] = {}
    for d in dirs:
        exp = read_experiment(d)
        for v in exp["pretrainings"].values():
            recorded[(v["problem"], int(v["seed"]))] = _task_s(v)
        for run_id, e in exp["index"].items():
            if e.get("status") != "finished":
                continue
            spec = RunSpec.from_run_id(run_id)
            g = groups.setdefault((str(d), spec.problem, spec.seed), {"folder": str(d), "problem": spec.problem,
                                                                      "seed": spec.seed, "runs": []})
            g["runs"].append(_task_s(e))
    per_problem: dict[str, list[float]] = {}
    for (problem, _seed), t in recorded.items():
        per_problem.setdefault(problem, []).append(t)
    pretrain: dict[tuple[str, int], float] = {}
    for g in groups.values():
        key = (g["problem"], g["seed"])
        if key in recorded:
            pretrain[key] = recorded[key]
        elif g["problem"] in per_problem:
            pretrain[key] = float(np.mean(per_problem[g["problem"]]))
        elif pretrain_s is not None:
            pretrain[key] = pretrain_s
        else:
            raise SystemExit(f"no pretraining time recorded for {g['problem']} (a folder written before they were "
                             "recorded); give --pretrain-s SECONDS")
    return list(groups.values()), pretrain, sorted({g["seed"] for g in groups.values()})


def stages(groups: list[dict], pretrain: dict, dirs: list[Path]) -> list[list[dict]]:
    """One stage per folder, in the order given (``reproduce.py`` runs its experiments one after the other,
    all sharing one observer cache): a (problem, seed) observer is pretrained in the first stage that
    needs it and found in the cache (0 s) later."""
    seen: set[tuple[str, int]] = set()
    out = []
    for d in dirs:
        stage = []
        for g in (g for g in groups if g["folder"] == str(d)):
            key = (g["problem"], g["seed"])
            stage.append({**g, "pretrain_s": 0.0 if key in seen else pretrain[key]})
            seen.add(key)
        out.append(stage)
    return out


def simulate(groups: list[dict], workers: int) -> float:
    """Wall seconds of the runner's schedule on ``workers`` workers: every pretraining task queued first
    (in order), a group's runs appended to the queue the instant its pretraining ends, a worker taking
    the head of the queue the instant it is free."""
    from collections import deque

    queue: deque = deque(("pretrain", i, g["pretrain_s"]) for i, g in enumerate(groups))
    idle = workers
    now, t_end = 0.0, 0.0
    running: list[tuple[float, int, str, int]] = []  # (finish, seq, kind, group)
    seq = 0
    while queue or running:
        while idle and queue:
            kind, i, seconds = queue.popleft()
            heapq.heappush(running, (now + seconds, seq, kind, i))
            seq += 1
            idle -= 1
        now, _, kind, i = heapq.heappop(running)
        idle += 1
        t_end = max(t_end, now)
        if kind == "pretrain":
            queue.extend(("run", i, s) for s in groups[i]["runs"])
    return t_end


def replicate(groups: list[dict], measured_seeds: list[int], seeds: int) -> list[dict]:
    """A grid of ``seeds`` seeds per (folder, problem), seed s taking measured seed s mod n's durations
    (and its pretraining key, so that a replicated observer is still pretrained once)."""
    if seeds <= 0:
        return groups
    by: dict[tuple, dict] = {}
    for g in groups:
        by.setdefault((g["folder"], g["problem"]), {})[g["seed"]] = g
    out = []
    n = len(measured_seeds)
    for per_seed in by.values():
        for s in range(seeds):
            src = per_seed.get(measured_seeds[s % n]) or next(iter(per_seed.values()))
            out.append({**src, "seed": s, "source_seed": src["seed"]})
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--suite", default="drl-49")
    parser.add_argument("--problems", default="drl-13,drl-21")
    parser.add_argument("--methods", default="honest,am,deam,naive,demp")
    parser.add_argument("--seeds-measure", type=int, default=2, metavar="N", help="seeds of the measured grid")
    parser.add_argument("--episodes", type=int, default=40)
    parser.add_argument("--workers", default="1,2", metavar="W,W", help="local pool sizes to measure")
    parser.add_argument("--no-dask", action="store_true", help="leave out the Dask LocalCluster")
    parser.add_argument("--skip-measure", action="store_true")
    parser.add_argument("--project", nargs="*", default=[], metavar="DIR", help="finished experiment folders")
    parser.add_argument("--seeds", type=int, default=0, metavar="N", help="project a grid of N seeds (0: as measured)")
    parser.add_argument("--pretrain-s", type=float, metavar="S",
                        help="pretraining seconds for groups whose folder did not record them")
    parser.add_argument("--json", metavar="FILE", help="also write the numbers as JSON")
    parser.add_argument("--smoke", action="store_true",
                        help="the smallest run (drl-13, honest and AM, 1 seed, 2 episodes, in this process and on a "
                             "one-worker pool, then projected from that folder): checks the script works, times nothing")
    args = parser.parse_args(argv)
    smoke_dir = None
    if args.smoke:
        args.problems, args.methods, args.seeds_measure, args.episodes = "drl-13", "honest,am", 1, 2
        args.workers, args.no_dask, args.skip_measure = "1", True, False
        smoke_dir = Path(tempfile.mkdtemp(prefix="bench-exp-smoke-")) / "exp"
        args.project = [str(smoke_dir)]

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    load0 = os.getloadavg()
    print(f"# machine: {len(os.sched_getaffinity(0))} cores, load average {load0[0]:.2f} at the start")
    result: dict = {"cores": len(os.sched_getaffinity(0)), "load_start": list(load0)}
    if not args.skip_measure:
        import torch

        torch.set_num_threads(1)
        problems = [p for p in args.problems.split(",") if p]
        rows = measure(args.suite, problems, args.methods.split(","), args.seeds_measure, args.episodes,
                       [int(w) for w in args.workers.split(",") if w], not args.no_dask, smoke_dir)
        print(f"\n## measured: {args.suite} ({', '.join(problems)}), {args.methods}, {args.seeds_measure} seeds, "
              f"{args.episodes} episodes, observer lstm-quick; identical summaries on every executor\n")
        print("| executor | wall (s) | task CPU (s) | tasks | speed-up vs 1 worker | efficiency |")
        print("|---|---|---|---|---|---|")
        for r in rows:
            print(f"| {r['executor']} | {r['wall_s']:.1f} | {r['task_s']:.1f} | {r['tasks']} | {r['speedup']:.2f} | "
                  f"{r['efficiency']:.2f} |")
        result["measured"] = rows
    if args.project:
        dirs = [Path(d) for d in args.project]
        groups, pretrain, seeds = read_tasks(dirs, args.pretrain_s)
        grid = replicate(groups, seeds, args.seeds)
        # a replicated seed's observer costs what its source seed's did
        cost = {(g["problem"], g["seed"]): pretrain[(g["problem"], g.get("source_seed", g["seed"]))] for g in grid}
        plan = stages(grid, cost, dirs)
        n_runs = sum(len(g["runs"]) for st in plan for g in st)
        n_obs = sum(1 for st in plan for g in st if g["pretrain_s"] > 0)
        total = sum(g["pretrain_s"] + sum(g["runs"]) for st in plan for g in st)
        print(f"\n## projected: {', '.join(args.project)} (one stage each, in this order); {n_obs} observers "
              f"pretrained, {n_runs} runs ({args.seeds or len(seeds)} seeds; measured seeds {seeds}); task time "
              f"{total / 3600:.2f} h in all\n")
        print("| workers | projected wall | speed-up | efficiency |")
        print("|---|---|---|---|")
        proj = []
        t1 = sum(simulate(st, 1) for st in plan)  # = the summed task time
        for w in (1, 2, 4, 8, 16, 32, 64):
            t = sum(simulate(st, w) for st in plan)
            proj.append({"workers": w, "wall_s": t, "speedup": t1 / t, "efficiency": t1 / t / w})
            print(f"| {w} | {t / 60:.1f} min | {t1 / t:.2f} | {t1 / t / w:.2f} |")
        result["projected"] = {"folders": args.project, "seeds": args.seeds or len(seeds), "runs": n_runs,
                               "observers": n_obs, "task_s": total, "rows": proj}
    load1 = os.getloadavg()
    print(f"\n# load average {load1[0]:.2f} at the end")
    result["load_end"] = list(load1)
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=1) + "\n")
    if smoke_dir is not None:
        shutil.rmtree(smoke_dir.parent, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
