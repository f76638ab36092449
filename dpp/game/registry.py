"""Planners, agents and observers of the repeated game by name.

The command line (``dpp.cli``), the experiment runner (:mod:`dpp.game.experiment`) and the examples
build their players here, so that one name means one configuration everywhere.

* :func:`make_planner`: the single-shot planners ``honest``, ``am``, ``deam`` (test-time DEAM: argmax
  selection, pruning constant 0) and ``ds1``–``ds4``.
* :func:`make_agent`: protocol agents.  The static baselines wrap their planner in a
  :class:`~dpp.game.protocol.PlannerAgent`; ``deam`` is the softmax form with the reference
  schedules (:data:`DEAM_RDPP_SETTINGS`), which continue across episodes.  More agents (the learned
  policies) are added with :func:`register_agent`.
* :func:`make_cost_observer`: the static cost-based observers; :func:`with_update_settings` sets the
  online-update options of a learned one.

Settings in a method name
-------------------------
A registered agent that declares settings (``register_agent(..., settings=...)``: the learned ``naive``,
``demp`` and ``demp-fo``) takes them in its name, ``NAME:KEY=VALUE[:KEY=VALUE ...]``, e.g. ``demp:M=4``
(DeMP with M = 4 episodes per meta-update; ``M`` is short for ``meta_episodes``) or
``demp:meta_episodes=8:beta=1e-3``.  The keys are the fields of :class:`learners.LearnerConfig`.  Such a
name is a method of its own everywhere a method name goes (``python -m dpp experiment --methods
demp:M=1,demp:M=2,demp:M=4,demp:M=8``, ``python -m dpp rdpp --method demp:M=4``); :func:`parse_method`
splits it, :func:`agent_factory` validates it and resolves it to a picklable factory (a
``functools.partial`` of the registered module-level factory with the settings as keyword arguments).
Unknown keys, keys an agent does not take and bad values raise :class:`UnknownMethodError` naming them.
The name contains no shell metacharacters (no quoting needed); the experiment runner names its files by
:func:`method_file_name`.
"""

from __future__ import annotations

import functools
import importlib
import math
from typing import Callable

from dpp.errors import DPPError
from dpp.problem import Problem

from .protocol import PlannerAgent

__all__ = [
    "UnknownMethodError",
    "PLANNER_METHODS",
    "PAPER_METHODS",
    "COST_OBSERVERS",
    "DEAM_RDPP_SETTINGS",
    "DEAM_RDPP_WARMUP",
    "RDPP_REHEARSAL",
    "make_planner",
    "make_cost_observer",
    "register_agent",
    "agent_methods",
    "parse_method",
    "method_settings",
    "method_file_name",
    "takes_settings",
    "register_default_agents",
    "agent_factory",
    "make_agent",
    "with_update_settings",
    "COST_OBSERVER_SETTINGS",
    "cost_observer_settings",
    "is_cost_observer",
]


class UnknownMethodError(DPPError):
    """A planner, agent or observer name that is not known."""


#: The static planners by name.
PLANNER_METHODS = ("honest", "am", "deam", "ds1", "ds2", "ds3", "ds4")
#: The agents compared in the paper's experiments, in its order.
PAPER_METHODS = ("honest", "am", "deam", "naive", "demp")
#: The cost-based observers by name.
COST_OBSERVERS = ("am", "deam", "ms-simple", "ms-minimal", "ms-complex")

#: DEAM in the repeated setting: stochastic (softmax) selection, the reference schedules per episode.
DEAM_RDPP_SETTINGS = {"mode": "softmax", "tau": 1.0, "tau_decay": 0.99, "prune": -20.0, "prune_decay": 0.975}
#: DEAM enters the repeated game as a trained agent: its schedules start where this many training
#: episodes of the reference schedule leave them (τ = 0.99^200 ≈ 0.134, c = −20·0.975^200 ≈ −0.126) and
#: keep decaying across RDPP episodes.  With exact Q fields, DEAM's training only anneals τ and c, so
#: this equals a DEAM agent trained for 200 episodes.  From the untrained start (0) most of the first
#: hundred walks wander to the step cap (cost ratio ≈ 5).
DEAM_RDPP_WARMUP = 200
#: Rehearsal pretraining paths mixed into each online update of a learned observer in the experiments.
#: With 0 (the paper's literal protocol) the true goal never changes, so the observer's best answer is
#: a constant: on standard-49 it says G* from the start cell on within ~20 episodes for every agent
#: (P(G*|ζ) = 1.000 over the last 50 of 400 episodes, P(G*) = 0.99 before the first move).  With 4 it
#: keeps recognising the other goals and learns gradually, as in the paper's Figure 5.
RDPP_REHEARSAL = 4.0

