"""Planners, agents and observers of the repeated game by name.

The command line (``dpp.cli``), the experiment runner (:mod:`dpp.game.experiment`) and the examples
build their players here, so that one name means one configuration everywhere.

* :func:`make_planner`: the single-shot planners ``honest``, ``am``, ``deam`` (test-time DEAM: argmax
  selection, pruning constant 0) and ``ds1``–``ds4``.
* :func:`make_agent`: protocol agents.  The static baselines wrap their planner in a
  :class:`~dpp.game.protocol.PlannerAgent`; ``deam`` is the softmax form with the reference
  schedules (:data:`DEAM_RDPP_SETTINGS`), which continue across episodes.  More agents (the learned
  policies) are added with :func:`register_agent`.
* :class:`MethodSpec`: a method name parsed and validated once; every function here takes one or a name.
* The observers by name (:func:`make_cost_observer`, :func:`with_update_settings`, ...) live in
  :mod:`dpp.game.observers` (:func:`dpp.game.observers.make_observer` builds every kind) and are
  re-exported here.

Settings in a method name
-------------------------
A registered agent that declares settings (``register_agent(..., settings=...)``: the learned ``naive``,
``demp`` and ``demp-fo``) takes them in its name, ``NAME:KEY=VALUE[:KEY=VALUE ...]``, e.g. ``demp:M=4``
(DeMP with M = 4 episodes per meta-update; ``M`` is short for ``meta_episodes``) or
``demp:meta_episodes=8:beta=1e-3``.  The keys are the fields of :class:`learners.LearnerConfig`.  Such a
name is a method of its own everywhere a method name goes (``python -m dpp experiment --methods
demp:M=1,demp:M=2,demp:M=4,demp:M=8``, ``python -m dpp rdpp --method demp:M=4``);
:meth:`MethodSpec.parse` splits and validates it once, :func:`agent_factory` resolves a spec to a
picklable factory (a ``functools.partial`` of the registered module-level factory with the settings as
keyword arguments).
Unknown keys, keys an agent does not take and bad values raise :class:`UnknownMethodError` naming them.
The name contains no shell metacharacters (no quoting needed); the experiment runner names its files by
:func:`method_file_name`.
"""

from __future__ import annotations

import functools
import importlib
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Callable, Mapping

from dpp.errors import DPPError
from dpp.problem import Problem

# the observers by name live in .observers; re-exported here, where callers have always found them
from .names import SETTINGS_SEPARATOR, UnknownMethodError, split_settings
from .observers import (COST_OBSERVER_SETTINGS, COST_OBSERVERS, RDPP_REHEARSAL, cost_observer_settings,
                        is_cost_observer, make_cost_observer, with_update_settings)
from .protocol import PlannerAgent

