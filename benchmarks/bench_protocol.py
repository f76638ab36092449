"""Benchmark of one episode of the RDPP protocol, split into agent, observer pass, feedback and update.

Run from the repository root (with the project's venv active)::

    python benchmarks/bench_protocol.py            # standard-49 and standard-100, 30 episodes per agent
    python benchmarks/bench_protocol.py --quick    # 8 episodes per agent
    python benchmarks/bench_protocol.py --json     # one JSON object per line as well
    python benchmarks/bench_protocol.py --smoke    # the smallest run (seconds; tests/test_benchmarks.py)

What is measured
----------------
For each problem and each agent (honest, AM, DEAM in the loop, ds4), ``dpp.game.protocol.run_rdpp`` runs
``--episodes`` episodes against the learned LSTM observer (default architecture: 2 layers, hidden 64;
its weights do not change the cost, so it is not pretrained here) and against the static cost-based
AM observer.  Every episode record carries wall-clock timings (``time.perf_counter``) of its parts:

* ``agent``: ``agent.plan``; the first episode's separately as ``first`` (``run_rdpp`` builds the
  problem's cost fields before episode 0, so neither includes them);
* ``observe``: the one observer pass per episode: the belief after every prefix of the full path, whose
  row ``⌊αT⌋`` is the prediction from the prefix ζ (the rest is the metrics-only belief along the path);
* ``feedback``: ``agent.feedback`` (the prediction handed to the agent; a no-op for static agents);
* ``update``: the observer's update U(φ, τ, G*) (one Adam step by default; a no-op for the static observer);
* ``total``: the whole episode, bookkeeping included.

Medians over episodes 2..K in milliseconds.  Torch runs with ``--threads`` threads (default 1: for
this small network, extra threads cost more than they save, and much more on a loaded machine).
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

from dpp.cli.rdpp import make_agent  # noqa: E402
from dpp.game.protocol import run_rdpp  # noqa: E402
from dpp.builtin_problems import builtin_problem  # noqa: E402
from observers.cost_based import AMObserver  # noqa: E402
from observers.lstm import LSTMObserver  # noqa: E402

PARTS = ("agent_s", "observe_s", "feedback_s", "update_s", "total_s")


def bench(problem_name: str, method: str, observer: str, episodes: int, seed: int = 0) -> dict:
    from planners import fields as F

    problem = builtin_problem(problem_name)
    obs = LSTMObserver(problem) if observer == "lstm" else AMObserver(problem)
    F._FIELD_CACHE.clear()  # the run pays for the cost fields (in its wall time, not in an episode's)
    t0 = time.perf_counter()
    recs = run_rdpp(problem, make_agent(method), obs, episodes, seed)
    wall = time.perf_counter() - t0
    rest = recs[1:] if len(recs) > 1 else recs
    row = {"problem": problem_name, "method": method, "observer": observer, "episodes": episodes,
           "steps_median": float(np.median([r.n_steps for r in recs])), "wall_s": wall,
           "first_agent_ms": recs[0].timings["agent_s"] * 1e3}
    for part in PARTS:
        row[part[:-2] + "_ms"] = float(np.median([r.timings[part] for r in rest])) * 1e3
    return row


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="8 episodes per agent")
    parser.add_argument("--episodes", type=int, default=30)
    parser.add_argument("--problems", "--scenarios", dest="problems", default="standard-49,standard-100")
    parser.add_argument("--methods", default="honest,am,deam,ds4")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--smoke", action="store_true",
                        help="the smallest run (standard-49, AM, 2 episodes): checks the script works, times nothing")
    args = parser.parse_args(argv)
    if args.smoke:
        args.problems, args.methods, args.episodes, args.quick = "standard-49", "am", 2, False
    import torch

    torch.set_num_threads(args.threads)
    episodes = 8 if args.quick else args.episodes
    print(f"python {platform.python_version()}, torch {torch.__version__} ({args.threads} thread(s)), "
          f"{platform.machine()}; {episodes} episodes per row; medians of episodes 2..K in ms")
    warm = builtin_problem("standard-49")  # JIT warm-up of the planners' kernels (not timed)
    for m in args.methods.split(","):
        run_rdpp(warm, make_agent(m), AMObserver(warm), 1, 0)
    print(f"{'problem':<13}{'agent':<8}{'observer':<9}{'steps':>6}{'agent':>9}{'(first)':>9}{'observe':>9}"
          f"{'feedback':>10}{'update':>9}{'total':>9}")
    for sc in args.problems.split(","):
        for m in args.methods.split(","):
            for ob in ("lstm", "am"):
                r = bench(sc, m, ob, episodes)
                print(f"{sc:<13}{m:<8}{ob:<9}{r['steps_median']:>6.0f}{r['agent_ms']:>9.2f}{r['first_agent_ms']:>9.1f}"
                      f"{r['observe_ms']:>9.2f}{r['feedback_ms']:>10.2f}{r['update_ms']:>9.2f}{r['total_ms']:>9.2f}",
                      flush=True)
                if args.json:
                    print(json.dumps(r))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
