"""The families of learned observers, and what is done to any of them by family: pretrain by its own
recipe, load a saved file, name the family of an observer.

=============== ======================================================================================
family          observer
=============== ======================================================================================
``lstm``        :class:`observers.lstm.LSTMObserver` (the paper's two-layer LSTM)
``gru``         the same observer with a GRU cell (``LSTMObserverConfig(cell="gru")``)
``transformer`` :class:`observers.transformer.TransformerObserver` (a causal transformer encoder)
``memory``      :class:`observers.memory.MemoryObserver` (remembers every route; non-parametric)
``bayes``       :class:`observers.bayes.BayesObserver` (AM's recogniser with its rationality and goal prior
                fitted online to the routes seen)
=============== ======================================================================================

Every family implements the protocol of :class:`observers.base.GoalObserver` (``posterior`` (T + 1, G),
``predict``, ``update`` after every walk), ``weights_sha256``, ``save`` and a ``load`` classmethod, is
pretrained on the map from :func:`observers.pretrain.generate_pretraining_data`, and is cached by
:mod:`observers.cache` under a key that names its family.  All save to the one observer file format
(:mod:`observers.lstm_files`) with the family recorded (a file without one is an LSTM's).
"""

from __future__ import annotations

import os
from pathlib import Path

from dpp.errors import ObserverFileError, TrainingError
from dpp.problem import Problem

__all__ = ["FAMILIES", "family_of", "check_family_name", "observer_class", "pretrain_family", "load_observer"]

#: The observer families (the names are contracts: ``--observer NAME``).
FAMILIES: tuple[str, ...] = ("lstm", "gru", "transformer", "memory", "bayes")


def check_family_name(family: str) -> str:
    """``family`` if it is one of :data:`FAMILIES`.

    Raises
    ------
    TrainingError
        Another name; the message lists the families.
    """
    if family not in FAMILIES:
        raise TrainingError(f"unknown observer family {family!r}; choose one of {', '.join(FAMILIES)}")
    return family


def observer_class(family: str) -> type:
    """The class whose ``load`` reads a file of ``family``."""
    check_family_name(family)
    if family == "transformer":
        from .transformer import TransformerObserver

        return TransformerObserver
    if family == "memory":
        from .memory import MemoryObserver

        return MemoryObserver
    if family == "bayes":
        from .bayes import BayesObserver

        return BayesObserver
    from .lstm import LSTMObserver

    return LSTMObserver


def family_of(observer) -> str | None:
    """The family of a learned observer (also one held fixed: :class:`observers.base.FixedObserver`),
    None for another observer (a cost-based one)."""
    family = getattr(observer, "family", None)
    return family if family in FAMILIES else None


def pretrain_family(problem: Problem, observer_config, data_config=None, train_config=None, *, progress=None,
                    cost_observer=None):
    """Pretrain the observer of ``observer_config``'s family by its recipe; returns ``(observer, report)``.

    The network families (``LSTMObserverConfig``: lstm, gru; ``TransformerObserverConfig``) are trained
    by :func:`observers.pretrain.pretrain` (``train_config``, ``progress`` and ``cost_observer`` as
    there); the memory observer (``MemoryObserverConfig``) by :func:`observers.memory.pretrain_memory`
    (``train_config`` and ``progress`` do not apply; its accuracy table compares with AM's observer, its
    prior), the Bayesian observer (``BayesObserverConfig``) by :func:`observers.bayes.pretrain_bayes`
    (likewise).  Both reports have ``accuracy``, ``seconds``, ``n_train``, ``n_heldout``, ``table()`` and
    ``to_dict()``.
    """
    from .bayes import BayesObserverConfig, pretrain_bayes
    from .memory import MemoryObserverConfig, pretrain_memory

    if isinstance(observer_config, MemoryObserverConfig):
        return pretrain_memory(problem, observer_config, data_config)
    if isinstance(observer_config, BayesObserverConfig):
        return pretrain_bayes(problem, observer_config, data_config)
    from .pretrain import pretrain

    return pretrain(problem, observer_config, data_config, train_config, cost_observer=cost_observer, progress=progress)


def load_observer(path: str | os.PathLike, problem: Problem, family: str | None = None):
    """The observer saved in ``path`` for ``problem``, of the family the file records.

    Parameters
    ----------
    path : path
    problem : Problem
    family : str, optional
        Refuse a file of another family (the observer cache knows which family a key holds).

    Raises
    ------
    ObserverFileError
        Missing, unreadable or corrupt file, another family than ``family``, or an observer of another
        map or goals (the class's ``load``).
    """
    from .lstm_files import read_observer_file

    path = Path(path)
    payload = read_observer_file(path)
    found = payload.get("family", "lstm")
    if found not in FAMILIES:
        raise ObserverFileError(f"{path}: holds an observer of family {found!r}, which this code does not know "
                                f"({', '.join(FAMILIES)})")
    if family is not None and found != family:
        raise ObserverFileError(f"{path}: holds a {found!r} observer, not a {family!r} one")
    del payload
    return observer_class(found).load(path, problem)
