"""``python -m dpp rdpp`` (the repeated protocol) and ``python -m dpp pirate`` (the pirate setting).

Agents are the static baselines as protocol agents (:func:`make_agent`): ``honest``, ``am``, ``deam``
(softmax selection with the reference schedules, which continue across episodes) and ``ds1``–``ds4``;
more can be registered with :func:`register_agent` (the learned policies of ``learners`` do so).
Observers (:func:`dpp.game.observers.make_observer`): ``lstm`` (the default: a learned observer pretrained here on
non-deceptive trajectories of the problem's map, seeded from ``--seed``) or another learned family (``gru``,
``transformer``, ``memory``, and the ``-quick`` variants), a saved observer file, or a static cost-based
observer (``am``, ``deam``, ``ms-*``).
"""

from __future__ import annotations

import argparse
import sys
import time

from dpp.problem import Problem
from dpp.game.pirate import DEFAULT_PIRATE_RULE, PIRATE_RULES, PirateWorld, pirate_rule, pirate_rules_for
from dpp.game.pirate_capture import run_pirate_study
from dpp.game.experiment.summary import summarize
from dpp.game.protocol import run_header, run_rdpp
from dpp.game.records import finished_records
from dpp.game.observers import LEARNED_OBSERVERS, RDPP_REHEARSAL, build_observer, make_observer, observer_identity, with_update_settings
from dpp.game.registry import (DEAM_RDPP_SETTINGS, DEAM_RDPP_WARMUP, MethodSpec, agent_methods, make_agent,
                               register_agent)

from . import anticipate_args
from .common import (COST_OBSERVERS, CLIError, add_problem_args, add_quiet_arg, cache_folder, check_episodes,
                     check_free_space, output_file, print_json, problem_from_args, refuse_inapplicable)
from .learner_args import LEARNER_METHODS, add_learner_args, learner_overrides

__all__ = [
    "register",
    "register_agent",
    "agent_methods",
    "make_agent",
    "make_observer",
    "pretrained_lstm",
    "parse_prefix",
    "parse_interactions",
    "DEAM_RDPP_SETTINGS",
    "DEAM_RDPP_WARMUP",
    "RDPP_REHEARSAL",
    "with_update_settings",
]


def pretrained_lstm(problem: Problem, seed: int = 0, quick: bool = False, log=None, cache_dir=None,
                    use_cache: bool = True, progress: bool = False):
    """A learned observer pretrained on non-deceptive trajectories of ``problem``'s map, seeded.

    Loaded from the observer cache when the same problem, seed and configuration were pretrained before
    (:func:`observers.cache.pretrained_observer`); the cache key is ``observer.cache_key``.

    Parameters
    ----------
    problem : Problem
    seed : int
        Seeds the initial weights, the data and the batch order (through one SeedSequence).
    quick : bool
        A small network and data set (seconds instead of about a minute), for tests and smoke runs.
    log : callable, optional
        ``log(str)`` for a one-line progress message.
    cache_dir : path, optional
        The cache folder (default ``$DPP_CACHE_DIR`` or ``~/.cache/dpp``).
    use_cache : bool
        False: pretrain afresh, do not touch the cache.
    progress : bool
        A tqdm bar on stderr over the pretraining epochs.
    """
    from observers.cache import pretrained_observer

    obs, key = pretrained_observer(problem, seed, quick=quick, cache_dir=cache_dir, use_cache=use_cache, log=log,
                                   progress=progress)
    obs.cache_key = key
    return obs


def parse_prefix(text: str) -> tuple[float, float]:
    """``"LO,HI"`` into a prefix range."""
    try:
        lo, hi = (float(v) for v in text.split(","))
    except ValueError:
        raise CLIError(f"--prefix {text!r} must be LO,HI, e.g. 0.4,0.6") from None
    if not 0.0 <= lo <= hi <= 1.0:
        raise CLIError(f"--prefix {text!r} needs 0 <= LO <= HI <= 1")
    return lo, hi


