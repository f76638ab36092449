"""The observers of the repeated game by name, built by one function (:func:`make_observer`).

The command line (``python -m dpp rdpp``), the experiment runner's tasks and the Gymnasium
environments all build their observer here, so that one name means one observer everywhere:

* a static cost-based observer (:data:`COST_OBSERVERS`, optionally with its rationality in the name:
  ``ms-minimal:beta=1``, :func:`cost_observer_settings`);
* a learned observer (:data:`LEARNED_OBSERVERS`) of one of the families (:mod:`observers.families`):
  ``lstm`` (the paper's LSTM observer), ``gru`` (the same with a GRU cell), ``transformer`` (a causal
  transformer encoder), ``memory`` (remembers every route it has seen, with a cost-based prior),
  ``bayes`` (AM's cost-based recogniser with its rationality and goal prior refitted to every route
  seen), each also as ``FAMILY-quick`` (a small one for tests and smoke runs), pretrained on the problem's map from
  a seed, or found in the observer cache (:mod:`observers.cache`), optionally with its
  rational-observer check (:func:`pretraining_recipe`: a name's family and size);
* a saved observer file of any family (:func:`observers.families.load_observer`).

A learned observer is fine-tuned online in the repeated game; :func:`with_update_settings` sets its
online-update options (the rehearsal default :data:`RDPP_REHEARSAL`).  :func:`observer_identity` is what
a run header records of which observer it faced by content (its weights' and pretraining data's hashes).
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Callable, Mapping, NamedTuple

from dpp.problem import Problem

from .names import SETTINGS_SEPARATOR, UnknownMethodError, split_settings

__all__ = [
    "COST_OBSERVERS",
    "COST_OBSERVER_SETTINGS",
    "LEARNED_OBSERVERS",
    "OBSERVER_NAMES",
    "RDPP_REHEARSAL",
    "pretraining_recipe",
    "BuiltObserver",
    "cost_observer_settings",
    "is_cost_observer",
    "make_cost_observer",
    "with_update_settings",
    "build_observer",
    "make_observer",
    "IDENTITY_KEYS",
    "observer_identity",
]

#: The cost-based observers by name.
COST_OBSERVERS = ("am", "deam", "ms-simple", "ms-minimal", "ms-complex")
#: The settings each cost-based observer takes in its name (``ms-minimal:beta=1``): its rationality β
#: (AM's and Masters & Sardina's), DEAM's temperature T.
COST_OBSERVER_SETTINGS = {"am": ("beta",), "deam": ("T",), "ms-simple": ("beta",), "ms-minimal": ("beta",),
                          "ms-complex": ("beta",)}
#: The learned observers by name: pretrained on the problem's map once per seed (cached), then
#: fine-tuned online in the repeated game; one per family (:data:`observers.families.FAMILIES`) and its
#: ``-quick`` variant (the small configuration for tests and smoke runs).
LEARNED_OBSERVERS = ("lstm", "lstm-quick", "gru", "gru-quick", "transformer", "transformer-quick", "memory",
                     "memory-quick", "bayes", "bayes-quick")
#: Every observer name (a saved observer file is an observer too, by its path).
OBSERVER_NAMES = LEARNED_OBSERVERS + COST_OBSERVERS
#: Rehearsal pretraining paths mixed into each online update of a learned observer in the experiments.
#: With 0 (the paper's literal protocol) the true goal never changes, so the observer's best answer is
#: a constant: on standard-49 it says G* from the start cell on within ~20 episodes for every agent
#: (P(G*|ζ) = 1.000 over the last 50 of 400 episodes, P(G*) = 0.99 before the first move).  With 4 it
#: keeps recognising the other goals and learns gradually, as in the paper's Figure 5.
RDPP_REHEARSAL = 4.0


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
    base, pairs = split_settings(name)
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


def pretraining_recipe(name: str) -> dict:
    """``{"family": ..., "quick": ...}`` of a learned observer's name (:data:`LEARNED_OBSERVERS`): the
    keyword arguments of :mod:`observers.cache`'s functions that pretrain, check or find it.

    Raises
    ------
    UnknownMethodError
        Not a learned observer's name.

    Examples
    --------
    >>> pretraining_recipe("transformer-quick")
    {'family': 'transformer', 'quick': True}
    >>> pretraining_recipe("lstm")
    {'family': 'lstm', 'quick': False}
    """
    text = str(name).strip()
    if text not in LEARNED_OBSERVERS:
        raise UnknownMethodError(f"{text!r} is not a learned observer; choose one of {', '.join(LEARNED_OBSERVERS)}")
    family, _, size = text.partition("-")
    return {"family": family, "quick": size == "quick"}


def with_update_settings(observer, update: Mapping):
    """A learned observer with its online-update settings overridden (rehearsal default :data:`RDPP_REHEARSAL`)."""
    update = dict(update)
    if update.get("rehearsal_ratio") is None:
        update["rehearsal_ratio"] = RDPP_REHEARSAL
    return observer.with_config(**update)


class BuiltObserver(NamedTuple):
    """What :func:`build_observer` made: the observer, and for a pretrained one its cache key and the
    report of its rational-observer check (None when not asked for or not a pretrained observer)."""

    observer: object
    cache_key: str | None = None
    check_report: dict | None = None


def build_observer(name: str | os.PathLike, problem: Problem, seed: int = 0, *, update: Mapping | None = None,
                   fixed: bool = False, checked: bool = False, cache_dir: str | os.PathLike | None = None,
                   use_cache: bool = True, log: Callable[[str], None] | None = None,
                   progress: bool = False) -> BuiltObserver:
    """The observer of ``name`` for ``problem`` (module docstring), with what a run header records of it.

    Parameters
    ----------
    name : str or path
        A cost-based observer's name (:data:`COST_OBSERVERS`, with settings), a learned one
        (:data:`LEARNED_OBSERVERS`: ``lstm``, ``gru``, ``transformer``, ``memory`` and their ``-quick``
        variants, pretrained on ``problem``'s map from ``seed``, or loaded from the observer cache), or
        a saved observer file of any family (a name is never read as a file: a file called ``am`` is
        given as ``./am``).
    problem : Problem
    seed : int
        Seeds a learned observer's pretraining (initial weights, data, batch order).
    update : mapping, optional
        Online-update overrides of a learned observer (``update_lr``, ``update_steps``,
        ``rehearsal_ratio``; ``rehearsal_ratio`` defaults to :data:`RDPP_REHEARSAL`; the memory observer
        ignores rehearsal and refuses the gradient settings: :meth:`observers.memory.MemoryObserver.with_config`).
    fixed : bool
        Hold a learned observer fixed (:class:`observers.base.FixedObserver`): it never fine-tunes.
    checked : bool
        Also run (or find in the cache) the rational-observer check of a pretrained observer
        (:func:`observers.cache.checked_observer`).
    cache_dir, use_cache, log, progress
        The observer cache (default ``$DPP_CACHE_DIR`` or ``~/.cache/dpp``), whether to use it, a
        one-line progress message and a tqdm bar over the pretraining epochs.

    Returns
    -------
    BuiltObserver

    Raises
    ------
    UnknownMethodError
        An unknown name or observer setting, online-update options or ``fixed`` for a cost-based
        observer (it does not learn).
    """
    update = {k: v for k, v in dict(update or {}).items() if v is not None or k == "rehearsal_ratio"}
    text = str(name).strip()
    if text.split(SETTINGS_SEPARATOR)[0] in COST_OBSERVERS:  # (a path may hold ":" too)
        observer = make_cost_observer(text, problem)  # a bad setting is named here, before any work
        if any(v is not None for v in update.values()) or fixed:
            raise UnknownMethodError(f"the cost-based observer {text!r} does not learn; drop the online-update "
                                     f"options")
        return BuiltObserver(observer)
    key = report = None
    if text in LEARNED_OBSERVERS:
        from observers.cache import checked_observer, pretrained_observer

        recipe = pretraining_recipe(text)
        if checked:
            observer, key, report = checked_observer(problem, seed, cache_dir=cache_dir, use_cache=use_cache, log=log,
                                                     progress=progress, **recipe)
        else:
            observer, key = pretrained_observer(problem, seed, cache_dir=cache_dir, use_cache=use_cache, log=log,
                                                progress=progress, **recipe)
    elif Path(text).is_file():
        from observers.families import load_observer

        observer = load_observer(Path(text), problem)
    else:
        raise UnknownMethodError(f"unknown observer {text!r}: neither an observer file nor one of "
                                 f"{', '.join(OBSERVER_NAMES)} (a cost-based one with settings, e.g. ms-minimal:beta=1)")
    observer = with_update_settings(observer, update)
    if fixed:
        from observers.base import FixedObserver

        observer = FixedObserver(observer)
    return BuiltObserver(observer, key, report)


def make_observer(name: str | os.PathLike, problem: Problem, seed: int = 0, **options):
    """The observer of :func:`build_observer` (same parameters), without its cache key and check."""
    return build_observer(name, problem, seed, **options).observer


#: The header entries of :func:`observer_identity` (``observer_weights_sha256`` is the contract name).
IDENTITY_KEYS = ("observer_weights_sha256", "observer_data_sha256")


def observer_identity(observer) -> dict:
    """Which observer this is by content, as run headers record it (before the first episode).

    Returns
    -------
    dict
        For a learned observer (one with ``weights_sha256()``, e.g. :class:`observers.lstm.LSTMObserver`
        or :class:`observers.memory.MemoryObserver`, whose "weights" are its remembered routes,
        also wrapped in :class:`observers.base.FixedObserver`): ``observer_weights_sha256``, the SHA-256 of
        its weights now (:meth:`observers.lstm.LSTMObserver.weights_sha256`), and
        ``observer_data_sha256``, that of its pretraining data (None when it has none).  For a
        cost-based observer (no weights) the dict is empty: the keys are absent from its headers,
        ``runs.csv`` leaves them empty.

    Examples
    --------
    >>> from dpp.builtin_problems import builtin_problem
    >>> observer_identity(make_cost_observer("am", builtin_problem("standard-49")))
    {}
    """
    weights = getattr(observer, "weights_sha256", None)
    if not callable(weights):
        return {}
    data = getattr(observer, "pretraining_data_sha256", None)
    return {"observer_weights_sha256": weights(), "observer_data_sha256": data() if callable(data) else None}
