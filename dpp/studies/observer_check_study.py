"""The rational-observer check on open maps beside negative controls (``results/observer-check/``).

    python -m dpp study observer_check_study --out out/observer-check            # pretrains what it lacks
    python -m dpp study observer_check_study --out out/oc --cache-dir out/cache --pirate-seeds 5

Checks (:func:`observers.rational.rational_check`) the default learned observer (``lstm``, seed 0) of
three open 49 × 49 maps — ``open-49`` (5 % obstacles), ``sparse-49`` (2 %) and ``empty-49`` (the
benchmark's empty map), start at the bottom centre, five goals spread — and of ``pirate-49`` (seeds
0 .. N-1), beside negative controls: a uniform observer on every map, the ``pirate-49`` seed-0 observer
made over-confident (its posterior to the 4th power, renormalised) and the test network of
``tests/test_rational_checks.py`` trained on permuted goal labels (with the same network on the right
labels).  Writes ``OUT/figures.json`` (every figure, the β = 1 ones under ``unfitted``) and
``OUT/table.md`` (before / after).  Pretraining an observer takes minutes; they are cached
(``--cache-dir``, default ``OUT/cache``).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np


from dpp.errors import DPPError

__all__ = ["open_problems", "run", "main"]


def open_problems() -> dict:
    """The three open maps of the study, by name."""
    from dpp import Problem
    from dpp.builtin_problems import builtin_map, random_obstacles_map

    spread = ((4, 4), (24, 3), (44, 4), (3, 25), (45, 25))
    return {
        "open-49 (5 % obstacles)": Problem(random_obstacles_map(49, 0.05, seed=12, name="open-49"), (24, 46),
                                           ((5, 5), (24, 3), (43, 5), (4, 27), (44, 27)), true_goal=1, name="open-49"),
        "sparse-49 (2 % obstacles)": Problem(random_obstacles_map(49, 0.02, seed=1, name="sparse-49"), (24, 47), spread,
                                             true_goal=1, name="sparse-49"),
        "empty-49 (no obstacles)": Problem(builtin_map("empty"), (24, 47), spread, true_goal=1, name="empty-49"),
    }


class _Uniform:
    name = "uniform"

    def __init__(self, problem):
        self.problem = problem

    def posterior(self, trajectory):
        return np.full((len(trajectory) + 1, self.problem.n_goals), 1.0 / self.problem.n_goals)


class _Sharpened:
    """An observer made over-confident: its posterior raised to the power ``k``, renormalised."""

    name = "sharpened"

    def __init__(self, observer, k: float):
        self.observer, self.k, self.problem, self.info = observer, float(k), observer.problem, observer.info

    def posterior(self, trajectory):
        q = self.observer.posterior(trajectory) ** self.k
        return q / q.sum(axis=1, keepdims=True)


def _row(rep) -> dict:
    d = rep.to_dict()
    keep = {k: d[k] for k in ("passed", "argmax_agreement", "true_goal_rank_agreement", "entropy_spearman",
                              "entropy_kendall", "tv_distance", "ece", "ece_cost_based", "beta",
                              "reference_outperformed", "log_loss", "checks", "closeness", "unfitted")}
    keep["min_kind_argmax_agreement"] = min(d["argmax_agreement_by_kind"].values())
    return keep


def _table(figures: dict) -> str:
    lines = ["| observer | before: β = 1 (TV, ρ, passed) | β | argmax (worst kind) | true-goal rank | ρ / τ / TV at β "
             "| ECE | log loss: learned vs tempered reference (difference [95 % CI]) | after: passed |",
             "|---|---|---|---|---|---|---|---|---|"]
    for k, r in figures.items():
        u, ll = r["unfitted"], r["log_loss"]
        d = ll["difference"]
        waived = [c for c, ok in r["closeness"].items() if not ok and r["checks"][c]]
        lines.append(
            f"| {k} | {u['tv_distance']:.3f}, {u['entropy_spearman']:.3f}, {'yes' if u['passed'] else '**no**'} | "
            f"{r['beta']:.2f} | {r['argmax_agreement']:.3f} ({r['min_kind_argmax_agreement']:.3f}) | "
            f"{r['true_goal_rank_agreement']:.3f} | {r['entropy_spearman']:.3f} / {r['entropy_kendall']:.3f} / "
            f"{r['tv_distance']:.3f} | {r['ece']:.3f} | {ll['learned']:.3f} vs {ll['cost_based_fitted']:.3f} "
            f"({d[0]:+.3f} [{d[1]:+.3f}, {d[2]:+.3f}]) | {'yes' if r['passed'] else '**no**'}"
            + (f" (waived: {', '.join(waived)})" if waived else "") + " |")
    return "\n".join(lines) + "\n"


def run(out: Path, cache_dir: Path, pirate_seeds: int = 5, log=print) -> dict:
    """Check every observer of the study; write ``out/figures.json`` and ``out/table.md``."""
    import torch

    from dpp.builtin_problems import builtin_problem
    from observers.cache import pretrained_observer
    from observers.lstm import LSTMObserverConfig
    from observers.pretrain import DataConfig, TrainConfig, TrajectorySet, generate_pretraining_data, pretrain
    from observers.rational import rational_check

    torch.set_num_threads(1)
    figures: dict = {}

    def check(label: str, observer, problem, **kw) -> None:
        figures[label] = _row(rational_check(observer, problem, seed=0, **kw))
        log(f"{label}: {'passed' if figures[label]['passed'] else 'FAILED'}")

    for label, p in open_problems().items():
        check(f"lstm, {label}, seed 0", pretrained_observer(p, 0, cache_dir=cache_dir)[0], p)
        check(f"uniform, {label}", _Uniform(p), p)
    p = builtin_problem("pirate-49")
    for seed in range(pirate_seeds):
        obs = pretrained_observer(p, seed, cache_dir=cache_dir)[0]
        check(f"lstm, pirate-49, seed {seed}", obs, p)
        if seed == 0:
            check("lstm^4 (over-confident), pirate-49, seed 0", _Sharpened(obs, 4.0), p)
    check("uniform, pirate-49", _Uniform(p), p)
    # the test network of tests/test_rational_checks.py, on permuted and on right labels
    p = builtin_problem("standard-49")
    cfg, train = LSTMObserverConfig(hidden=32, head_hidden=16), TrainConfig(epochs=25, lr=5e-3, patience=5, seed=11, threads=1)
    data = generate_pretraining_data(p, DataConfig(n_honest=10, n_noisy=10, n_varied=30, seed=11))
    rng = np.random.default_rng(0)
    tr, held = data
    bad = (TrajectorySet(tr.trajectories, rng.permutation(tr.labels), tr.kinds),
           TrajectorySet(held.trajectories, rng.permutation(held.labels), held.kinds))
    check("shuffled labels, standard-49 (test network)", pretrain(p, cfg, train_config=train, data=bad)[0], p,
          heldout=data[1])
    check("lstm (test network), standard-49", pretrain(p, cfg, train_config=train, data=data)[0], p)
    (out / "figures.json").write_text(json.dumps(figures, indent=1) + "\n")
    (out / "table.md").write_text(_table(figures))
    return figures


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m dpp study observer_check_study", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", required=True, metavar="DIR", help="output folder (created; its parent must exist)")
    parser.add_argument("--cache-dir", metavar="DIR", help="pretrained-observer cache (default OUT/cache)")
    parser.add_argument("--pirate-seeds", type=int, default=5, metavar="N", help="pirate-49 observers 0 .. N-1 (default 5)")
    args = parser.parse_args(argv)
    try:
        from dpp.cli.common import output_dir

        if args.pirate_seeds < 0:
            raise DPPError(f"--pirate-seeds must be >= 0, got {args.pirate_seeds}")
        out = output_dir(args.out, "--out")
        run(out, Path(args.cache_dir) if args.cache_dir else out / "cache", args.pirate_seeds,
            log=lambda m: print(m, file=sys.stderr))
    except DPPError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"{out / 'figures.json'}, {out / 'table.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
