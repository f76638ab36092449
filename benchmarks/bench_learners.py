"""Benchmark of the learned agents: one K-episode RDPP run per problem and agent, split into parts.

Run from the repository root (with the project's venv active)::

    python benchmarks/bench_learners.py                       # drl-13, standard-49, standard-100; both profiles, 400 episodes
    python benchmarks/bench_learners.py --problems standard-49 --methods demp --episodes 100
    python benchmarks/bench_learners.py --json out.json       # the rows as JSON as well
    python benchmarks/bench_learners.py --smoke               # the smallest run (tests/test_benchmarks.py)

What is measured
----------------
For each problem, a learned LSTM observer is pretrained once from ``--seed`` (``dpp.cli.rdpp.pretrained_lstm``;
not timed; ``--observer lstm-quick`` for a small one) and every agent faces a fresh copy of it, with the
online-update settings of the experiments (one Adam step, 4 rehearsal paths).  The agent is built and
pretrained (behaviour cloning of AM and the critic warm start: ``pretrain``), then
``dpp.game.protocol.run_rdpp`` runs ``--episodes`` episodes (``run``, wall clock).  The run is split into

* ``rollout``: the agent's walks (``agent.plan``);
* ``observer``: the observer's prediction, its belief along the path (metrics) and its update;
* ``episode``: the agent's episode-level update (the critics' and the temperature's SAC steps, ``critic``,
  plus the actor's episode-level step, ``actor``);
* ``meta``: DeMP's meta-level updates;

all in seconds over the whole run.  ``total`` = ``pretrain + run`` is the figure the targets refer to
(one core, the observer's pretraining excluded; on a shared machine read ``total_cpu_s``, the CPU
time of the agent's pretraining and the run: the paper profile's DeMP under 60 s on standard-49 and
150 s on standard-100; the ``adaptive`` profile's DeMP, which learns 64 actor steps and 32 critic steps
per episode, under 180 s on a ``drl-49`` problem).  The methods are the two learner profiles side by
side (``learners.config.PROFILES``): ``naive`` / ``demp`` (``paper``) and ``naive:profile=adaptive`` /
``demp:profile=adaptive:meta_query=next`` (``adaptive``, DeMP's evaluated variant), with ``frozen``
(the control: rollouts and the observer only) as the floor; each adaptive row prints its ratio to the
paper row of the same method and problem.  ``run_cpu_s`` is the run's CPU time (``time.process_time``): on a shared machine the
wall-clock parts include waiting for the core.  Torch runs on one thread.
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

import torch  # noqa: E402

from dpp.cli.rdpp import make_agent, pretrained_lstm, with_update_settings  # noqa: E402
from dpp.game.experiment.summary import summarize  # noqa: E402
from dpp.game.protocol import run_rdpp  # noqa: E402
from dpp.builtin_problems import builtin_problem  # noqa: E402

TARGETS = {("demp", "standard-49"): 60.0, ("demp", "standard-100"): 150.0}
ADAPTIVE_DEMP = "demp:profile=adaptive:meta_query=next"
DRL49 = ("drl-13", "drl-14", "drl-15", "drl-16", "drl-21", "drl-22", "drl-23", "drl-24")
TARGETS.update({(ADAPTIVE_DEMP, name): 180.0 for name in DRL49})
METHODS = f"frozen,naive,demp,naive:profile=adaptive,{ADAPTIVE_DEMP}"


def paper_peer(method: str) -> str | None:
    """The paper-profile method an adaptive one is compared with (``naive:profile=adaptive`` -> ``naive``)."""
    if ":" not in method or "profile=adaptive" not in method:
        return None
    return method.split(":")[0]


def bench(problem, method: str, observer, episodes: int, seed: int) -> dict:
    t0, c0 = time.perf_counter(), time.process_time()
    agent = make_agent(method, problem, seed)
    pretrain, pretrain_cpu = time.perf_counter() - t0, time.process_time() - c0
    t0, c0 = time.perf_counter(), time.process_time()
    recs = run_rdpp(problem, agent, observer.clone(), episodes, seed)
    run, cpu = time.perf_counter() - t0, time.process_time() - c0
    tm = agent.timings
    obs = sum(r.timings["observe_s"] + r.timings["update_s"] for r in recs)
    s = summarize(recs)
    return {
        "problem": problem.name, "method": method, "episodes": episodes, "pretrain_s": pretrain, "run_s": run,
        "total_s": pretrain + run, "run_cpu_s": cpu,
        "pretrain_cpu_s": pretrain_cpu, "total_cpu_s": pretrain_cpu + cpu, "rollout_s": tm["rollout_s"], "observer_s": obs,
        "episode_s": tm["critic_s"] + tm["episode_update_s"], "critic_s": tm["critic_s"], "actor_s": tm["episode_update_s"],
        "meta_s": tm.get("meta_update_s", 0.0), "p_true_mean": s["p_true_mean"], "cost_ratio_mean": s["cost_ratio_mean"],
        "bc_fidelity_problem": agent.pretrain_report["fidelity"]["move_agreement_problem"],
        "target_s": TARGETS.get((method, problem.name)),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--problems", "--scenarios", dest="problems", default="drl-13,standard-49,standard-100")
    ap.add_argument("--methods", default=METHODS,
                    help=f"comma-separated learned agents, settings in the name (default {METHODS})")
    ap.add_argument("--episodes", type=int, default=400)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--observer", default="lstm", choices=("lstm", "lstm-quick"))
    ap.add_argument("--json", metavar="FILE", help="also write the rows as JSON")
    ap.add_argument("--smoke", action="store_true",
                    help="the smallest run (standard-49, every method, 2 episodes, observer lstm-quick): checks "
                         "the script works; its times are not the benchmark's")
    args = ap.parse_args(argv)
    if args.smoke:
        args.problems, args.episodes, args.observer = "standard-49", 2, "lstm-quick"
    torch.set_num_threads(1)
    print(f"# {platform.processor() or platform.machine()}, torch {torch.__version__}, 1 thread, {args.episodes} episodes")
    rows = []
    for name in args.problems.split(","):
        problem = builtin_problem(name)
        t0 = time.perf_counter()
        observer = with_update_settings(pretrained_lstm(problem, args.seed, quick=args.observer == "lstm-quick"), {})
        print(f"# {name}: observer pretrained in {time.perf_counter() - t0:.0f} s (not counted)", flush=True)
        by_method: dict[str, dict] = {}
        for method in args.methods.split(","):
            row = bench(problem, method, observer, args.episodes, args.seed)
            peer = by_method.get(paper_peer(method) or "")
            row["paper_peer"] = peer["method"] if peer else None
            row["total_vs_paper"] = row["total_s"] / peer["total_s"] if peer else None
            row["total_cpu_vs_paper"] = row["total_cpu_s"] / peer["total_cpu_s"] if peer else None
            by_method[method] = row
            rows.append(row)
            tgt = f" (target {row['target_s']:.0f} s)" if row["target_s"] else ""
            if peer:
                tgt += f" = {row['total_cpu_vs_paper']:.1f}x {peer['method']} in CPU time"
            print(f"{name:<13}{method:<38} total {row['total_s']:6.1f} s{tgt} = pretrain {row['pretrain_s']:5.1f} + run "
                  f"{row['run_s']:6.1f} (cpu: total {row['total_cpu_s']:6.1f}, run {row['run_cpu_s']:6.1f}) | rollout {row['rollout_s']:5.1f}  observer {row['observer_s']:5.1f}  episode-level "
                  f"{row['episode_s']:5.1f} (critic {row['critic_s']:5.1f}, actor {row['actor_s']:4.1f})  meta {row['meta_s']:4.1f}",
                  flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
