"""The learned observers' families side by side (torch on one CPU thread): what pretraining costs each
family's recipe (``observers.cache.observer_configs``) against the LSTM's, and what one prediction and
one online update cost.

    python benchmarks/bench_observer_families.py            # drl-13, 5 interleaved rounds (a minute or two)
    python benchmarks/bench_observer_families.py --problem drl-22 --rounds 3
    python benchmarks/bench_observer_families.py --smoke    # the smallest run (seconds; tests/test_benchmarks.py)

Prints
------
1. Per network family (lstm, gru, transformer): the CPU seconds of one pretraining epoch over the same
   walks (the seed's pretraining data), measured in rounds that interleave the families, so that a busy
   machine slows them alike; the median and its ratio to the LSTM's (target: at most 2).  Epochs differ by
   family under early stopping; the ratio is of the cost of an epoch.
2. The memory observer's whole pretraining (remember the walks, fit on the held-out ones), and the
   Bayesian observer's (divergences and fit), in CPU seconds and in LSTM epochs; the Bayesian observer's
   refit (its projected Newton method) against scipy's L-BFGS-B on the same objective, warm and cold
   started, CPU ms and the ratio.
3. Per family: the belief after every prefix of a 150-step walk (one call) and one online update, in ms.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from dpp.builtin_problems import builtin_problem
from dpp.trajectory import Trajectory
from observers.cache import observer_configs
from observers.lstm_net import batch_nll
from observers.bayes import fit_objective, pretrain_bayes
from observers.memory import MemoryObserver, pretrain_memory
from observers.pretrain import _new_observer, generate_pretraining_data
from planners.honest import honest_path

NETWORKS = ("lstm", "gru", "transformer")


def _epoch(obs, feats, labels, batch: int, opt) -> float:
    """CPU seconds of one epoch of pretraining steps (fixed order: the cost, not the learning, is measured)."""
    obs.net.train()
    c = time.process_time()
    for i in range(0, len(feats), batch):
        f = feats[i : i + batch]
        loss = batch_nll(obs.logits_batch(f), torch.tensor([a.shape[0] for a, _ in f]), labels[i : i + batch])
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    obs.net.eval()
    return time.process_time() - c


def _ms(fn, repeats: int) -> float:
    fn()
    out = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t)
    return 1e3 * float(np.median(out))


def _long_walk(problem) -> Trajectory:
    """A walk of about 150 steps: honest walks to the goals one after another."""
    cells = [problem.start]
    for g in range(problem.n_goals):
        cells.extend(map(tuple, honest_path(problem, goal=g, start=cells[-1]).cells[1:]))
        if len(cells) > 150:
            break
    return Trajectory.from_cells(cells[:151])


def _bayes_fit_against_scipy(bayes, repeats: int) -> None:
    """The Bayesian observer's refit (Newton, exact Hessian) against scipy's L-BFGS-B on one objective:
    cold (from β = 1, uniform π) and warm (from the optimum moved by one fed-back walk's worth)."""
    from scipy.optimize import minimize

    delta, labels, weights = bayes._stacked()
    scale = float(sum(bayes._weights)) + 1.0
    optimum = np.concatenate([[bayes._log_beta], bayes._logits])
    starts = {"cold": np.zeros_like(optimum), "warm": optimum + np.r_[0.05, np.linspace(-0.05, 0.05, optimum.size - 1)]}
    print(f"  bayes refit over {delta.shape[0]} prefixes (CPU ms, median of {repeats}):")
    for name, x0 in starts.items():
        newton, lbfgs = [], []
        for _ in range(repeats):
            o = bayes.clone()
            o._log_beta, o._logits = float(x0[0]), x0[1:].copy()
            c = time.process_time()
            o.fit()
            newton.append(time.process_time() - c)
            c = time.process_time()
            ref = minimize(fit_objective, x0, args=(delta, labels, weights, bayes.config, scale), jac=True,
                           method="L-BFGS-B", options={"ftol": 1e-13, "gtol": 1e-9, "maxiter": 500})
            lbfgs.append(time.process_time() - c)
        a, b = 1e3 * float(np.median(newton)), 1e3 * float(np.median(lbfgs))
        print(f"    {name}: newton {a:7.1f}   scipy L-BFGS-B {b:7.1f}   ratio {b / a:5.1f}x   "
              f"(same optimum: |d beta| {abs(o.beta - np.exp(ref.x[0])):.1e})")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--problem", default="drl-13", help="a built-in problem (default drl-13)")
    ap.add_argument("--seed", type=int, default=0, help="the recipes' seed (default 0)")
    ap.add_argument("--rounds", type=int, default=5, help="interleaved rounds of one epoch per family (default 5)")
    ap.add_argument("--smoke", action="store_true", help="the quick recipes on standard-49, one round")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    problem = builtin_problem("standard-49" if args.smoke else args.problem)
    rounds = 1 if args.smoke else max(1, args.rounds)
    recipes = {f: observer_configs(args.seed, args.smoke, f) for f in (*NETWORKS, "memory", "bayes")}
    data = generate_pretraining_data(problem, recipes["lstm"][1])  # every family's data for this seed
    train, _ = data
    labels = torch.from_numpy(train.labels)
    nets = {f: _new_observer(problem, recipes[f][0]) for f in NETWORKS}
    feats = {f: [o.features(t) for t in train.trajectories] for f, o in nets.items()}
    opts = {f: torch.optim.Adam(o.net.parameters(), lr=recipes[f][2].lr) for f, o in nets.items()}
    batch = recipes["lstm"][2].batch_size
    cpu = {f: [] for f in NETWORKS}
    for _ in range(rounds):
        for f in NETWORKS:
            cpu[f].append(_epoch(nets[f], feats[f], labels, batch, opts[f]))
    base = float(np.median(cpu["lstm"]))
    print(f"{problem.name}: {len(train)} training walks, {rounds} interleaved round(s), torch {torch.__version__}, 1 thread")
    print(f"{'family':<12} {'params':>7} {'epoch CPU s':>12} {'x lstm':>7}")
    for f, o in nets.items():
        med = float(np.median(cpu[f]))
        n = sum(p.numel() for p in o.net.parameters())
        print(f"{f:<12} {n:7d} {med:12.3f} {med / base:7.2f}")
    c = time.process_time()
    memory, report = pretrain_memory(problem, recipes["memory"][0], data=data)
    mem_s = time.process_time() - c
    print(f"{'memory':<12} {memory.n_routes:7d} routes; whole pretraining {mem_s:.2f} CPU s = {mem_s / base:.1f} LSTM epochs "
          f"(fitted {report.fitted})")
    c = time.process_time()
    bayes, breport = pretrain_bayes(problem, recipes["bayes"][0], data=data)
    bayes_s = time.process_time() - c
    print(f"{'bayes':<12} {bayes.n_routes:7d} routes; whole pretraining {bayes_s:.2f} CPU s = {bayes_s / base:.1f} LSTM "
          f"epochs (fitted beta {breport.fitted['beta']:.3f})")
    _bayes_fit_against_scipy(bayes, 2 if args.smoke else 10)
    walk = _long_walk(problem)
    print(f"\nbelief after every prefix of a {len(walk)}-step walk, and one online update (ms, median):")
    observers = {**nets, "memory": memory, "bayes": bayes}
    for f, o in observers.items():
        o = o.clone()
        post = _ms(lambda: o.posterior(walk), 3 if args.smoke else 20)
        upd = _ms(lambda: o.update(walk, 0), 3 if args.smoke else 10)
        print(f"  {f:<12} posterior {post:7.2f}   update {upd:7.2f}")
    assert isinstance(memory, MemoryObserver)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
