"""Command-line options of the learned agents (``--method frozen``, ``naive``, ``demp`` and ``demp-fo``).

The method name may carry settings too (``--method demp:M=4``; :mod:`dpp.game.registry`); they apply on
top of the options, and a setting given both ways must agree.

:func:`add_learner_args` adds the options to the ``rdpp`` / ``pirate`` parsers; :func:`learner_overrides`
turns the settings given on the command line into the overrides with which the registry
(:func:`dpp.game.registry.make_agent`, the one route to an agent) builds it.  Every setting is recorded in the
run header through the agent's ``describe()``.
"""

from __future__ import annotations

import argparse

from learners.config import ACTOR_DATA, ACTOR_OPTIMIZERS, INITS, META_QUERIES, PROFILES, LearnerConfig, profile_config

from dpp.game.registry import MethodSpec

from .common import CLIError

__all__ = ["LEARNER_METHODS", "add_learner_args", "learner_config_from_args", "learner_overrides"]

#: ``demp-fo`` is DeMP with ``--first-order`` preset (a method name for comparisons).
LEARNER_METHODS = ("frozen", "naive", "demp", "demp-fo")

#: option -> (LearnerConfig field, type, help).
_OPTIONS = {
    "--init": ("init", str, "teacher of the behaviour-cloning initialisation: am (default) or honest"),
    "--meta-episodes": ("meta_episodes", int, "M, episodes per meta-level update of DeMP (default 2)"),
    "--alpha": ("alpha", float, "episode-level learning rate α (default 1e-3)"),
    "--beta": ("beta", float, "meta-level learning rate β of DeMP (default 1e-4)"),
    "--lam": ("lam", float, "λ, weight of the KL(O(ζ) ‖ Unif) regulariser (default 0.1)"),
    "--inner-steps": ("inner_steps", int, "actor steps per episode-level adaptation (default 1)"),
    "--actor-optimizer": ("actor_optimizer", str, "episode-level actor step: sgd (the paper's plain step; default) or adam"),
    "--actor-data": ("actor_data", str, "data of the actor loss: episode (the episode's own states; default) or replay "
                                        "(a replay batch per actor step)"),
    "--mc-mix": ("mc_mix", float, "weight of the Monte-Carlo return in the critic target (default 0: one-step TD)"),
    "--meta-optimizer": ("meta_optimizer", str, "DeMP's meta-level step: sgd (the paper's; default) or adam (MAML's outer loop)"),
    "--meta-query": ("meta_query", str, "DeMP's meta-loss data: block (the block's own states; default) or next "
                                        "(one more episode walked with θ(M))"),
    "--hidden": ("hidden", int, "width of the two hidden layers of actor and critics (default 128)"),
    "--gamma": ("gamma", float, "discount factor (default 0.99)"),
    "--critic-updates": ("critic_updates", int, "SAC critic/temperature steps after each episode (default 8)"),
    "--batch-size": ("batch_size", int, "replay batch size (default 64)"),
    "--buffer-size": ("buffer_size", int, "replay capacity in transitions (default 50000)"),
    "--critic-lr": ("critic_lr", float, "Adam learning rate of the critics (default 3e-4)"),
    "--temperature-lr": ("temperature_lr", float, "Adam learning rate of log α_H (default 3e-4)"),
    "--init-temperature": ("init_temperature", float, "initial SAC temperature α_H (default 0.02)"),
    "--target-entropy": ("target_entropy", float, "target entropy as a fraction of log(legal moves) (default 0.3)"),
    "--polyak": ("polyak", float, "Polyak rate ρ of the target critics (default 0.005)"),
    "--bc-starts": ("bc_starts", int, "random starts of the imitation data (default 120)"),
    "--bc-steps": ("bc_steps", int, "behaviour-cloning Adam steps (default 1500)"),
    "--warm-steps": ("warm_steps", int, "critic warm-start steps (default 400)"),
}


