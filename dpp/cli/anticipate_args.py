"""Command-line pieces of the anticipating agent (``--method anticipate``; :mod:`learners.anticipate`).

``dpp.cli.rdpp`` hooks these in with three calls: :func:`register_methods` (the method names, for
``make_agent`` and the experiment runner), :func:`add_args` (the flags) and :func:`agent_from_args`
(the agent with the flags applied).

Methods: ``anticipate`` (look-ahead ``h = 2`` by default, or ``--horizon``) and ``anticipate-h0`` (the
greedy ablation, ``h = 0``), so that a comparison can list both without flags.
"""

from __future__ import annotations

import argparse
from typing import Callable

from dpp.problem import Problem

from .common import CLIError

__all__ = ["METHODS", "DEFAULT_HORIZON", "register_methods", "add_args", "agent_from_args", "make_anticipating_agent"]

#: Method names of the anticipating agent and the look-ahead each has by default.
METHODS = {"anticipate": None, "anticipate-h0": 0}
#: Look-ahead of ``--method anticipate`` without ``--horizon``.
DEFAULT_HORIZON = 2


def make_anticipating_agent(problem: Problem | None, seed: int, horizon: int | None = None, budget: float | None = None,
                            future: str = "greedy", candidates: int = 6, pool: int = 16, quick: bool = False,
                            cache_dir=None, use_cache: bool = True, prepare: bool = True):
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
    try:
        config = AnticipateConfig(horizon=h, budget=budget, future=future, candidates=candidates, pool=pool,
                                  surrogate=SurrogateConfig(quick=quick))
    except DPPError as exc:
        flag = next((f for f in ("horizon", "budget", "future", "candidates", "pool") if str(exc).startswith(f)), None)
        raise CLIError(f"--{flag}: {exc}" if flag else str(exc)) from None
    agent = AnticipatingAgent(config, seed, cache_dir=cache_dir, use_cache=use_cache)
    agent.name = "anticipate" if h == DEFAULT_HORIZON else f"anticipate-h{h}"
    if problem is not None and prepare:
        agent.prepare(problem)
    return agent


def register_methods(register_agent: Callable[[str, Callable], None]) -> None:
    """Register ``anticipate`` and ``anticipate-h0`` with ``register_agent(name, factory(problem, seed))``."""
    for name, horizon in METHODS.items():
        def factory(problem, seed, horizon=horizon):
            return make_anticipating_agent(problem, seed, horizon)

        register_agent(name, factory)


def add_args(p: argparse.ArgumentParser) -> None:
    """The flags of ``--method anticipate`` (ignored by the other methods)."""
    g = p.add_argument_group("anticipating agent (--method anticipate / anticipate-h0)")
    g.add_argument("--horizon", type=int, metavar="H",
                   help=f"episodes of look-ahead against the agent's model of the observer (default {DEFAULT_HORIZON}; "
                        "0 = greedy against the current model)")
    g.add_argument("--budget", type=float, metavar="C",
                   help="largest cost ratio of a candidate route (default: AM's cost ratio on the problem)")
    g.add_argument("--future", choices=("greedy", "repeat"), default="greedy",
                   help="the agent's simulated future routes: its own greedy choices (default) or the same route again")
    g.add_argument("--candidates", type=int, default=6, metavar="N", help="routes looked ahead from (default 6)")
    g.add_argument("--pool", type=int, default=16, metavar="N",
                   help="routes the simulated future chooses from (default 16)")
    g.add_argument("--surrogate", choices=("full", "quick"), default="full",
                   help="the agent's own observer model: the default recipe (full) or the small one (quick; tests)")


def agent_from_args(args: argparse.Namespace, problem: Problem):
    """The anticipating agent the flags describe, or None when ``args.method`` is another method."""
    if args.method not in METHODS:
        return None
    horizon = args.horizon if args.horizon is not None else METHODS[args.method]
    return make_anticipating_agent(problem, args.seed, horizon, args.budget, args.future, args.candidates, args.pool,
                                   quick=args.surrogate == "quick", cache_dir=args.cache_dir,
                                   use_cache=not args.no_cache)
