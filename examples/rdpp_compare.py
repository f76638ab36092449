"""The repeated comparison (paper, Figure 5): each agent for K episodes against the learned observer.

    python examples/rdpp_compare.py                          # quick: standard-49, 100 episodes, 2 seeds
    python examples/rdpp_compare.py --methods naive,demp,demp-fo --paper   # the learned agents only
    python examples/rdpp_compare.py --paper                  # 400 episodes, 5 seeds
    python examples/rdpp_compare.py --problem standard-100 --episodes 400 --seeds 3 --workers 2

For every seed, one LSTM observer is pretrained on non-deceptive trajectories of the map (seeded by
the seed, saved in the output folder and reused on a rerun); every agent then faces its own copy of
that observer for K episodes of the RDPP protocol (:func:`dpp.game.protocol.run_rdpp`; prefixes of 40–60 %),
the records streaming to ``OUT/METHOD-seedS.jsonl`` (a finished file is read back, an unfinished one
resumed).  The agents are those of ``python -m dpp rdpp --method``: by default honest, AM, DEAM,
ds4 and the learned naive adapter and DeMP (``learners``; each pretrained from the seed by behaviour
cloning of AM, a few seconds); ``demp-fo`` is DeMP's first-order variant.  Writes the four panels of Figure 5 as PNGs:

* ``fig5a_p_true_over_episodes.png``: P(G* | ζ) per episode, ζ the observed prefix (moving average);
* ``fig5b_last_episode.png``: P(G* | ζ) along the last episode's path (observer before its last
  update), against the fraction of the path that ζ covers;
* ``fig5c_cost_ratio.png``: path cost / optimal cost;
* ``fig5d_steps_after_ldp.png``: steps after the last deceptive point (LDP);

each showing the mean over seeds: from 5 seeds (``dpp.game.figures.BAND_MIN_RUNS``) with a 95 %
confidence interval of that mean (bands in 5a/5b, error bars in 5c/5d; Student-t interval
``mean ± t(0.975, N − 1) · sd / √N`` over the N seeds); with 2–4 seeds every seed is drawn instead (a
thin line beside the bold mean, a dot on the bar), since their t factor (12.7 at N = 2) makes bands
that cover the whole axis; the legends say which;

and ``summary.json`` / a printed table: ``p_true_first50``, ``p_true_last50``, cost ratio and steps
after LDP per method (mean ± standard deviation over seeds; the figures show confidence intervals).

Torch runs single-threaded (much faster for this small network than two contending threads), so the
numbers do not depend on ``--workers``.

Everything is written under ``OUT`` (``--out OUT``, or the older ``--out-dir OUT``; default
``out/rdpp_compare``), created if missing; its parent must exist (``out/`` is made for the default).  A
folder holds one comparison: a rerun with the same settings reads the finished records back and redraws
the figures; one with other settings (methods, episodes, seeds, observer, ...) is refused, naming the
difference, unless ``--replace`` (then the figures and ``summary.json`` are replaced and it says so).
``--seeds`` is a count (``2``: seeds 0 and 1), a list (``0,3``) or a range (``2-4``), as in every
command.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from dpp.errors import DPPError
from dpp.problem import Problem
from dpp.game import figures  # the plotting shared with examples/reproduce.py
from dpp.game.experiment.summary import summarize
from dpp.game.protocol import EpisodeRecord, header_differences, read_records, run_header, run_rdpp

#: Where the records, observers and figures go by default (``--out``, older ``--out-dir``).
DEFAULT_OUT_DIR = "out/rdpp_compare"

__all__ = ["DEFAULT_METHODS", "repeated_comparison", "plot_figure5", "summary_table", "main"]

DEFAULT_METHODS = ("honest", "am", "deam", "ds4", "frozen", "naive", "demp")


def _observer_file(problem: Problem, seed: int, out_dir: Path, spec: str, log) -> Path:
    """The seed's initial observer: pretrained here (and cached) or the given file."""
    if spec not in ("lstm", "lstm-quick"):
        return Path(spec)
    path = out_dir / f"observer-{spec}-seed{seed}.pt"
    if path.exists():
        from observers.lstm import LSTMObserver

        try:
            LSTMObserver.load(path, problem)
            return path
        except DPPError:
            pass
    from dpp.cli.rdpp import pretrained_lstm

    pretrained_lstm(problem, seed, quick=spec == "lstm-quick", log=log).save(path)
    return path


def _run_one(task: dict) -> tuple[str, int, list[dict], float]:
    """One (method, seed): K episodes of the protocol against a fresh copy of the seed's observer."""
    import torch

    torch.set_num_threads(1)
    from dpp.cli.rdpp import make_agent
    from dpp.cli.rdpp import with_update_settings as make_observer_settings
    from observers.lstm import LSTMObserver

    problem, method, seed, episodes = task["problem"], task["method"], task["seed"], task["episodes"]
    out = Path(task["out"])
    torch.manual_seed(seed)
    observer = LSTMObserver.load(task["observer"], problem)
    observer = make_observer_settings(observer, task["update"])
    agent = make_agent(method, problem, seed)
    if out.exists():  # a finished run with the same settings is read back instead of replayed
        header, recs = read_records(out)
        same = not header_differences(header, run_header(problem, agent, observer, seed, task["prefix"]))
        if same and len(recs) >= episodes:
            return method, seed, [r.to_dict() for r in recs[:episodes]], 0.0
    t0 = time.perf_counter()
    recs = run_rdpp(problem, agent, observer, episodes, seed, task["prefix"], out,
                    progress=task["progress"])
    return method, seed, [r.to_dict() for r in recs], time.perf_counter() - t0