def add_learner_args(parser: argparse.ArgumentParser) -> None:
    """The options of ``--method naive|demp`` (an option left out keeps the :class:`LearnerConfig` default)."""
    g = parser.add_argument_group("learned agents (--method frozen, naive or demp)")
    g.add_argument("--profile", dest="learner_profile", choices=tuple(PROFILES), default=None,
                   help="named settings the other learner options change: paper (the paper's literal settings; "
                        "default) or adaptive (a learner that learns within 400 episodes); also NAME:profile=P")
    choices = {"init": INITS, "actor_optimizer": ACTOR_OPTIMIZERS, "actor_data": ACTOR_DATA, "meta_query": META_QUERIES,
               "meta_optimizer": ACTOR_OPTIMIZERS}
    for opt, (field, typ, help_) in _OPTIONS.items():
        kw = {"choices": choices[field]} if field in choices else {}
        g.add_argument(opt, dest=f"learner_{field}", type=typ, default=None, help=help_,
                       metavar="|".join(choices[field]) if field in choices else ("N" if typ is int else "X"), **kw)
    parser.add_argument("--budget", type=float, metavar="C",
                        help="the agent's cost budget as a cost ratio: a learned agent (naive, demp) lets the honest "
                             "planner finish its walk past it (default 2); the anticipating agent picks only routes "
                             "within it (default: AM's cost ratio on the problem)")
    g.add_argument("--first-order", dest="learner_first_order", action="store_true", default=None,
                   help="DeMP's first-order variant (meta-gradient without the Hessian terms)")
    g.add_argument("--meta-carry", dest="learner_meta_carry", action="store_true", default=None,
                   help="DeMP: start each block from θ(M) − β∇ (carry the adaptation) instead of the meta-updated θ(0)")


def learner_config_from_args(args, spec: MethodSpec) -> LearnerConfig:
    """The :class:`LearnerConfig` of the options given for the method ``spec`` (``--method`` parsed once:
    :func:`dpp.cli.rdpp.check_options`); CLIError on a bad value or a misplaced option.

    Settings written in the method name (``--method demp:M=4``) are applied later, by the registry; a
    setting given both ways must agree.
    """
    given = {k[len("learner_"):]: v for k, v in vars(args).items() if k.startswith("learner_") and v is not None}
    profile = given.pop("profile", None)
    method = spec.name
    if getattr(args, "budget", None) is not None and method in LEARNER_METHODS:
        given["budget"] = args.budget  # --budget is shared with the anticipating agent
    typed = dict(spec.settings)
    for name, value in typed.items():
        if name in given and given[name] != value:
            raise CLIError(f"{name} is given both in --method {args.method!r} ({value}) and as an option "
                           f"({given[name]}); give it once")
    if (given or profile) and method not in LEARNER_METHODS:
        named = sorted(given) + (["profile"] if profile else [])
        raise CLIError(f"options of the learned agents ({', '.join(named)}) need --method frozen, naive or demp, "
                       f"not {method!r}")
    if profile and "profile" in typed and typed["profile"] != profile:
        raise CLIError(f"profile is given both in --method {args.method!r} ({typed['profile']}) and as --profile "
                       f"({profile}); give it once")
    meta_only = {"meta_episodes", "beta", "first_order", "meta_query", "meta_optimizer", "meta_carry"} & set(given)
    if meta_only and method in ("naive", "frozen"):  # (demp-fo takes them: it is DeMP)
        raise CLIError(f"{', '.join(sorted(meta_only))} only apply to --method demp (the {method} agent has no meta level)")
    learning = {"alpha", "inner_steps", "actor_optimizer", "actor_data", "mc_mix", "critic_updates"} & set(given)
    if learning and method == "frozen":
        raise CLIError(f"{', '.join(sorted(learning))} do not apply to --method frozen (its policy never updates)")
    try:
        return profile_config(profile or "paper").replace(**given)
    except Exception as exc:  # TrainingError: a bad value, named with its range
        raise CLIError(str(exc)) from None


def learner_overrides(args, spec: MethodSpec) -> dict:
    """The learned agent's settings the command line's options change (``{}`` when none does, or when
    ``spec`` is not a learned agent): the ``overrides`` of :func:`dpp.game.registry.make_agent`, which
    builds the agent through the registry's one route (settings in the method name included).  The
    registry itself is never changed, so one command's options cannot leak into the next.
    """
    changed = learner_config_from_args(args, spec).changed_fields()  # refuses options another method does not take
    return changed if spec.name in LEARNER_METHODS else {}
