"""Command-line pieces of the anticipating agent (``--method anticipate``; :mod:`learners.anticipate`).

``dpp.cli.rdpp`` hooks these in with three calls: :func:`register_methods` (the method names, for
``make_agent`` and the experiment runner), :func:`add_args` (the flags) and :func:`agent_from_args`
(the agent with the flags applied).

Methods: ``anticipate`` (look-ahead ``h = 10`` with first-order dynamics by default, or ``--horizon``,
``--dynamics``), ``anticipate-h0`` (the greedy ablation, ``h = 0``) and ``anticipate-h2`` (``h = 2``,
every future update simulated), so that a comparison can list them without flags.
"""

from __future__ import annotations

import argparse
from typing import Callable

from dpp.problem import Problem

from .common import CLIError

__all__ = ["METHODS", "DEFAULT_HORIZON", "HELP_DEFAULTS", "agent_name", "register_methods", "add_args", "agent_from_args", "make_anticipating_agent"]

#: Method names of the anticipating agent: (horizon, dynamics) of each (None: the defaults).
METHODS = {"anticipate": (None, None), "anticipate-h0": (0, None), "anticipate-h2": (2, "exact")}
#: Look-ahead of ``--method anticipate`` without ``--horizon``.
DEFAULT_HORIZON = 10
#: Defaults of :class:`learners.anticipate.AnticipateConfig` shown in ``--help`` (kept equal by a test;
#: the help does not import torch to read them).
HELP_DEFAULTS = {"horizon": DEFAULT_HORIZON, "dynamics": "linear", "candidates": 8, "pool": 16}


def make_anticipating_agent(problem: Problem | None, seed: int, horizon: int | None = None, budget: float | None = None,
                            future: str | None = None, candidates: int | None = None, pool: int | None = None,
                            dynamics: str | None = None, quick: bool = False, cache_dir=None, use_cache: bool = True,
                            prepare: bool = True):
    """An :class:`learners.anticipate.AnticipatingAgent`; with a problem, its surrogate is pretrained now.

    Raises
    ------
    CLIError
        A setting out of range (the message names the flag).
    """
    from dpp.errors import DPPError
    from learners.anticipate import AnticipateConfig, AnticipatingAgent
    from learners.surrogate import SurrogateConfig

    h = DEFAULT_HORIZON if horizon is None else horizon
    given = {k: v for k, v in (("future", future), ("candidates", candidates), ("pool", pool), ("dynamics", dynamics))
             if v is not None}
    try:
        config = AnticipateConfig(horizon=h, budget=budget, surrogate=SurrogateConfig(quick=quick), **given)
    except DPPError as exc:
        flag = next((f for f in ("horizon", "budget", "future", "candidates", "pool", "dynamics")
                     if str(exc).startswith(f)), None)
        raise CLIError(f"--{flag}: {exc}" if flag else str(exc)) from None
    agent = AnticipatingAgent(config, seed, cache_dir=cache_dir, use_cache=use_cache)
    agent.name = agent_name(h, dynamics)
    if problem is not None and prepare:
        agent.prepare(problem)
    return agent


def agent_name(horizon: int, dynamics: str | None = None) -> str:
    """The method name of these look-ahead settings (``anticipate-hH-DYNAMICS`` when none is registered)."""
    d = dynamics or HELP_DEFAULTS["dynamics"]
    for name, (mh, md) in METHODS.items():
        mh = DEFAULT_HORIZON if mh is None else mh
        if mh == horizon and (horizon == 0 or (md or HELP_DEFAULTS["dynamics"]) == d):  # h = 0 looks nowhere
            return name
    return f"anticipate-h{horizon}-{d}"


def register_methods(register_agent: Callable[[str, Callable], None]) -> None:
    """Register ``anticipate`` and ``anticipate-h0`` with ``register_agent(name, factory(problem, seed))``."""
    for name, (horizon, dynamics) in METHODS.items():
        def factory(problem, seed, horizon=horizon, dynamics=dynamics):
            return make_anticipating_agent(problem, seed, horizon, dynamics=dynamics)

        register_agent(name, factory)


def add_args(p: argparse.ArgumentParser) -> None:
    """The flags of ``--method anticipate`` (ignored by the other methods)."""
    g = p.add_argument_group("anticipating agent (--method anticipate / anticipate-h0)")
    g.add_argument("--horizon", type=int, metavar="H",
                   help=f"episodes of look-ahead against the agent's model of the observer (default {DEFAULT_HORIZON}; "
                        "0 = greedy against the current model)")
    g.add_argument("--budget", type=float, metavar="C",
                   help="largest cost ratio of a candidate route (default: AM's cost ratio on the problem)")
    g.add_argument("--future", choices=("greedy", "repeat"),
                   help="the agent's simulated future routes: its own greedy choices (default) or the same route again")
    g.add_argument("--dynamics", choices=("exact", "linear"),
                   help="simulate every future update of the observer model (exact) or roll out one-step "
                        f"sensitivities (linear; cheap for long horizons) (default {HELP_DEFAULTS['dynamics']})")
    g.add_argument("--candidates", type=int, metavar="N",
                   help=f"routes looked ahead from (default {HELP_DEFAULTS['candidates']})")
    g.add_argument("--pool", type=int, metavar="N",
                   help=f"routes the simulated greedy future chooses from (default {HELP_DEFAULTS['pool']})")
    g.add_argument("--surrogate", choices=("full", "quick"), default="full",
                   help="the agent's own observer model: the default recipe (full) or the small one (quick; tests)")


def agent_from_args(args: argparse.Namespace, problem: Problem):
    """The anticipating agent the flags describe, or None when ``args.method`` is another method."""
    if args.method not in METHODS:
        return None
    horizon = args.horizon if args.horizon is not None else METHODS[args.method][0]
    dynamics = args.dynamics if args.dynamics is not None else METHODS[args.method][1]
    return make_anticipating_agent(problem, args.seed, horizon, args.budget, args.future, args.candidates, args.pool,
                                   dynamics, quick=args.surrogate == "quick", cache_dir=args.cache_dir,
                                   use_cache=not args.no_cache)