__all__ = [
    "UnknownMethodError",
    "MethodSpec",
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


#: The static planners by name.
PLANNER_METHODS = ("honest", "am", "deam", "ds1", "ds2", "ds3", "ds4")
#: The agents compared in the paper's experiments, in its order.
PAPER_METHODS = ("honest", "am", "deam", "naive", "demp")

#: DEAM in the repeated setting: stochastic (softmax) selection, the reference schedules per episode.
DEAM_RDPP_SETTINGS = {"mode": "softmax", "tau": 1.0, "tau_decay": 0.99, "prune": -20.0, "prune_decay": 0.975}
#: DEAM enters the repeated game as a trained agent: its schedules start where this many training
#: episodes of the reference schedule leave them (τ = 0.99^200 ≈ 0.134, c = −20·0.975^200 ≈ −0.126) and
#: keep decaying across RDPP episodes.  With exact Q fields, DEAM's training only anneals τ and c, so
#: this equals a DEAM agent trained for 200 episodes.  From the untrained start (0) most of the first
#: hundred walks wander to the step cap (cost ratio ≈ 5).
DEAM_RDPP_WARMUP = 200

_AGENT_FACTORIES: dict[str, Callable[[Problem, int], object]] = {}
_AGENT_SETTINGS: dict[str, Callable[[dict], dict] | str] = {}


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


@dataclass(frozen=True, eq=False)
class MethodSpec:
    """A method name parsed and validated once: ``demp:M=4`` is ``MethodSpec("demp", {"M": "4"})``.

    Every place that takes a method name (the command line, the experiment runner and its tasks, the
    reproduction plans, the figures) parses it here once (:meth:`parse`) and passes the spec on; the one
    route from a spec to an agent is :func:`make_agent` (:func:`agent_factory` for worker processes).

    Parameters
    ----------
    name : str
        The base name: a static planner (:data:`PLANNER_METHODS`) or a registered agent
        (:func:`register_agent`).
    options : mapping of str to str
        The settings as written in the name (``{"M": "4"}``), in their order.

    Attributes
    ----------
    settings : mapping
        The options typed and validated by the agent's settings function (``{"meta_episodes": 4}``):
        the keyword arguments its factory takes.
    text : str
        The canonical name, ``NAME:KEY=VALUE:...`` (what records, run ids and summaries call the method).

    Raises
    ------
    UnknownMethodError
        An unknown name (the message lists the known ones), options for a method that takes none (the
        message lists those that take some), or an unknown option or bad value (the message names it
        and the accepted ones).

    Examples
    --------
    >>> spec = MethodSpec.parse("demp:M=4")
    >>> spec.name, dict(spec.options), spec.text
    ('demp', {'M': '4'}, 'demp:M=4')
    >>> MethodSpec.parse("am") == MethodSpec("am")
    True
    """

    name: str
    options: Mapping[str, str] = field(default_factory=dict)
    settings: Mapping[str, object] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        name, options = str(self.name), {str(k): str(v) for k, v in dict(self.options).items()}
        object.__setattr__(self, "name", name)
        object.__setattr__(self, "options", MappingProxyType(options))
        object.__setattr__(self, "settings", MappingProxyType(_typed_settings(name, options, self.text)))

    @classmethod
    def parse(cls, method: "str | MethodSpec") -> "MethodSpec":
        """The spec of a method name (a spec is returned as it is).

        Raises
        ------
        UnknownMethodError
            Bad syntax (:func:`dpp.game.names.split_settings`), or as the class.
        """
        if isinstance(method, MethodSpec):
            return method
        return cls(*split_settings(method))

    @property
    def text(self) -> str:
        return SETTINGS_SEPARATOR.join([self.name] + [f"{k}={v}" for k, v in self.options.items()])

    @property
    def file_name(self) -> str:
        """The file-name-safe form of :attr:`text` (:func:`method_file_name`)."""
        return method_file_name(self.text)

    @property
    def takes_settings(self) -> bool:
        """Whether the base method takes settings in its name (``demp`` does, ``am`` does not)."""
        return takes_settings(self.name)

    def __str__(self) -> str:
        return self.text

    def __repr__(self) -> str:
        return f"MethodSpec({self.text!r})"

    def __eq__(self, other) -> bool:
        return isinstance(other, MethodSpec) and other.text == self.text

    def __hash__(self) -> int:
        return hash(self.text)

    def __reduce__(self):  # sent to worker processes without validating again (MappingProxyType cannot pickle)
        return _restore_spec, (self.name, tuple(self.options.items()), tuple(self.settings.items()))


def _restore_spec(name: str, options: tuple, settings: tuple) -> MethodSpec:
    spec = object.__new__(MethodSpec)
    object.__setattr__(spec, "name", name)
    object.__setattr__(spec, "options", MappingProxyType(dict(options)))
    object.__setattr__(spec, "settings", MappingProxyType(dict(settings)))
    return spec


def _typed_settings(name: str, options: dict[str, str], text: str) -> dict:
    """The typed settings of ``name``'s ``options`` (its registered settings function), validated."""
    if name not in _AGENT_FACTORIES and name not in PLANNER_METHODS:
        raise _unknown(name if options else text)
    if not options:
        return {}
    if name not in _AGENT_SETTINGS:
        takes = [n for n in agent_methods() if n in _AGENT_SETTINGS]
        raise UnknownMethodError(
            f"method {text!r}: {name!r} takes no settings (those that do: {', '.join(takes) or 'none'})"
        )
    try:
        return dict(_resolve(_AGENT_SETTINGS[name])(dict(options)))
    except UnknownMethodError:
        raise
    except DPPError as exc:
        raise UnknownMethodError(f"method {text!r}: {exc}") from None


def parse_method(method: str) -> tuple[str, dict[str, str]]:
    """Split ``NAME:KEY=VALUE:...`` into ``(NAME, {KEY: VALUE})`` (the values as written).

    Only the syntax is checked here (:func:`dpp.game.names.split_settings`); :meth:`MethodSpec.parse`
    checks the name, keys and values too.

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
    return split_settings(method)


def method_settings(method: "str | MethodSpec") -> tuple[str, dict]:
    """``(NAME, typed settings)`` of a method name, validated (``("demp", {"meta_episodes": 4})`` for
    ``demp:M=4``; :attr:`MethodSpec.settings`).

    Raises
    ------
    UnknownMethodError
        An unknown name, settings for an agent that takes none, an unknown key or a bad value.
    """
    spec = MethodSpec.parse(method)
    return spec.name, dict(spec.settings)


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


def agent_factory(method: str | MethodSpec, deam_warmup: int = DEAM_RDPP_WARMUP,
                  overrides: Mapping | None = None) -> Callable[[Problem, int], object]:
    """A picklable ``factory(problem, seed) -> agent`` for ``method`` (for worker processes).

    ``method`` may carry settings (``demp:M=4``, module docstring): the factory is then a
    ``functools.partial`` of the registered factory with the settings as keyword arguments.

    Parameters
    ----------
    method : str or MethodSpec
    deam_warmup : int
        ``deam``: reference-schedule episodes its τ and c are advanced by (:data:`DEAM_RDPP_WARMUP`).
    overrides : mapping, optional
        More keyword arguments of a registered factory, under the settings of the name (the command
        line's learner options; a setting given both ways is the name's).

    Raises
    ------
    UnknownMethodError
        Unknown method (the message lists the known ones), bad settings, or ``overrides`` for a method
        that takes no settings.
    """
    spec = MethodSpec.parse(method)
    settings = {**dict(overrides or {}), **spec.settings}
    if overrides and not spec.takes_settings:
        raise UnknownMethodError(f"method {spec.text!r} takes no settings, got {', '.join(sorted(overrides))}")
    if spec.name in _AGENT_FACTORIES:
        factory = _AGENT_FACTORIES[spec.name]
        if isinstance(factory, str):
            return functools.partial(_call_by_path, factory, **settings)
        return functools.partial(_call_with_settings, factory, settings) if settings else factory
    return functools.partial(_baseline_agent, spec.name, deam_warmup=deam_warmup)


def make_agent(method: str | MethodSpec, problem: Problem | None = None, seed: int = 0,
               deam_warmup: int = DEAM_RDPP_WARMUP, overrides: Mapping | None = None):
    """A protocol agent by name or spec (see the module docstring): the one route from a method to an
    agent (:func:`agent_factory`, called).

    ``deam_warmup`` is the number of reference-schedule episodes DEAM's τ and c are advanced by before
    the first RDPP episode (see :data:`DEAM_RDPP_WARMUP`); ``overrides`` are more settings of a learned
    agent (:func:`agent_factory`).

    Raises
    ------
    UnknownMethodError
        Unknown method (the message lists the known ones), or bad settings.
    """
    return agent_factory(method, deam_warmup, overrides)(problem, seed)


# The learned agents (``learners``) with their default settings, by reference: imported on first use
# (torch loads only then), and picklable for the experiment runner's worker processes.  The command
# line's learner options reach them as overrides (make_agent), never by re-registering.
def register_default_agents() -> None:
    """(Re-)register the learned agents with their default settings, by reference: ``frozen`` (the
    learners' control), ``naive``, ``demp``, ``demp-fo`` (:mod:`learners.factories`, one factory per
    update rule for every domain: the action space comes from :func:`learners.actions.action_strategy`)
    and ``anticipate``, ``anticipate-h0``, ``anticipate-h2`` (:mod:`learners.anticipate`; the surrogate it
    plans against is named by a setting: ``anticipate:surrogate=transformer``, ``surrogate=memory-quick``,
    ``surrogate=ensemble``: :func:`learners.anticipate.surrogate_choice`).

    Done at import; call it again to undo an in-process re-registration.
    """
    register_agent("frozen", "learners.factories:make_frozen", settings="learners.config:frozen_settings")
    register_agent("naive", "learners.factories:make_naive", settings="learners.config:naive_settings")
    register_agent("demp", "learners.factories:make_demp", settings="learners.config:demp_settings")
    register_agent("demp-fo", "learners.factories:make_demp_fo", settings="learners.config:demp_fo_settings")
    for name in ("anticipate", "anticipate-h0", "anticipate-h2", "anticipate-h10"):
        register_agent(name, f"learners.anticipate:make_{name.replace('-', '_')}",
                       settings="learners.anticipate:anticipate_settings")


register_default_agents()