def parse_interactions(text: str) -> list[int]:
    """``"50,200,400"`` into a sorted list of distinct non-negative integers."""
    try:
        points = sorted({int(v) for v in text.split(",") if v.strip()})
    except ValueError:
        raise CLIError(f"--interactions {text!r} must be integers separated by commas, e.g. 50,200,400") from None
    if not points or points[0] < 0:
        raise CLIError(f"--interactions {text!r} must list non-negative integers")
    if points[-1] > 0:
        check_episodes(points[-1], "--interactions")
    return points


def _common_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--method", required=True,
                   help=f"agent: {', '.join(agent_methods())}; the learned ones take settings in the name, "
                        "NAME:KEY=VALUE[:KEY=VALUE], e.g. demp:M=4 (M = meta_episodes)")
    p.add_argument("--seed", type=int, default=0, help="the one seed of every random choice (default 0)")
    p.add_argument("--observer", default="lstm", metavar="FILE|NAME",
                   help="a saved observer file, a learned observer pretrained here: 'lstm' (default), 'gru', "
                        "'transformer', 'memory', 'bayes' (each also as NAME-quick, small; docs/observers.md), or a static "
                        f"cost-based observer: {', '.join(COST_OBSERVERS)}, optionally with its rationality, e.g. "
                        "ms-minimal:beta=1 (deam takes T)")
    p.add_argument("--prefix", default="0.4,0.6", metavar="LO,HI", help="range of the observed prefix fraction α (default 0.4,0.6)")
    p.add_argument("--update-lr", type=float, help="online learning rate of a learned observer")
    p.add_argument("--update-steps", type=int, help="gradient steps per online update of a learned observer")
    p.add_argument("--rehearsal", type=float, metavar="R",
                   help=f"pretraining paths rehearsed per online update of a learned observer (default "
                        f"{RDPP_REHEARSAL:g}; 0 = the paper's literal protocol, where the observer collapses to a "
                        "constant answer)")
    p.add_argument("--step-cap", type=float, default=8.0, metavar="F",
                   help="cut an episode of the protocol after F × the optimal cost in moves (default 8)")
    p.add_argument("--deam-warmup", type=int, default=None, metavar="N",
                   help=f"--method deam: its schedules start as after N reference training episodes (default "
                        f"{DEAM_RDPP_WARMUP}; 0 = untrained)")
    p.add_argument("--threads", type=int, default=1,
                   help="torch threads (default 1: fastest for the small observer network)")
    p.add_argument("--cache-dir", metavar="DIR",
                   help="folder of the pretrained-observer cache (default $DPP_CACHE_DIR, else $XDG_CACHE_HOME/dpp, "
                        "else ~/.cache/dpp: one cache for every rdpp and pirate run; 'experiment' keeps its observers "
                        "in its own folder instead, OUT/observers/, so that a folder carries its observers along)")
    p.add_argument("--no-cache", action="store_true", help="pretrain the observer afresh; do not read or write the cache")
    add_quiet_arg(p)
    p.add_argument("--json", action="store_true", help="print one JSON summary object on stdout")
    add_learner_args(p)
    anticipate_args.add_args(p)


