"""Benchmark: an adaptive DeMP run on a shipped road problem against the same run on the grid's ``drl-13``.

Run from the repository root (with the project's venv active)::

    python benchmarks/bench_road_run.py                 # 40 episodes of each, interleaved in blocks
    python benchmarks/bench_road_run.py --episodes 400  # the whole run of each
    python benchmarks/bench_road_run.py --smoke         # 2 episodes of each (tests)

What is measured, side by side in one process
---------------------------------------------
``demp:profile=adaptive:meta_query=next`` (the learners that learn, as the evaluation runs them) against
the default learned LSTM observer, fine-tuned after every episode (the protocol's defaults), on
``road-aguascalientes-1`` (1,276 nodes, 5 goals, metres) and on ``drl-13`` (the grid's first problem of
the ``drl-49`` suite).  The observers are pretrained once per problem and seed (or read from the observer
cache) and the agent is built (behaviour cloning, critic warm start) before the clock starts; the
timed part is the protocol's episodes: the agent's walk, the observer's prediction and update, the
agent's adaptation and DeMP's meta-updates.  The two runs alternate in blocks of 10 episodes so that a
busy machine slows both alike.  Target (issue 28): road within 2x the grid, per episode.

Timings are wall-clock (``time.perf_counter``) seconds per episode.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import planners  # noqa: E402,F401  (registers the domains)
from dpp import builtin_problem  # noqa: E402
from dpp.game.observers import make_observer  # noqa: E402
from dpp.game.protocol import run_rdpp  # noqa: E402
from dpp.game.registry import make_agent  # noqa: E402

METHOD = "demp:profile=adaptive:meta_query=next"
PROBLEMS = ("road-aguascalientes-1", "drl-13")


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=40, help="episodes of each run (default 40)")
    ap.add_argument("--block", type=int, default=10, help="episodes per block before switching problems")
    ap.add_argument("--observer", default="lstm", help="observer name (default lstm; lstm-quick for a smoke run)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--smoke", action="store_true", help="2 episodes of each with the small observer")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    if args.smoke:
        args.episodes, args.block, args.observer = 2, 1, "lstm-quick"
    state = {}
    for name in PROBLEMS:
        p = builtin_problem(name)
        observer = make_observer(args.observer, p, args.seed)
        agent = make_agent(METHOD, p, args.seed)
        state[name] = {"problem": p, "observer": observer, "agent": agent, "seconds": 0.0, "done": 0, "cost": 0.0}
    while any(s["done"] < args.episodes for s in state.values()):
        for name, s in state.items():
            k = min(args.block, args.episodes - s["done"])
            if k <= 0:
                continue
            t0 = time.perf_counter()
            recs = run_rdpp(s["problem"], s["agent"], s["observer"], episodes=k, seed=args.seed + 1000 * s["done"])
            s["seconds"] += time.perf_counter() - t0
            s["done"] += k
            s["cost"] += sum(r.cost_ratio for r in recs)
    out = {"method": METHOD, "observer": args.observer, "episodes": args.episodes, "python": platform.python_version(),
           "per_episode_s": {n: s["seconds"] / s["done"] for n, s in state.items()},
           "mean_cost_ratio": {n: s["cost"] / s["done"] for n, s in state.items()}}
    road, grid = (out["per_episode_s"][n] for n in PROBLEMS)
    out["road_over_grid"] = road / grid
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        for n in PROBLEMS:
            print(f"{n:24s} {out['per_episode_s'][n] * 1000:8.1f} ms/episode   mean cost ratio {out['mean_cost_ratio'][n]:.3f}")
        print(f"road / grid: {out['road_over_grid']:.2f}x per episode (target: at most 2x)")
    return out


if __name__ == "__main__":
    main()
