"""Choose the ``adaptive`` learner profile by the rule of ``results/learning/TUNING.md`` (tuning seeds only).

Every variant of one (problem, seed) starts from the same pretrained agent (behaviour cloning and critic
warm start done once, with the paper's cloning settings), so the variants and the ``frozen`` control
share θ(0), the critics and the replay state; each run is the RDPP protocol for ``--episodes``
episodes against a fresh copy of the stage's observer.  Results stream to a JSON-lines file (one line
per finished run: P(G*|ζ), cost ratio and TV from the initial policy per episode), so an interrupted
stage resumes where it stopped.

Stages (``results/learning/TUNING.md``):

* ``stage1``: one change at a time from the base ``A``, against AM's cost-based observer;
* ``stage2``: ``A``, ``A*`` and the best single changes again on more seeds;
* ``stage3``: DeMP's meta level (on the adaptive inner loop) against the learned LSTM observer, paired
  with the naive adapter;
* ``report``: the score table of one or more result files (mean over runs of the variant's P(G*) over
  episodes 151–200 minus its reference's on the same run: ``frozen``, or ``naive`` for stage 3).

Example::

    python -m dpp study tune_learners stage1 --problems drl-13,drl-15,drl-21,drl-23 --seeds 100 --out s1.jsonl
    python -m dpp study tune_learners report s1.jsonl
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

#: The base of stage 1: standard SAC practice (CleanRL / Stable-Baselines3: Adam at 3e-4, about one
#: update per environment step), on replay batches, with the mixed Monte-Carlo target.
BASE = {"actor_optimizer": "adam", "alpha": 3e-4, "actor_data": "replay", "inner_steps": 32, "critic_updates": 32,
        "batch_size": 128, "mc_mix": 0.5}

#: Stage 1: one change at a time from BASE (each piece the issue names).
STAGE1 = {
    "paper": None,  # the paper's settings (LearnerConfig defaults)
    "A": {},
    "sgd1e-2": {"actor_optimizer": "sgd", "alpha": 1e-2},
    "steps1": {"inner_steps": 1},
    "steps8": {"inner_steps": 8},
    "steps64": {"inner_steps": 64},
    "critic8": {"critic_updates": 8},
    "critic64b256": {"critic_updates": 64, "batch_size": 256},
    "data-episode": {"actor_data": "episode"},
    "mc0": {"mc_mix": 0.0},
    "mc1": {"mc_mix": 1.0},
    "gamma1": {"gamma": 1.0},
    "ent0.1": {"target_entropy": 0.1},
    "buffer5k": {"buffer_size": 5000},
    "r3": {"arrival_reward": 3.0},
}

#: Stage 2: A* (A with every stage-1 change that lowered the score by >= 0.01) and the three best single changes.
STAGE2 = {
    "A": {},
    "A*": {"inner_steps": 64, "mc_mix": 1.0, "gamma": 1.0, "target_entropy": 0.1, "arrival_reward": 3.0},
    "steps64": {"inner_steps": 64},
    "mc1": {"mc_mix": 1.0},
    "gamma1": {"gamma": 1.0},
}

#: Stage 3: DeMP's meta level on the adaptive inner loop (M = 2).
STAGE3 = {
    "demp-sgd1e-4": {"meta_optimizer": "sgd", "beta": 1e-4},
    "demp-sgd1e-4-next": {"meta_optimizer": "sgd", "beta": 1e-4, "meta_query": "next"},
    "demp-adam1e-4": {"meta_optimizer": "adam", "beta": 1e-4},
    "demp-adam1e-4-next": {"meta_optimizer": "adam", "beta": 1e-4, "meta_query": "next"},
    "demp-adam1e-3": {"meta_optimizer": "adam", "beta": 1e-3},
    "demp-adam1e-3-next": {"meta_optimizer": "adam", "beta": 1e-3, "meta_query": "next"},
}


def _pretrained_state(problem_name: str, seed: int, cache: dict):
    from dpp.builtin_problems import builtin_problem
    from learners.agents import NaiveAgent
    from learners.config import LearnerConfig

    key = (problem_name, seed)
    if key not in cache:
        p = builtin_problem(problem_name)
        cache[key] = (p, NaiveAgent(p, LearnerConfig(), seed).state_dict())
    return cache[key]


def run_variants(problem_name: str, seed: int, episodes: int, variants: dict, out: Path, make_observer, cache: dict,
                 done: set) -> None:
    """Run every variant ``name -> (agent class, LearnerConfig overrides)`` not in ``done`` on one
    (problem, seed) and append one JSON line per run to ``out``."""
    from dpp.game.protocol import run_rdpp
    from learners.config import LearnerConfig

    todo = {k: v for k, v in variants.items() if (problem_name, seed, k) not in done}
    if not todo:
        return
    p, state = _pretrained_state(problem_name, seed, cache)
    for name, (cls, overrides) in todo.items():
        agent = cls(p, LearnerConfig().replace(**overrides), seed, pretrain=False)
        st = dict(state)
        if agent.buffer.capacity != st["buffer"]["capacity"]:  # an empty replay buffer of another size
            st["buffer"] = {**st["buffer"], "capacity": agent.buffer.capacity}
        agent.load_state_dict(st)
        t0 = time.perf_counter()
        recs = run_rdpp(p, agent, make_observer(p, seed), episodes, seed)
        row = {"problem": problem_name, "seed": seed, "variant": name, "s": time.perf_counter() - t0,
               "p": [r.p_true for r in recs], "cr": [r.cost_ratio for r in recs],
               "tv": [r.info.get("tv_init", 0.0) for r in recs]}
        with open(out, "a") as fh:
            fh.write(json.dumps(row) + "\n")
        print(f"{problem_name} s{seed} {name:20s} {row['s']:6.1f}s  P(151-200) {np.mean(row['p'][150:200]):.3f}  "
              f"cost {np.mean(row['cr'][150:200]):.2f}  TV {np.mean(row['tv'][150:200]):.2f}", file=sys.stderr, flush=True)


def _done(out: Path) -> set:
    if not out.exists():
        return set()
    return {(d["problem"], d["seed"], d["variant"]) for d in map(json.loads, out.read_text().splitlines()) if d}


def scores(paths, reference: str = "frozen", window=(150, 200)) -> dict:
    """``variant -> {"score", "runs", "cost", "tv", "per_run"}``: the mean over runs of the variant's P(G*) over
    the window minus ``reference``'s on the same (problem, seed)."""
    import gzip

    by = defaultdict(dict)
    for path in paths:
        text = gzip.open(path, "rt").read() if str(path).endswith(".gz") else Path(path).read_text()
        for line in text.splitlines():
            d = json.loads(line)
            by[(d["problem"], d["seed"])][d["variant"]] = d
    a, b = window
    out = defaultdict(lambda: {"per_run": {}, "cost": [], "tv": []})
    for key, vs in sorted(by.items()):
        if reference not in vs:
            continue
        ref = float(np.mean(vs[reference]["p"][a:b]))
        for v, d in vs.items():
            out[v]["per_run"][f"{key[0]}/s{key[1]}"] = float(np.mean(d["p"][a:b])) - ref
            out[v]["cost"].append(float(np.mean(d["cr"][a:b])))
            out[v]["tv"].append(float(np.mean(d["tv"][a:b])))
    return {v: {"score": float(np.mean(list(d["per_run"].values()))), "runs": len(d["per_run"]),
                "cost": float(np.mean(d["cost"])), "tv": float(np.mean(d["tv"])), "per_run": d["per_run"]}
            for v, d in out.items()}