def repeated_comparison(
    problem: Problem,
    methods=DEFAULT_METHODS,
    episodes: int = 100,
    seeds=(0, 1),
    out_dir: str | Path = "out/rdpp_compare",
    observer: str = "lstm",
    update: dict | None = None,
    prefix_range=(0.4, 0.6),
    workers: int = 1,
    progress: bool = True,
    log=print,
    jobs: int | None = None,
) -> dict[str, dict[int, list[EpisodeRecord]]]:
    """Run every method for ``episodes`` episodes per seed; returns ``{method: {seed: records}}``.

    Parameters
    ----------
    problem : Problem
    methods : sequence of str
        Agent names of :func:`dpp.cli.rdpp.make_agent`.
    episodes : int
    seeds : sequence of int
    out_dir : path
        Record files, cached observers and figures; created if missing, its parent must exist
        (:func:`dpp.cli.common.output_dir`).
    observer : str
        ``"lstm"`` (pretrain one per seed), ``"lstm-quick"`` or a saved observer file (all seeds).
    update : dict, optional
        Online-update settings for the observer (``update_lr``, ``update_steps``, ``rehearsal_ratio``).
    workers : int
        Worker processes (each single-threaded); ``jobs`` is its older name.
    """
    workers = int(jobs) if jobs is not None else int(workers)
    import torch

    torch.set_num_threads(1)
    from dpp.cli.common import output_dir

    out = output_dir(out_dir, "--out")
    obs_files = {s: str(_observer_file(problem, s, out, observer, log)) for s in seeds}
    tasks = [
        {"problem": problem, "method": m, "seed": s, "episodes": int(episodes), "observer": obs_files[s],
         "update": dict(update or {}), "prefix": tuple(prefix_range), "out": str(out / f"{m}-seed{s}.jsonl"),
         "progress": progress and workers == 1}
        for s in seeds for m in methods
    ]
    results: dict[str, dict[int, list[EpisodeRecord]]] = {m: {} for m in methods}

    def collect(method, seed, recs, wall):
        results[method][seed] = [EpisodeRecord.from_dict(d) for d in recs]
        s = summarize(results[method][seed])
        log(f"  {method:<7} seed {seed}: P(G*|ζ) first50 {s['p_true_first50']:.3f} last50 {s['p_true_last50']:.3f}, "
            f"cost ratio {s['cost_ratio_mean']:.3f}, steps after LDP {s['steps_after_ldp_mean']:.1f}"
            + (f" ({wall:.0f} s)" if wall else " (read back)"))

    if workers <= 1:
        for t in tasks:
            collect(*_run_one(t))
    else:
        with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as pool:
            for res in pool.map(_run_one, tasks):
                collect(*res)
    return results


def summary_table(results: dict[str, dict[int, list[EpisodeRecord]]]) -> list[dict]:
    """Per method: the means over seeds (and standard deviations) of the per-run summaries."""
    rows = []
    for method, by_seed in results.items():
        sums = [summarize(recs) for _, recs in sorted(by_seed.items())]
        row = {"method": method, "seeds": len(sums), "episodes": sums[0]["episodes"] if sums else 0}
        for key in ("p_true_first50", "p_true_last50", "cost_ratio_mean", "steps_after_ldp_mean", "accuracy"):
            v = np.array([s[key] for s in sums])
            row[key] = float(v.mean())
            row[key + "_sd"] = float(v.std(ddof=1)) if v.size > 1 else 0.0
        row["truncated"] = int(sum(s["truncated"] for s in sums))
        rows.append(row)
    return rows


def plot_figure5(results: dict[str, dict[int, list[EpisodeRecord]]], out_dir: str | Path, title: str = "",
                 smooth: int = 10) -> list[Path]:
    """Write the four Figure 5 panels as PNGs in ``out_dir`` (:func:`dpp.game.figures.plot_figure5`, one
    curve per seed); returns their paths."""
    return figures.plot_figure5(results, out_dir, title, smooth, unit="seed")


#: The settings ``summary.json`` records, compared with a rerun's (:func:`_check_folder`).
SETTINGS = ("problem", "methods", "episodes", "seeds", "observer", "update", "prefix")


