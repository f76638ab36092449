"""Benchmark of the anticipating agent: one full RDPP run on ``standard-49`` (target: 400 episodes < 3 min, one core).

Run from the repository root (with the project's venv active)::

    python benchmarks/bench_anticipate.py                       # 400 episodes, the agent's default look-ahead
    python benchmarks/bench_anticipate.py --horizon 0           # the greedy ablation
    python benchmarks/bench_anticipate.py --horizon 2 --dynamics exact --episodes 100
    python benchmarks/bench_anticipate.py --json                # one JSON object as well
    python benchmarks/bench_anticipate.py --smoke               # the smallest run (tests/test_benchmarks.py)

What is measured
----------------
``dpp.game.protocol.run_rdpp`` for ``--episodes`` episodes of ``learners.anticipate.AnticipatingAgent``
against the CLI's default learned observer (pretrained for ``--seed``; 1 Adam step at 1e-3 with 4
rehearsal paths per update).  Reported:

* ``prepare``: the agent's set-up before the first episode, separately: its surrogate observer loaded
  from (or pretrained into) the observer cache, and its route library built and featurised;
* ``run``: the whole run, wall clock (``time.perf_counter``) and this process's CPU time
  (``time.process_time``; the fairer number on a shared machine, since torch runs on one thread);
* per episode (medians, ms): the agent's plan (look-ahead), its feedback step (calibrating and updating
  every update hypothesis of the surrogate), the real observer's pass and its update.

The target counts the run, not the one-off pretraining (cached after the first time).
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

from dpp.game.experiment.summary import summarize  # noqa: E402
from dpp.game.protocol import run_rdpp  # noqa: E402
from dpp.builtin_problems import builtin_problem  # noqa: E402

TARGET_S = 180.0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--problem", "--scenario", dest="problem", default="standard-49")
    parser.add_argument("--episodes", type=int, default=400)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--horizon", type=int, default=None, help="look-ahead (default: the agent's default)")
    parser.add_argument("--dynamics", choices=("exact", "linear"), default=None)
    parser.add_argument("--candidates", type=int, default=None)
    parser.add_argument("--observer", choices=("lstm", "lstm-quick"), default="lstm",
                        help="the real observer (default lstm, the CLI's default)")
    parser.add_argument("--surrogate", choices=("full", "quick"), default="full",
                        help="the agent's own observer model: the default recipe (full) or the small one (quick)")
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--smoke", action="store_true",
                        help="the smallest run (2 episodes, h = 1, observer lstm-quick, quick surrogate): checks the "
                             "script works; its times are not the benchmark's")
    args = parser.parse_args(argv)
    if args.smoke:
        args.episodes, args.observer, args.surrogate = 2, "lstm-quick", "quick"
        args.horizon = 1 if args.horizon is None else args.horizon
    import dataclasses

    import torch

    torch.set_num_threads(1)
    from dpp.cli.rdpp import make_observer
    from learners.anticipate import AnticipateConfig, AnticipatingAgent
    from learners.surrogate import SurrogateConfig

    problem = builtin_problem(args.problem)
    observer = make_observer(args.observer, problem, args.seed)
    config = AnticipateConfig(surrogate=SurrogateConfig(quick=args.surrogate == "quick"))
    changes = {k: v for k, v in (("horizon", args.horizon), ("dynamics", args.dynamics),
                                 ("candidates", args.candidates)) if v is not None}
    config = dataclasses.replace(config, **changes)
    agent = AnticipatingAgent(config, args.seed)
    t0 = time.perf_counter()
    agent.prepare(problem)
    prepare_s = time.perf_counter() - t0
    lib, _ = agent.library(problem)

    t0, c0 = time.perf_counter(), time.process_time()
    recs = run_rdpp(problem, agent, observer, args.episodes, args.seed)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    s = summarize(recs)
    med = {k: float(np.median([r.timings[k] for r in recs])) * 1e3 for k in ("agent_s", "feedback_s", "observe_s", "update_s")}
    out = {
        "problem": args.problem, "episodes": args.episodes, "seed": args.seed, "config": config.to_dict(),
        "library_routes": len(lib), "prepare_s": prepare_s, "wall_s": wall, "cpu_s": cpu,
        "within_target_cpu": cpu < TARGET_S, "within_target_wall": wall < TARGET_S,
        "median_ms": med, "p_true_windows": s["p_true_windows"], "cost_ratio_mean": s["cost_ratio_mean"],
        "tracking_error": agent.surrogate.tracking_error(50),
    }
    c = config
    print(f"python {platform.python_version()}, torch {torch.__version__} (1 thread), {platform.machine()}")
    print(f"{args.problem}: anticipate h={c.horizon} ({c.dynamics}, future {c.future}, {c.candidates} candidates), "
          f"{len(lib)} routes in the library, {args.episodes} episodes, seed {args.seed}")
    print(f"  prepare (surrogate + library): {prepare_s:.1f} s")
    print(f"  run: {wall:.1f} s wall, {cpu:.1f} s CPU (target {TARGET_S:.0f} s: "
          f"{'met' if cpu < TARGET_S else 'missed'} in CPU time, {'met' if wall < TARGET_S else 'missed'} in wall time)")
    print("  per episode (median ms): " + ", ".join(f"{k[:-2]} {v:.1f}" for k, v in med.items()))
    if args.json:
        print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