_AGENT_FACTORIES: dict[str, Callable[[Problem, int], object]] = {}
_AGENT_SETTINGS: dict[str, Callable[[dict], dict] | str] = {}
#: Separates a method's name from its settings, and the settings from each other.
SETTINGS_SEPARATOR = ":"


def make_planner(method: str):
    """A single-shot planner object with ``plan(problem, rng) -> Trajectory`` for a method name.

    Raises
    ------
    UnknownMethodError
        Not one of :data:`PLANNER_METHODS`.
    """
    if method == "honest":
        from planners.honest import HonestPlanner

        return HonestPlanner()
    if method == "am":
        from planners.am import AMPlanner

        return AMPlanner()
    if method == "deam":
        from planners.deam import DEAMPlanner

        # Test-time DEAM as in Lewis & Miller's code: argmax selection with pruning constant c = 0
        # (training anneals c from -20 by c <- c * 0.975).  Without pruning (c = -inf) argmax DEAM
        # balances the goals back and forth until the step cap on every drl.GR problem.
        return DEAMPlanner(mode="argmax", prune=0.0)
    if method in ("ds1", "ds2", "ds3", "ds4"):
        from planners.masters_sardina import MastersSardinaPlanner

        return MastersSardinaPlanner(int(method[2]))
    raise UnknownMethodError(f"unknown method {method!r}; choose one of {', '.join(PLANNER_METHODS)}")


#: The settings each cost-based observer takes in its name (``ms-minimal:beta=1``): its rationality β
#: (AM's and Masters & Sardina's), DEAM's temperature T.
COST_OBSERVER_SETTINGS = {"am": ("beta",), "deam": ("T",), "ms-simple": ("beta",), "ms-minimal": ("beta",),
                          "ms-complex": ("beta",)}


def cost_observer_settings(name: str) -> tuple[str, dict[str, float]]:
    """``(base name, keyword arguments)`` of a cost-based observer's name, e.g. ``("ms-minimal",
    {"beta": 1.0})`` for ``ms-minimal:beta=1`` (:data:`COST_OBSERVER_SETTINGS`).

    Raises
    ------
    UnknownMethodError
        An unknown observer, an unknown setting, or a value that is not a positive finite number.

    Examples
    --------
    >>> cost_observer_settings("ms-minimal:beta=1")
    ('ms-minimal', {'beta': 1.0})
    >>> cost_observer_settings("am")
    ('am', {})
    """
    base, pairs = parse_method(name)
    if base not in COST_OBSERVERS:
        raise UnknownMethodError(f"unknown observer {name!r}; choose one of {', '.join(COST_OBSERVERS)} "
                                 f"(with settings, e.g. ms-minimal:beta=1)")
    out: dict[str, float] = {}
    for key, text in pairs.items():
        if key not in COST_OBSERVER_SETTINGS[base]:
            raise UnknownMethodError(f"observer {name!r}: {base} takes {', '.join(COST_OBSERVER_SETTINGS[base])}, "
                                     f"not {key!r}")
        try:
            value = float(text)
        except ValueError:
            value = float("nan")
        if not (math.isfinite(value) and value > 0):
            raise UnknownMethodError(f"observer {name!r}: {key} must be a positive number, got {text!r}")
        out[key] = value
    return base, out


def is_cost_observer(name: str) -> bool:
    """Whether ``name`` is a cost-based observer, with or without valid settings."""
    try:
        cost_observer_settings(name)
    except UnknownMethodError:
        return False
    return True


def make_cost_observer(name: str, problem: Problem):
    """A cost-based observer by name (:data:`COST_OBSERVERS`, optionally with settings:
    :func:`cost_observer_settings`).  Its ``name`` attribute is the full name given.

    Raises
    ------
    UnknownMethodError
        Unknown observer name or setting.
    """
    base, kw = cost_observer_settings(name)
    if base == "am":
        from observers.cost_based import AMObserver

        obs = AMObserver(problem, **kw)
    elif base == "deam":
        from observers.cost_based import DEAMObserver

        obs = DEAMObserver(problem, **({"temperature": kw["T"]} if kw else {}))
    else:
        from observers.masters_sardina import MastersSardinaObserver

        obs = MastersSardinaObserver(problem, form=base[3:], **kw)
    if kw:
        obs.name = str(name).strip()
    return obs