def _check_folder(out: Path, settings: dict, replace: bool) -> str:
    """Refuse to draw over a comparison of other settings in ``out`` (unless ``replace``).

    Returns the differences being replaced (``""`` when there is no earlier comparison or it had the
    same settings: its figures are then redrawn from the same records).

    Raises
    ------
    DPPError
        ``out`` holds a comparison of other settings and ``replace`` is false (the message names them).
    """
    try:
        old = json.loads((out / "summary.json").read_text())
    except (OSError, ValueError):
        return ""
    diff = [f"{k} {old.get(k)!r} -> {settings[k]!r}" for k in SETTINGS if old.get(k) != settings[k]]
    if not diff:
        return ""
    if not replace:
        raise DPPError(f"{out} holds a comparison of other settings ({'; '.join(diff)}); its figures would be "
                       f"replaced: use another --out, or --replace to draw over it")
    return "; ".join(diff)


def main(argv=None) -> int:
    from dpp.cli.common import add_problem_args, add_quiet_arg, add_seeds_arg, output_dir, parse_seeds, problem_from_args, text_table
    from dpp.cli.rdpp import parse_prefix

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_problem_args(parser)
    parser.add_argument("--methods", default=",".join(DEFAULT_METHODS), help="comma-separated agents")
    parser.add_argument("--episodes", type=int, default=100, help="episodes per run (default 100; paper 400)")
    add_seeds_arg(parser, default="2", extra="; the paper: 5")
    parser.add_argument("--paper", action="store_true", help="the paper's setting: 400 episodes, seeds 0-4")
    parser.add_argument("--observer", default="lstm", help="lstm (pretrained per seed), lstm-quick, or an observer file")
    parser.add_argument("--update-lr", type=float)
    parser.add_argument("--update-steps", type=int)
    parser.add_argument("--rehearsal", type=float, default=None,
                        help="pretraining paths rehearsed per online update (default 4; 0 = the paper's literal protocol)")
    parser.add_argument("--prefix", default="0.4,0.6")
    parser.add_argument("--workers", "--jobs", dest="workers", type=int, default=1, metavar="W",
                        help="worker processes (default 1; --jobs is the older spelling)")
    parser.add_argument("--out", "--out-dir", dest="out_dir", default=DEFAULT_OUT_DIR, metavar="DIR",
                        help=f"records, observers, PNGs and summary.json; created if missing, its parent must exist "
                             f"(default {DEFAULT_OUT_DIR}; --out-dir is the older spelling)")
    parser.add_argument("--replace", action="store_true",
                        help="draw over a folder that holds a comparison of other settings (its figures and "
                             "summary.json are replaced; record files of other settings are kept)")
    add_quiet_arg(parser, "no progress bars on stderr")
    args = parser.parse_args(argv)
    if not (args.problem or args.map):
        args.problem = "standard-49"
    if args.paper:
        args.episodes, args.seeds = 400, "5"
    try:
        problem = problem_from_args(args)
        if args.workers < 1:
            raise DPPError(f"--workers must be at least 1, got {args.workers}")
        seeds = parse_seeds(args.seeds)
        methods = [m.strip() for m in args.methods.split(",") if m.strip()]
        if args.out_dir == DEFAULT_OUT_DIR:  # the default's parent is the examples' output root: made too
            output_dir(Path(DEFAULT_OUT_DIR).parent, "--out")
        output_dir(args.out_dir, "--out")  # checked before the work
        from dpp.cli.rdpp import RDPP_REHEARSAL

        update = {k: v for k, v in (("update_lr", args.update_lr), ("update_steps", args.update_steps)) if v is not None}
        update["rehearsal_ratio"] = RDPP_REHEARSAL if args.rehearsal is None else args.rehearsal
        settings = {"problem": problem.name, "methods": methods, "episodes": args.episodes, "seeds": seeds,
                    "observer": args.observer, "update": update, "prefix": list(parse_prefix(args.prefix))}
        replaced = _check_folder(Path(args.out_dir), settings, args.replace)
        t0 = time.perf_counter()
        print(f"{problem.name}: {', '.join(methods)} for {args.episodes} episodes x {len(seeds)} seeds "
              f"against the learned observer ({args.observer})", flush=True)
        if replaced:
            print(f"replacing the figures and summary of the earlier comparison in {args.out_dir} ({replaced})",
                  file=sys.stderr)
        results = repeated_comparison(problem, methods, args.episodes, seeds, args.out_dir, args.observer, update,
                                      parse_prefix(args.prefix), args.workers, progress=not args.quiet)
    except (DPPError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("\ninterrupted; rerun the same command to resume (finished runs are read back)", file=sys.stderr)
        return 130
    rows = summary_table(results)
    print()
    print("\n".join(text_table(
        ["method", "P first50", "P last50", "cost ratio", "steps>LDP", "trunc"],
        [[r["method"]] + [f"{r[k]:.3f}±{r[k + '_sd']:.3f}" for k in ("p_true_first50", "p_true_last50", "cost_ratio_mean")]
         + [f"{r['steps_after_ldp_mean']:.1f}±{r['steps_after_ldp_mean_sd']:.1f}", str(r["truncated"])] for r in rows])))
    out = Path(args.out_dir)
    (out / "summary.json").write_text(json.dumps({**settings, "rows": rows}, indent=1))
    for p in plot_figure5(results, out, problem.name):
        print(f"wrote {p}")
    print(f"({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