def format_scores(sc: dict, reference: str) -> str:
    lines = [f"| variant | runs | score (P(G*) 151–200 − {reference}) | per run | cost ratio | TV from θ(0) |", "|---|---|---|---|---|---|"]
    for v, d in sorted(sc.items(), key=lambda kv: kv[1]["score"]):
        per = " ".join(f"{x:+.2f}" for x in d["per_run"].values())
        lines.append(f"| `{v}` | {d['runs']} | {d['score']:+.3f} | {per} | {d['cost']:.2f} | {d['tv']:.2f} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m dpp study tune_learners", description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("stage", choices=("stage1", "stage2", "stage3", "report"))
    ap.add_argument("files", nargs="*", help="report: result files")
    ap.add_argument("--problems", default="drl-13,drl-15,drl-21,drl-23")
    ap.add_argument("--seeds", default="100")
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--adaptive", default=None, help="stage3: JSON of the adaptive profile's overrides (default: PROFILES)")
    ap.add_argument("--variants", default=None, help="JSON name -> overrides replacing the stage's table (e.g. a carry variant)")
    ap.add_argument("--reference", default="frozen", help="report: the reference variant (frozen, or naive for stage 3)")
    ap.add_argument("--base", choices=("A", "adaptive"), default="A",
                    help="stage1/stage2: the settings the variants change: the stage-1 base A (TUNING.md) or the "
                         "adaptive profile (results/learning/TUNING-BUDGET.md)")
    ap.add_argument("--budget", type=float, default=None,
                    help="stage1/stage2: every variant's and the frozen control's cost budget (multiples of the "
                         "optimal cost; default: the learners' own, 2)")
    ap.add_argument("--out", default="out/tune.jsonl")
    args = ap.parse_args(argv)
    if args.budget is not None and not 1.0 <= args.budget <= 8.0:
        ap.error(f"--budget must be in [1, 8] (a cost ratio), got {args.budget}")
    if args.stage == "report":
        print(format_scores(scores(args.files, args.reference), args.reference))
        return 0

    import torch

    from learners.agents import FrozenAgent, NaiveAgent
    from learners.config import PROFILES
    from learners.demp import DeMPAgent
    from observers.cost_based import AMObserver

    torch.set_num_threads(1)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    if args.stage in ("stage1", "stage2"):
        table = json.loads(args.variants) if args.variants else (STAGE1 if args.stage == "stage1" else STAGE2)
        base = BASE if args.base == "A" else PROFILES["adaptive"]
        budget = {} if args.budget is None else {"budget": args.budget}
        variants = {"frozen": (FrozenAgent, dict(budget))}
        variants.update({k: (NaiveAgent, {**budget} if v is None else {**base, **v, **budget}) for k, v in table.items()})
        make_observer = lambda p, seed: AMObserver(p)  # noqa: E731
    else:
        from dpp.game.experiment import ExperimentConfig
        from dpp.game.registry import with_update_settings
        from observers.cache import pretrained_observer

        adaptive = json.loads(args.adaptive) if args.adaptive else PROFILES["adaptive"]
        variants = {"frozen": (FrozenAgent, {}), "naive": (NaiveAgent, adaptive)}
        table = json.loads(args.variants) if args.variants else STAGE3
        variants.update({k: (DeMPAgent, {**adaptive, **v}) for k, v in table.items()})
        cache_dir = out.parent / "observers"

        def make_observer(p, seed):
            obs, _ = pretrained_observer(p, seed, cache_dir=cache_dir)
            return with_update_settings(obs, ExperimentConfig().update_settings())
    cache: dict = {}
    for prob in args.problems.split(","):
        for seed in (int(s) for s in args.seeds.split(",")):
            run_variants(prob, seed, args.episodes, variants, out, make_observer, cache, _done(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