def register_agent(name: str, factory: Callable[[Problem, int], object] | str,
                   settings: Callable[[dict], dict] | str | None = None) -> None:
    """Make agent ``name`` available: ``factory(problem, seed)`` returns a protocol agent.

    ``factory`` may also be a string ``"module:function"``, imported when first used; a module-level
    function or such a string also works in the worker processes of the experiment runner (it is
    sent by reference and imported there).

    ``settings`` (a callable or ``"module:function"``) makes the agent take settings in its name
    (``NAME:KEY=VALUE``, module docstring): ``settings({key: text})`` returns the typed keyword
    arguments of ``factory(problem, seed, **kwargs)`` or raises a :class:`~dpp.errors.DPPError`
    naming the bad key or value.  Without it (the default) the agent takes none.
    """
    name = str(name)
    if not name or any(c in name for c in f"{SETTINGS_SEPARATOR}=, "):
        raise DPPError(f"agent name {name!r} must be non-empty without ':', '=', ',' or spaces")
    _AGENT_FACTORIES[name] = factory
    if settings is None:
        _AGENT_SETTINGS.pop(name, None)
    else:
        _AGENT_SETTINGS[name] = settings


def agent_methods() -> tuple[str, ...]:
    """Every agent name: the static baselines, then the registered agents."""
    return tuple(PLANNER_METHODS) + tuple(n for n in _AGENT_FACTORIES if n not in PLANNER_METHODS)


def _unknown(method: str) -> UnknownMethodError:
    return UnknownMethodError(f"unknown method {method!r}; choose one of {', '.join(agent_methods())}")


def _resolve(ref):
    if isinstance(ref, str):
        module, _, attr = ref.partition(":")
        return getattr(importlib.import_module(module), attr)
    return ref


def _call_by_path(path: str, problem: Problem | None = None, seed: int = 0, **settings):
    return _resolve(path)(problem, seed, **settings)


def _call_with_settings(factory: Callable, settings: dict, problem: Problem | None = None, seed: int = 0):
    return factory(problem, seed, **settings)


def parse_method(method: str) -> tuple[str, dict[str, str]]:
    """Split ``NAME:KEY=VALUE:...`` into ``(NAME, {KEY: VALUE})`` (the values as written).

    Only the syntax is checked here; :func:`method_settings` checks the keys and values.

    Raises
    ------
    UnknownMethodError
        An empty name, a setting without ``=``, an empty key or value, or a key given twice.

    Examples
    --------
    >>> parse_method("demp:M=4:beta=1e-3")
    ('demp', {'M': '4', 'beta': '1e-3'})
    >>> parse_method("am")
    ('am', {})
    """
    text = str(method).strip()
    name, *parts = text.split(SETTINGS_SEPARATOR)
    if not name:
        raise UnknownMethodError(f"method {text!r} has no name before {SETTINGS_SEPARATOR!r}; e.g. demp:M=4")
    pairs: dict[str, str] = {}
    for part in parts:
        key, eq, value = part.partition("=")
        if not eq or not key.strip() or not value.strip():
            raise UnknownMethodError(
                f"method {text!r}: setting {part!r} must be KEY=VALUE, e.g. {name}:M=4 (settings are separated "
                f"by {SETTINGS_SEPARATOR!r})"
            )
        if key.strip() in pairs:
            raise UnknownMethodError(f"method {text!r} gives {key.strip()!r} twice")
        pairs[key.strip()] = value.strip()
    return name, pairs


def method_settings(method: str) -> tuple[str, dict]:
    """``(NAME, typed settings)`` of a method name, validated (``("demp", {"meta_episodes": 4})`` for
    ``demp:M=4``).

    Raises
    ------
    UnknownMethodError
        An unknown name, settings for an agent that takes none, an unknown key or a bad value.
    """
    name, pairs = parse_method(method)
    if name not in _AGENT_FACTORIES and name not in PLANNER_METHODS:
        raise _unknown(name if pairs else method)
    if not pairs:
        return name, {}
    if name not in _AGENT_SETTINGS:
        takes = [n for n in agent_methods() if n in _AGENT_SETTINGS]
        raise UnknownMethodError(
            f"method {method!r}: {name!r} takes no settings (those that do: {', '.join(takes) or 'none'})"
        )
    try:
        return name, dict(_resolve(_AGENT_SETTINGS[name])(pairs))
    except UnknownMethodError:
        raise
    except DPPError as exc:
        raise UnknownMethodError(f"method {method!r}: {exc}") from None