def register(sub) -> None:
    p = sub.add_parser(
        "rdpp",
        help="run the repeated deceptive path planning protocol against a learning observer",
        description="Run K episodes of the RDPP protocol: the agent plans, the observer predicts from a prefix "
        "of fraction α ~ U[LO, HI], the agent gets the prediction, the observer learns from the full path. "
        "Records stream to a JSON-lines file (an existing file is resumed by deterministic replay).",
        epilog="examples (outputs under out/; mkdir -p out first):\n"
        "  python -m dpp rdpp --problem standard-49 --method am --episodes 400 --out out/am.jsonl\n"
        "  python -m dpp rdpp --problem standard-49 --method deam --episodes 50 --observer out/s49.pt --out out/d.jsonl --json",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_problem_args(p)
    _common_args(p)
    p.add_argument("--episodes", type=int, default=400, metavar="K", help="number of episodes (default 400)")
    p.add_argument("--out", required=True, metavar="FILE.jsonl", help="JSON-lines record file")
    p.add_argument("--fresh", action="store_true", help="overwrite --out instead of resuming it")
    p.add_argument("--resample-goal", action="store_true", help="draw the true goal anew each episode from the candidates")
    p.add_argument("--prefix-by", choices=("steps", "length"), default="steps",
                   help="the observed prefix: floor(α T) steps (default, the paper's) or the steps within arc length "
                        "α L (a walk of many short steps cannot widen its hidden suffix; for continuous problems)")
    p.set_defaults(func=_cmd_rdpp, resumable=True)

    p = sub.add_parser(
        "pirate",
        help="capture probability in the pirate setting after 50/200/400 interactions",
        description="Run the RDPP protocol and, after each listed number of interactions, freeze copies of the "
        "agent and the observer and measure over random trials how often pirates, moving toward the "
        "observer's most probable goal, capture the agent.  Default problem: pirate-49; a road problem "
        "(--problem road-oakland-1) puts the pirates on its nodes.",
        epilog="example:\n  python -m dpp pirate --method am --interactions 50,200,400 --trials 100 --json",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_problem_args(p, required=False)
    _common_args(p)
    p.add_argument("--interactions", default="50,200,400", metavar="N,N,...", help="checkpoints (default 50,200,400)")
    p.add_argument("--trials", type=int, default=100, help="random trials per checkpoint (default 100)")
    p.add_argument("--pirates", type=int, default=None,
                   help="number of pirates (default 1; the rule 'guards' places one on every wrong goal)")
    p.add_argument("--pirate-rule", default=None, metavar="NAME",
                   help="where pirates may start and what counts as a capture: one of "
                        f"{', '.join(PIRATE_RULES)} (default {DEFAULT_PIRATE_RULE}; see dpp.game.pirate); on a "
                        "graph problem (road-NAME-K) pirates stand on nodes and a rule with a capture radius is "
                        "refused")
    p.add_argument("--out", metavar="FILE.jsonl", help="also stream the protocol's records here")
    p.set_defaults(func=_cmd_pirate, resumable=True)


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _header_extra(observer) -> dict:
    """Run-header entries of the CLI: the pretrained observer's cache key, when there is one."""
    key = getattr(observer, "cache_key", None)
    return {"observer_hash": key} if key is not None else {}


def check_options(args) -> MethodSpec:
    """Refuse, before any work, what cannot run: an unknown method, options that do not apply to the
    chosen method or observer, and an observer cache that cannot be written.

    Returns
    -------
    MethodSpec
        ``--method`` parsed and validated (the one parse of it; passed on from here).

    Raises
    ------
    CLIError, UnknownMethodError
        One line naming the option and what it applies to.
    """
    if args.threads < 1:
        raise CLIError(f"--threads must be at least 1, got {args.threads}")
    parse_prefix(args.prefix)
    spec = MethodSpec.parse(args.method)  # an unknown method or bad settings in its name: one line, exit 2
    name = spec.name
    learned, anticipating = name in LEARNER_METHODS, name in anticipate_args.METHODS
    pretrained = args.observer in LEARNED_OBSERVERS
    learner_opts = {opt: vars(args)[dest] is not None for opt, dest in _learner_options(args).items()}
    given = {"--budget": args.budget is not None, "--deam-warmup": args.deam_warmup is not None,
             "--cache-dir": args.cache_dir is not None, "--no-cache": bool(args.no_cache),
             **{opt: vars(args)[dest] is not None for opt, dest in anticipate_args.OPTIONS.items()}, **learner_opts}
    learners = "the learned agents (--method naive, demp, demp-fo)"
    anticipate = "the anticipating agent (--method anticipate, anticipate-h0, anticipate-h2)"
    applies = {"--budget": (learned or anticipating, f"{learners} and {anticipate}"),
               "--deam-warmup": (name == "deam", "--method deam"),
               "--cache-dir": (pretrained or anticipating, f"a pretrained observer (--observer lstm, gru, transformer, memory, bayes, ...-quick) and {anticipate}"),
               "--no-cache": (pretrained or anticipating, f"a pretrained observer (--observer lstm, gru, transformer, memory, bayes, ...-quick) and {anticipate}"),
               **{opt: (anticipating, anticipate) for opt in anticipate_args.OPTIONS},
               **{opt: (learned, learners) for opt in learner_opts}}
    if name == "naive":
        for opt in ("--meta-episodes", "--beta", "--first-order"):
            applies[opt] = (False, "--method demp (the naive agent has no meta level)")
    refuse_inapplicable(given, applies, f"--method {args.method} with --observer {args.observer}"
                        if not pretrained and (given["--cache-dir"] or given["--no-cache"]) else f"--method {args.method}")
    if (pretrained or anticipating) and not args.no_cache:
        cache_folder(args.cache_dir)  # before any pretraining: a cache that cannot be written fails now
    return spec


def _learner_options(args) -> dict[str, str]:
    """Option -> argparse dest of the learned agents' options present in this parser."""
    from .learner_args import _OPTIONS

    out = {opt: f"learner_{field}" for opt, (field, _t, _h) in _OPTIONS.items()}
    out["--first-order"] = "learner_first_order"
    return {o: d for o, d in out.items() if d in vars(args)}


def agent_label(agent, spec: MethodSpec) -> str:
    """What the run is called in text output: the agent's own name (the run header's ``agent``), with the
    settings written in ``--method`` when they are not part of it (``demp --first-order`` runs demp-fo)."""
    name = str(getattr(agent, "name", None) or spec.name)
    if name == spec.name:
        return spec.text
    return name + spec.text[len(spec.name):] if spec.options else name


def _setup(args, problem: Problem):
    import torch

    spec = check_options(args)
    torch.set_num_threads(int(args.threads))
    torch.manual_seed(int(args.seed))
    prefix = parse_prefix(args.prefix)
    update = {k: v for k, v in (("update_lr", args.update_lr), ("update_steps", args.update_steps),
                                ("rehearsal_ratio", args.rehearsal)) if v is not None}
    agent = anticipate_args.agent_from_args(args, spec, problem)
    if agent is None:  # the registry's one route, with the command line's learner options as overrides
        warmup = DEAM_RDPP_WARMUP if args.deam_warmup is None else args.deam_warmup
        agent = make_agent(spec, problem, args.seed, deam_warmup=warmup, overrides=learner_overrides(args, spec))
    built = build_observer(args.observer, problem, args.seed, update=update, log=None if args.quiet else _log,
                           cache_dir=args.cache_dir, use_cache=not args.no_cache, progress=not args.quiet)
    observer = built.observer
    if built.cache_key is not None:
        # the command line's runs record the key among the observer's settings as well (their headers
        # always have; the experiment runner's record it as observer_hash only)
        observer.cache_key = built.cache_key
    return spec, prefix, agent, observer


def _cmd_rdpp(args) -> int:
    check_episodes(args.episodes)
    out = output_file(args.out, "--out")
    check_free_space(out.parent, args.episodes)
    problem = problem_from_args(args)
    spec, prefix, agent, observer = _setup(args, problem)
    start = observer_identity(observer)  # before the run fine-tunes it, as the header records it
    t0 = time.perf_counter()
    prefix_by = getattr(args, "prefix_by", "steps")
    header = run_header(problem, agent, observer, args.seed, prefix, args.resample_goal, args.step_cap,
                        _header_extra(observer), prefix_by)
    records = None if args.fresh else finished_records(out, header, args.episodes)
    if records is not None:  # a finished run: summarised from its file at once, not replayed
        if not args.quiet:
            _log(f"{out}: the run is complete ({args.episodes} episodes); summarised from the file without "
                 f"replaying it (--fresh runs it again)")
    else:
        records = run_rdpp(problem, agent, observer, args.episodes, args.seed, prefix, out,
                           resample_true_goal=args.resample_goal, step_cap_factor=args.step_cap,
                           progress=not args.quiet, resume=not args.fresh, header_extra=_header_extra(observer),
                           prefix_by=prefix_by)
    s = summarize(records)
    s.update({"method": args.method, "agent": agent_label(agent, spec), "observer": str(args.observer), "seed": args.seed, "problem": problem.name,
              "prefix_range": list(prefix), "out": str(out), "wall_s": time.perf_counter() - t0,
              "observer_hash": getattr(observer, "cache_key", None),
              "observer_weights_sha256": start.get("observer_weights_sha256")})
    if args.json:
        print_json(s)
    else:
        print(f"{problem.name}: {agent_label(agent, spec)} for {s['episodes']} episodes against {args.observer} "
              f"(seed {args.seed})")
        w, n = s["window"], s["episodes"]
        ends = (f"over all {n} episodes {s['p_true_mean']:.3f}" if n <= w else
                f"episodes 1-{w} {s['p_true_first']:.3f}, {n - w + 1}-{n} {s['p_true_last']:.3f}"
                + (" (overlapping)" if n < 2 * w else ""))
        print(f"  P(G*|ζ) {ends}; argmax = G* in {s['accuracy'] * 100:.0f}% of episodes")
        print(f"  cost ratio {s['cost_ratio_mean']:.3f}; steps after LDP {s['steps_after_ldp_mean']:.1f}; "
              f"{s['truncated']} truncated; records in {out}")
        t = s["timing_mean_s"]
        print(f"  per episode: agent {t.get('agent_s', 0) * 1e3:.1f} ms, observer {t.get('observe_s', 0) * 1e3:.1f} ms, "
              f"update {t.get('update_s', 0) * 1e3:.1f} ms")
    return 0


def _cmd_pirate(args) -> int:
    if not (args.problem or args.map or args.start or args.goals):
        args.problem = "pirate-49"
    problem = problem_from_args(args)
    points = parse_interactions(args.interactions)
    if args.trials < 1 or (args.pirates is not None and args.pirates < 1):
        raise CLIError("--trials and --pirates must be at least 1")
    rule = args.pirate_rule or DEFAULT_PIRATE_RULE
    if rule not in PIRATE_RULES:
        raise CLIError(f"unknown --pirate-rule {rule!r}; choose one of {', '.join(PIRATE_RULES)}")
    if rule not in pirate_rules_for(problem):  # before any observer is pretrained
        PirateWorld.of(problem, rule)  # raises the domain's refusal, naming the rules that run
    if args.pirates is not None and pirate_rule(rule).fixed_starts:
        raise CLIError(f"--pirate-rule {rule} places one pirate on every wrong goal; leave out --pirates")
    pirates = 1 if args.pirates is None else args.pirates
    out = output_file(args.out, "--out") if args.out else None
    spec, prefix, agent, observer = _setup(args, problem)
    t0 = time.perf_counter()
    study = run_pirate_study(problem, agent, observer, points, args.trials, pirates, args.seed, prefix,
                             out, progress=not args.quiet, step_cap_factor=args.step_cap,
                             header_extra={**_header_extra(observer), "pirate_rule": rule}, rule=rule)
    out = {
        "capture_probability": {str(n): p for n, p in study.capture_probability.items()},
        "capture_ci": {str(n): list(ci) for n, ci in study.capture_ci.items()},  # 95 % Wilson
        # the omniscient and the blind pirate on the same trials (same walks and start cells)
        "reference_capture": {name: {str(n): p for n, p in by.items()} for name, by in study.reference_capture.items()},
        "reference_ci": {name: {str(n): list(r.to_dict()["reference_ci"][name]) for n, r in study.results.items()}
                         for name in study.reference_capture},
        "pirate_rule": rule,
        "method": args.method,
        "observer": str(args.observer),
        "problem": problem.name,
        "seed": args.seed,
        "trials": args.trials,
        "pirates": next(iter(study.results.values())).pirates,
        "episodes": len(study.records),
        "reached_goal": {str(n): float(r.reached_goal.mean()) for n, r in study.results.items()},
        "protocol": summarize(study.records) if study.records else {"episodes": 0},
        "wall_s": time.perf_counter() - t0,
    }
    if args.json:
        print_json(out)
    else:
        print(f"{problem.name}: {agent_label(agent, spec)} against {args.observer}, {out['pirates']} pirate(s), "
              f"{args.trials} trials (seed {args.seed}, rule {rule})")
        for n, p in study.capture_probability.items():
            lo, hi = study.capture_ci[n]
            ref = study.results[n].reference_capture
            print(f"  after {n:4d} interactions: capture probability {p:.2f} (95% CI {lo:.2f}-{hi:.2f}); "
                  f"omniscient pirate {ref['omniscient']:.2f}, blind pirate {ref['blind']:.2f}")
    return 0
