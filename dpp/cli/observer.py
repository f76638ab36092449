"""``python -m dpp observer train``, ``check``, ``bundle`` and ``verify``: the learned observers.

* ``train`` pretrains a learned observer (``--observer lstm``, the default, ``gru``, ``transformer`` or
  ``memory``: :mod:`observers.families`) on non-deceptive trajectories of a problem's map, saves it, and
  prints the held-out accuracy table (learned beside cost-based); a progress bar goes to stderr.
* ``check`` runs the rational-observer checks of a saved observer (any family), or of a learned
  observer by name (pretrained, or found in the observer cache), against a cost-based one.
* ``bundle`` packs an experiment folder's pretrained observers into a ``.tar.xz`` with a manifest of
  their weight hashes; ``verify`` checks one (:mod:`dpp.game.observer_bundle`).

Exit codes: 0 success (``check``: every check passed), 1 (``check`` only) some check failed,
2 bad input (missing or corrupt file, an observer for other goals, a bundle whose files or weights are
not those of its manifest, bad arguments), with a one-line message on stderr.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .common import (CLIError, add_problem_args, add_quiet_arg, cache_folder, make_cost_observer, output_file, print_json,
                     problem_from_args)

#: The families ``observer train --observer`` pretrains (:data:`observers.families.FAMILIES`).
TRAIN_FAMILIES = ("lstm", "gru", "transformer", "memory", "bayes")
#: The families that fit a few parameters instead of training a network (no --epochs, --hidden).
FITTED_FAMILIES = ("memory", "bayes")

__all__ = ["register"]


def register(sub) -> None:
    p = sub.add_parser(
        "observer",
        help="train, check and bundle the learned observers (lstm, gru, transformer, memory, bayes)",
        description="Pretrain a learned goal recogniser of a map (the LSTM, a GRU, a causal transformer, the "
        "memory observer, or the online Bayesian cost-based observer), check one against a cost-based observer (rational-observer checks), or bundle an "
        "experiment's pretrained observers with their weight hashes.",
    )
    osub = p.add_subparsers(dest="observer_command", metavar="SUBCOMMAND")
    p.set_defaults(func=lambda args: _no_subcommand(p))

    t = osub.add_parser(
        "train",
        help="pretrain an observer and save it",
        description="Pretrain a learned observer on honest and noisy-honest trajectories of the problem's map "
        "(from its start and from varied starts), save it, and print the held-out accuracy at "
        "10/30/50/70/100 % of the observed path beside the cost-based observer's. The memory observer "
        "remembers the training paths and fits its bandwidth, window and weights on the held-out ones; the "
        "Bayesian observer fits AM's rationality and a goal prior to the training paths.",
        epilog="examples (outputs under out/, as everywhere in the README; mkdir -p out first):\n"
        "  python -m dpp observer train --problem standard-49 --out out/s49.pt\n"
        "  python -m dpp observer train --problem standard-49 --observer transformer --out out/s49-tf.pt\n"
        "  python -m dpp observer train --map my.map --start 3,40 --goals 37,39 23,38 --out out/my.pt --epochs 20",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_problem_args(t)
    t.add_argument("--observer", default="lstm", choices=TRAIN_FAMILIES,
                   help="the observer family (default lstm; docs/observers.md)")
    t.add_argument("--out", required=True, metavar="FILE", help="where to save the observer (e.g. obs.pt)")
    t.add_argument("--seed", type=int, default=0, help="seed of the data, weights and batch order (default 0)")
    t.add_argument("--epochs", type=int, default=None, help="maximum epochs (default 50; cosine learning-rate decay over them, early stopping applies; not for memory, bayes)")
    t.add_argument("--hidden", type=int, default=None,
                   help="LSTM / GRU hidden size (default 64) or the transformer's d_model (default 32); not for memory, bayes")
    t.add_argument("--trajectories", type=int, default=None, metavar="N",
                   help="pretraining paths per goal (default 200: 40 honest, 40 noisy, 120 from varied starts)")
    t.add_argument("--cost-observer", default="am", choices=("am", "deam"), help="comparison observer (default am)")
    t.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1: fastest for small LSTMs)")
    add_quiet_arg(t, "no progress bar")
    t.add_argument("--json", action="store_true", help="print the training report as one JSON object")
    t.set_defaults(func=_cmd_train)

    c = osub.add_parser(
        "check",
        help="rational-observer checks of a saved observer",
        description="Compare a saved observer (or a learned one by name, pretrained here or found in the "
        "observer cache) with a cost-based one over a suite of trajectories (honest, "
        "noisy-honest, AM, DEAM, ds1-ds4, to every goal): argmax agreement, entropy rank correlation "
        "(Spearman, Kendall), mean total-variation distance, and calibration (ECE) on held-out honest "
        "trajectories. Exit code 0 when every check passes, 1 otherwise.",
        epilog="examples:\n  python -m dpp observer check --observer out/s49.pt --problem standard-49 --json\n"
        "  python -m dpp observer check --observer memory --problem drl-13",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    c.add_argument("--observer", required=True, metavar="FILE|NAME",
                   help="an observer saved by 'observer train', or a learned observer's name (lstm, gru, transformer, "
                        "memory, bayes, or NAME-quick) pretrained from --train-seed (cached)")
    add_problem_args(c)
    c.add_argument("--train-seed", type=int, default=0, help="seed of a named observer's pretraining (default 0)")
    c.add_argument("--cache-dir", metavar="DIR", help="the observer cache of a named observer (default $DPP_CACHE_DIR, "
                                                       "else ~/.cache/dpp)")
    c.add_argument("--cost-observer", default="am", choices=("am", "deam"), help="reference observer (default am)")
    c.add_argument("--seed", type=int, default=0, help="seed of the suite's random paths (default 0)")
    c.add_argument("--json", action="store_true", help="print one JSON object")
    c.set_defaults(func=_cmd_check)

    b = osub.add_parser(
        "bundle",
        help="pack an experiment folder's pretrained observers into one archive",
        description="Pack the pretrained observers of an experiment folder (OUT/observers/<key>.pt and their "
        "check reports) into a .tar.xz with a manifest of their weight hashes (observer_weights_sha256), each "
        "checked against the hash its runs recorded; 'experiment --observers-from BUNDLE' reruns against "
        "those very weights on another machine (docs/reproducibility.md).",
        epilog="example:\n  python -m dpp observer bundle out/eval400/lstm --out out/eval400-observers.tar.xz",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    b.add_argument("folder", metavar="DIR", help="an experiment's output folder (python -m dpp experiment --out DIR)")
    b.add_argument("--out", required=True, metavar="FILE", help="the bundle to write (.tar.xz, or .tar)")
    b.add_argument("--json", action="store_true", help="print the manifest as one JSON object")
    b.set_defaults(func=_cmd_bundle)

    v = osub.add_parser(
        "verify",
        help="check a bundle's observers against its manifest",
        description="Check every observer of a bundle (a .tar.xz of 'observer bundle', or a folder holding its "
        "manifest.json): the SHA-256 of each file and of its weights. Exit code 0 when all agree, 2 otherwise, "
        "naming the observer and the hashes.",
    )
    v.add_argument("bundle", metavar="BUNDLE", help="a .tar.xz written by 'observer bundle', or a folder with manifest.json")
    v.add_argument("--json", action="store_true", help="print the manifest as one JSON object")
    v.set_defaults(func=_cmd_verify)


def _no_subcommand(parser: argparse.ArgumentParser) -> int:
    parser.print_help(sys.stderr)
    return 2


def _positive(value, name: str) -> None:
    if value is not None and value < 1:
        raise CLIError(f"--{name} must be a positive integer, got {value}")


def _family_config(family: str, seed: int, hidden: int | None):
    """The observer configuration ``observer train`` pretrains for ``family``."""
    if family == "memory":
        from observers.memory import MemoryObserverConfig

        return MemoryObserverConfig(seed=seed)
    if family == "bayes":
        from observers.bayes import BayesObserverConfig

        return BayesObserverConfig(seed=seed)
    if family == "transformer":
        from observers.transformer import TransformerObserverConfig

        return TransformerObserverConfig(seed=seed, **({"d_model": hidden} if hidden else {}))
    from observers.lstm import LSTMObserverConfig

    return LSTMObserverConfig(seed=seed, **({"hidden": hidden} if hidden else {}), **({"cell": family} if family != "lstm" else {}))


def _cmd_train(args) -> int:
    from observers.families import pretrain_family
    from observers.pretrain import DataConfig, TrainConfig
    from dpp.errors import TrainingError

    for name in ("epochs", "hidden", "trajectories", "threads"):
        _positive(getattr(args, name), name)
    family = args.observer
    if family in FITTED_FAMILIES and (args.epochs or args.hidden):
        what = "remembers routes and fits its parameters" if family == "memory" else "fits its rationality and goal prior"
        raise CLIError(f"--observer {family} {what}: it has no --epochs or --hidden")
    out = output_file(args.out, "--out")
    problem = problem_from_args(args)
    seed = int(args.seed)
    try:
        obs_cfg = _family_config(family, seed, args.hidden)
    except TrainingError as exc:
        raise CLIError(f"--hidden {args.hidden}: {exc}") from None
    if args.trajectories:
        n = int(args.trajectories)
        data_cfg = DataConfig(n_honest=max(1, n // 4), n_noisy=max(1, n // 4), n_varied=max(0, n - 2 * max(1, n // 4)), seed=seed)
    else:
        data_cfg = DataConfig(seed=seed)
    train_cfg = TrainConfig(seed=seed, threads=args.threads, **({"epochs": args.epochs} if args.epochs else {}))

    bar = None
    if not args.quiet and family not in FITTED_FAMILIES:
        from tqdm import tqdm

        bar = tqdm(total=train_cfg.epochs, desc="pretraining", unit="epoch", file=sys.stderr, leave=False)

    def progress(info: dict) -> None:
        if bar is not None:
            bar.update(1)
            bar.set_postfix(loss=f"{info['train_loss']:.3f}", heldout=f"{info['heldout_loss']:.3f}",
                            acc50=f"{info['accuracy'][0.5]:.2f}")

    try:
        obs, report = pretrain_family(problem, obs_cfg, data_cfg, train_cfg,
                                      cost_observer=make_cost_observer(args.cost_observer, problem), progress=progress)
    finally:
        if bar is not None:
            bar.close()
    try:
        obs.save(out)
    except OSError as exc:
        raise CLIError(f"cannot write {out}: {exc.strerror or exc}") from None
    end = _end_of_path_note(problem, obs)
    if args.json:
        print_json({"out": str(out), "problem": problem.name, "family": family, **report.to_dict(), "end_ambiguity": end,
                    "observer_weights_sha256": obs.weights_sha256(), "observer_data_sha256": obs.pretraining_data_sha256()})
        return 0
    print(report.table(f"held-out accuracy on {problem.name or 'the problem'} "
                       f"({report.n_heldout} held-out paths, {report.n_train} training paths)"))
    if end:
        print(end["note"])
    if family == "memory":
        fitted = ", ".join(f"{k} {v:g}" for k, v in report.fitted.items())
        done = f"remembered {obs.n_routes} routes, fitted {fitted} (held-out loss {report.heldout_loss:.3f} nats)"
    elif family == "bayes":
        prior = ", ".join(f"{v:.3f}" for v in report.fitted["goal_prior"])
        done = (f"fitted beta {report.fitted['beta']:.3f} per step cost and goal prior [{prior}] to {obs.n_routes} routes "
                f"(held-out loss {report.heldout_loss:.3f} nats, AM's {report.cost_based_heldout_loss:.3f})")
    else:
        done = f"epochs {report.epochs_run} (best {report.best_epoch}, {report.stopped})"
    print(f"{done}; data {report.seconds['data']:.1f} s, training {report.seconds['training']:.1f} s; saved {out} "
          f"(observer_weights_sha256 {obs.weights_sha256()})")
    return 0


def _end_of_path_note(problem, obs) -> dict:
    """Why the 100 % row can be below the 70 % row: the held-out paths that end on a route to another
    goal (:func:`observers.pretrain.ends_on_a_route_to_another_goal`) and the learned observer's misses
    after the whole path among them.  Empty without a recorded held-out split."""
    import numpy as np

    from observers.pretrain import END_ROUTE_TOLERANCE, ends_on_a_route_to_another_goal, heldout_from_info

    held = heldout_from_info(obs)
    if held is None or not held.trajectories:
        return {}
    on_route = ends_on_a_route_to_another_goal(problem, held.trajectories, held.labels)
    misses = np.array([int(np.argmax(p[-1])) != int(lab) for p, lab in zip(obs.posteriors(held.trajectories), held.labels)])
    n, k, m, mk = len(on_route), int(on_route.sum()), int(misses.sum()), int((misses & on_route).sum())
    note = (f"100 %: the observer is never told that a walk has ended; {k} of the {n} held-out paths end at a goal "
            f"on (within {END_ROUTE_TOLERANCE:.0%} of) an optimal route to another candidate goal, where arriving "
            f"looks like passing by; {mk} of the learned observer's {m} misses after the whole path are such paths. "
            f"The protocol observes 40-60 % prefixes.")
    return {"tolerance": END_ROUTE_TOLERANCE, "heldout_paths": n, "ends_on_route": k, "misses_at_100": m,
            "misses_on_route": mk, "note": note}


def _check_subject(args, problem):
    """The observer ``observer check`` checks: a learned one by name (pretrained from ``--train-seed``, or
    from the cache), else the file ``--observer`` (any family)."""
    from dpp.game.observers import LEARNED_OBSERVERS, pretraining_recipe
    from observers.families import load_observer

    if args.observer in LEARNED_OBSERVERS:  # a name is never read as a file (a file called memory: ./memory)
        from observers.cache import pretrained_observer

        folder = cache_folder(args.cache_dir)
        obs, _ = pretrained_observer(problem, int(args.train_seed), cache_dir=folder,
                                     log=lambda m: print(m, file=sys.stderr), **pretraining_recipe(args.observer))
        return obs
    if args.cache_dir is not None or args.train_seed != 0:
        raise CLIError("--train-seed and --cache-dir apply to a learned observer by name (lstm, gru, transformer, "
                       "memory, bayes, NAME-quick), not to a file")
    return load_observer(args.observer, problem)


def _cmd_check(args) -> int:
    from observers.rational import rational_check

    import torch

    problem = problem_from_args(args)
    obs = _check_subject(args, problem)
    before = torch.get_num_threads()
    torch.set_num_threads(1)  # small LSTMs: one thread is fastest
    try:
        report = rational_check(obs, problem, cost_observer=make_cost_observer(args.cost_observer, problem),
                                seed=int(args.seed))
    finally:
        torch.set_num_threads(before)
    weights = obs.weights_sha256()  # which weights were checked (docs/reproducibility.md)
    if args.json:
        print_json({**report.to_dict(), "observer_weights_sha256": weights})
    else:
        print(report.summary())
        print(f"observer_weights_sha256 {weights}")
    return 0 if report.passed else 1


def _manifest_lines(manifest: dict) -> str:
    rows = [f"{e['key']}  {e['problem']} seed {e['seed']}  observer_weights_sha256 {e['observer_weights_sha256']}"
            for e in manifest["observers"]]
    return "\n".join(rows)


def _cmd_bundle(args) -> int:
    from dpp.game.observer_bundle import write_bundle

    out = output_file(args.out, "--out")
    if not Path(args.folder).is_dir():
        raise CLIError(f"{args.folder} is not a folder; give an experiment's output folder")
    manifest = write_bundle(args.folder, out)
    if args.json:
        print_json(manifest)
    else:
        print(_manifest_lines(manifest))
        print(f"{len(manifest['observers'])} {manifest['observer']} observer(s), {out.stat().st_size} bytes: {out}")
    return 0


def _cmd_verify(args) -> int:
    from dpp.game.observer_bundle import verify_bundle

    if not Path(args.bundle).exists():
        raise CLIError(f"{args.bundle} does not exist; give a bundle (.tar.xz) or a folder with manifest.json")
    manifest = verify_bundle(args.bundle)
    if args.json:
        print_json(manifest)
    else:
        print(_manifest_lines(manifest))
        print(f"{len(manifest['observers'])} observer(s) verified: every file and weight hash as the manifest says")
    return 0
