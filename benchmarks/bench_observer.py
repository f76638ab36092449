"""Benchmarks of the learned observer (one CPU thread).

    python benchmarks/bench_observer.py            # everything (about a minute or two)
    python benchmarks/bench_observer.py --no-tables
    python benchmarks/bench_observer.py --smoke    # the smallest run (seconds; tests/test_benchmarks.py)

Prints
------
1. Pretraining time on ``standard-49`` until the learned observer's held-out accuracy at 50 % observed
   is within 2 percentage points of the cost-based (AM) observer's (target: under 2 minutes on one core),
   data generation included.
2. Prediction after every prefix of a 150-step trajectory, one forward pass (target: under 2 ms).
3. One online update U(φ, τ, G*) on that trajectory (target: under 20 ms), with and without rehearsal.
4. The held-out accuracy tables of full default pretraining on ``standard-49`` and ``standard-100``.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from dpp.builtin_problems import builtin_problem
from dpp.trajectory import Trajectory
from observers.lstm import LSTMObserver
from observers.pretrain import DataConfig, TrainConfig, pretrain
from planners.honest import honest_path


def _median_ms(fn, repeats: int) -> float:
    fn()  # warm-up
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return 1e3 * float(np.median(times))


def _configs(seed: int, smoke: bool):
    """Data and training settings: the defaults, or the small ones of the quick observer (``--smoke``)."""
    from observers.cache import observer_configs

    if smoke:
        oc, dc, tc = observer_configs(seed, quick=True)
        return oc, dc, dataclasses.replace(tc, threads=1)
    return None, DataConfig(seed=seed), TrainConfig(seed=seed, threads=1)


def time_to_cost_based_accuracy(name: str = "standard-49", gap: float = 0.02, seed: int = 0, smoke: bool = False) -> dict:
    """Seconds of pretraining (data included) until acc@50% >= cost-based acc@50% − gap."""
    problem = builtin_problem(name)
    t0 = time.perf_counter()
    reached: dict = {}

    def progress(info: dict) -> bool:
        learned, cost = info["accuracy"][0.5], info["cost_accuracy"][0.5]
        if learned >= cost - gap and not reached:
            reached.update(seconds=time.perf_counter() - t0, epoch=info["epoch"], learned=learned, cost_based=cost)
            return True
        return False

    oc, dc, tc = _configs(seed, smoke)
    _, report = pretrain(problem, oc, data_config=dc, train_config=tc, progress=progress)
    if not reached:
        reached = {"seconds": float("nan"), "epoch": None, "learned": report.accuracy[0.5]["learned"],
                   "cost_based": report.accuracy[0.5]["cost_based"]}
    reached["data_seconds"] = report.seconds["data"]
    return reached


def long_trajectory(problem, steps: int = 150, seed: int = 0) -> Trajectory:
    """A noisy-honest path cut to exactly ``steps`` moves."""
    rng = np.random.default_rng(seed)
    for _ in range(100):
        t = honest_path(problem, goal=int(rng.integers(problem.n_goals)), beta=0.5, rng=rng)
        if len(t) >= steps:
            return t.prefix(steps)
    raise RuntimeError("no long enough noisy path")  # pragma: no cover


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--no-tables", action="store_true", help="skip the full pretraining runs (section 4)")
    ap.add_argument("--smoke", action="store_true",
                    help="the smallest run: the quick observer's data and training, few repeats, section 4 on "
                         "standard-49 only; checks the script works, its numbers are not the benchmark's")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)

    r = time_to_cost_based_accuracy(smoke=args.smoke)
    print(f"[1] standard-49: acc@50% {r['learned'] * 100:.1f}% vs cost-based {r['cost_based'] * 100:.1f}% after "
          f"epoch {r['epoch']}: {r['seconds']:.1f} s (data {r['data_seconds']:.1f} s)   target < 120 s")

    problem = builtin_problem("standard-100")
    obs = LSTMObserver(problem)  # default architecture: hidden 64, 2 layers (weights do not change timings)
    traj = long_trajectory(problem)
    post_ms = _median_ms(lambda: obs.posterior(traj), 200 // (60 if args.smoke else 1))
    print(f"[2] posterior after all prefixes of a {len(traj)}-step trajectory (standard-100, hidden "
          f"{obs.config.hidden}): {post_ms:.2f} ms   target < 2 ms")
    upd_ms = _median_ms(lambda: obs.update(traj, 0), 50 // (15 if args.smoke else 1))
    print(f"[3] one online update (1 Adam step, no rehearsal): {upd_ms:.2f} ms   target < 20 ms")
    reh = obs.with_config(rehearsal_ratio=4)
    reh.set_rehearsal([long_trajectory(problem, 80, seed=s) for s in range(20)], [0] * 20)
    reh_ms = _median_ms(lambda: reh.update(traj, 0), 50 // (15 if args.smoke else 1))
    print(f"    with rehearsal ratio 4 (4 extra 80-step trajectories per step): {reh_ms:.2f} ms")

    if not args.no_tables:
        for name in ("standard-49",) if args.smoke else ("standard-49", "standard-100"):
            p = builtin_problem(name)
            t = time.perf_counter()
            oc, dc, tc = _configs(0, args.smoke)
            _, rep = pretrain(p, oc, data_config=dc, train_config=tc)
            print(f"\n[4] {name}: {rep.n_train} training / {rep.n_heldout} held-out paths, {rep.epochs_run} epochs "
                  f"(best {rep.best_epoch}, {rep.stopped}), {time.perf_counter() - t:.1f} s")
            print(rep.table())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