def takes_settings(name: str) -> bool:
    """Whether the agent ``name`` takes settings in its name (``demp`` does, ``am`` does not)."""
    return str(name) in _AGENT_SETTINGS


def method_file_name(method: str) -> str:
    """A file-name-safe form of a method name: letters, digits and ``- _ . =`` kept, anything else
    (the ``:`` of the settings) written ``_`` (``demp:M=4`` -> ``demp_M=4``)."""
    return "".join(c if (c.isalnum() or c in "-_.=") else "_" for c in str(method))


def _baseline_agent(method: str, problem: Problem | None = None, seed: int = 0, deam_warmup: int = DEAM_RDPP_WARMUP):
    if method == "deam":
        from planners.deam import DEAMPlanner

        if int(deam_warmup) != deam_warmup or deam_warmup < 0:
            raise DPPError(f"deam_warmup (--deam-warmup) must be an integer >= 0, got {deam_warmup}")
        planner = DEAMPlanner(**DEAM_RDPP_SETTINGS)
        for _ in range(int(deam_warmup)):
            planner.end_episode()
        return PlannerAgent(planner, name="deam")
    return PlannerAgent(make_planner(method), name=method)


def agent_factory(method: str, deam_warmup: int = DEAM_RDPP_WARMUP) -> Callable[[Problem, int], object]:
    """A picklable ``factory(problem, seed) -> agent`` for ``method`` (for worker processes).

    ``method`` may carry settings (``demp:M=4``, module docstring): the factory is then a
    ``functools.partial`` of the registered factory with the settings as keyword arguments.

    Raises
    ------
    UnknownMethodError
        Unknown method (the message lists the known ones), or bad settings.
    """
    name, settings = method_settings(method)
    if name in _AGENT_FACTORIES:
        factory = _AGENT_FACTORIES[name]
        if isinstance(factory, str):
            return functools.partial(_call_by_path, factory, **settings)
        return functools.partial(_call_with_settings, factory, settings) if settings else factory
    return functools.partial(_baseline_agent, name, deam_warmup=deam_warmup)


def make_agent(method: str, problem: Problem | None = None, seed: int = 0, deam_warmup: int = DEAM_RDPP_WARMUP):
    """A protocol agent by name (see the module docstring).

    ``deam_warmup`` is the number of reference-schedule episodes DEAM's τ and c are advanced by before
    the first RDPP episode (see :data:`DEAM_RDPP_WARMUP`).

    Raises
    ------
    UnknownMethodError
        Unknown method (the message lists the known ones).
    """
    return agent_factory(method, deam_warmup)(problem, seed)


def with_update_settings(observer, update: dict):
    """A learned observer with its online-update settings overridden (rehearsal default :data:`RDPP_REHEARSAL`)."""
    update = dict(update)
    if update.get("rehearsal_ratio") is None:
        update["rehearsal_ratio"] = RDPP_REHEARSAL
    return observer.with_config(**update)


# The learned agents (``learners``) with their default settings, by reference: imported on first use
# (torch loads only then), and picklable for the experiment runner's worker processes.  The CLI
# re-registers them with the settings given on its command line.
def register_default_agents() -> None:
    """(Re-)register the learned agents with their default settings, by reference: ``frozen`` (the
    learners' control), ``naive``, ``demp``, ``demp-fo`` (:mod:`learners.factories`; on continuous problems
    :mod:`learners.continuous_agents` / :mod:`learners.gaussian`, through :mod:`learners.dispatch`) and ``anticipate``, ``anticipate-h0``, ``anticipate-h2``
    (:mod:`learners.anticipate`).

    Done at import; call it again to undo an in-process re-registration.
    """
    # learners.dispatch's factories hand a grid problem to learners.factories' and build the
    # 16-heading (or Gaussian) agents on a continuous one
    register_agent("frozen", "learners.dispatch:make_frozen", settings="learners.config:frozen_settings")
    register_agent("naive", "learners.dispatch:make_naive", settings="learners.config:naive_settings")
    register_agent("demp", "learners.dispatch:make_demp", settings="learners.config:demp_settings")
    register_agent("demp-fo", "learners.dispatch:make_demp_fo", settings="learners.config:demp_fo_settings")
    register_agent("anticipate", "learners.anticipate:make_anticipate")
    register_agent("anticipate-h0", "learners.anticipate:make_anticipate_h0")
    register_agent("anticipate-h2", "learners.anticipate:make_anticipate_h2")


register_default_agents()
