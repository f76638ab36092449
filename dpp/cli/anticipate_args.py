"""Command-line pieces of the anticipating agent (``--method anticipate``; :mod:`learners.anticipate`).

``dpp.cli.rdpp`` hooks these in with two calls: :func:`add_args` (the flags) and :func:`agent_from_args`
(the agent with the flags applied).  The method names are registered in :mod:`dpp.game.registry` (by
reference to :mod:`learners.anticipate`, so the experiment runner's workers can build them); ``--budget``
is shared with the learned agents (``dpp.cli.learner_args``).

Methods: ``anticipate`` (greedy, ``h = 0``, by default, or ``--horizon``, ``--dynamics``: look-ahead was
found no better than greedy, ``results/lookahead/``), ``anticipate-h0`` (the same greedy agent by name),
``anticipate-h10`` (``h = 10`` with first-order dynamics, the default until that study) and
``anticipate-h2`` (``h = 2``, every future update simulated), so that a comparison can list them without
flags.
"""

from __future__ import annotations

import argparse

from dpp.game.registry import MethodSpec, make_agent
from dpp.problem import Problem

from .common import elapsed_bar

__all__ = ["METHODS", "DEFAULT_HORIZON", "HELP_DEFAULTS", "SURROGATE_CHOICES", "OPTIONS", "add_args", "agent_from_args"]

#: Method names of the anticipating agent (their settings: ``learners.anticipate.ANTICIPATE_METHODS``;
#: the registry of the repeated game builds them by reference with the defaults).
METHODS = ("anticipate", "anticipate-h0", "anticipate-h2", "anticipate-h10")
#: Look-ahead of ``--method anticipate`` without ``--horizon``: 0, the greedy agent, since look-ahead
#: (h = 10) was found no better against the default LSTM, a 10x-rate LSTM and the memory observer
#: (results/lookahead/README.md); ``anticipate-h10`` is the earlier default.
DEFAULT_HORIZON = 0
#: Defaults of :class:`learners.anticipate.AnticipateConfig` shown in ``--help`` (kept equal by a test;
#: the help does not import torch to read them).
HELP_DEFAULTS = {"horizon": DEFAULT_HORIZON, "dynamics": "linear", "candidates": 8, "pool": 16}
#: The flags of the anticipating agent -> their argparse dest (every one defaults to None, so that one given
#: to another method is refused: ``dpp.cli.rdpp.check_options``).
#: ``--surrogate`` choices (``learners.anticipate.surrogate_choice`` reads them; listed here so that the
#: help does not import torch): the LSTM's recipes, then every observer family and the ensemble.
SURROGATE_CHOICES = ("full", "quick") + tuple(f"{f}{q}" for f in ("lstm", "gru", "transformer", "memory", "ensemble")
                                            for q in ("", "-quick"))
OPTIONS = {"--horizon": "horizon", "--future": "future", "--dynamics": "dynamics", "--candidates": "candidates",
           "--pool": "pool", "--surrogate": "surrogate"}


def add_args(p: argparse.ArgumentParser) -> None:
    """The flags of ``--method anticipate`` (refused with the other methods)."""
    g = p.add_argument_group("anticipating agent (--method anticipate / anticipate-h0)")
    g.add_argument("--horizon", type=int, metavar="H",
                   help=f"episodes of look-ahead against the agent's model of the observer (default {DEFAULT_HORIZON}; "
                        "0 = greedy against the current model)")
    g.add_argument("--future", choices=("greedy", "repeat"),
                   help="the agent's simulated future routes: its own greedy choices (default) or the same route again")
    g.add_argument("--dynamics", choices=("exact", "linear"),
                   help="simulate every future update of the observer model (exact) or roll out one-step "
                        f"sensitivities (linear; cheap for long horizons) (default {HELP_DEFAULTS['dynamics']})")
    g.add_argument("--candidates", type=int, metavar="N",
                   help=f"routes looked ahead from (default {HELP_DEFAULTS['candidates']})")
    g.add_argument("--pool", type=int, metavar="N",
                   help=f"routes the simulated greedy future chooses from (default {HELP_DEFAULTS['pool']})")
    g.add_argument("--surrogate", choices=SURROGATE_CHOICES, default=None, metavar="MODEL",
                   help="the agent's own observer model: the LSTM's default recipe (full; default) or its small one "
                        "(quick; tests); or an observer family (lstm, gru, transformer, memory), pretrained by its own "
                        "recipe, or ensemble (lstm, transformer and memory, weighted online by how well each tracks "
                        "the feedback), each with -quick for the small recipe")


def agent_from_args(args: argparse.Namespace, spec: MethodSpec, problem: Problem):
    """The anticipating agent the flags describe, or None when ``spec`` (``--method``, parsed once) is
    another method."""
    if spec.name not in METHODS:
        return None
    # the one route from a method to an agent (the registry), the flags as overrides of the name's defaults
    flags = {"horizon": args.horizon, "budget": args.budget, "future": args.future, "candidates": args.candidates,
             "pool": args.pool, "dynamics": args.dynamics}
    overrides = {k: v for k, v in flags.items() if v is not None}
    overrides.update(quick=args.surrogate == "quick", cache_dir=args.cache_dir, use_cache=not args.no_cache,
                     prepare=False)
    if args.surrogate not in (None, "full", "quick"):  # FAMILY[-quick] or ensemble[-quick]
        family, quick = (args.surrogate[:-6], True) if args.surrogate.endswith("-quick") else (args.surrogate, False)
        overrides.update(quick=quick, family=family)
    agent = make_agent(spec, problem, args.seed, overrides=overrides)  # a bad value: DPPError naming the flag
    # its own observer model is pretrained here the first time (about 25 s; cached after): an epoch bar,
    # then a line with the seconds the whole preparation (with the route library) took
    quiet = getattr(args, "quiet", False)
    with elapsed_bar("anticipating agent: its own observer model (cached after the first run) and route library",
                     enabled=not quiet, ticking=False):
        agent.prepare(problem, progress=not quiet)
    return agent

