"""Observers (goal recognisers).

Cost-based (imported eagerly, no torch): :class:`AMObserver`, :class:`DEAMObserver`,
:class:`MastersSardinaObserver`.  Learned (imported on first use, they need torch):
:class:`LSTMObserver` (also the ``gru`` family), :class:`TransformerObserver`, :class:`MemoryObserver`,
:class:`BayesObserver` (``observers.families``: by family), their pretraining (``observers.pretrain``,
``observers.memory.pretrain_memory``, ``observers.bayes.pretrain_bayes``) and rational-observer checks (``observers.rational``).
"""

from importlib import import_module

from .base import FixedObserver, GoalObserver, entropy_bits, softmax_rows
from .cost_based import AMObserver, DEAMObserver, divergence
from .masters_sardina import MastersSardinaObserver

_LAZY = {
    "LSTMObserver": "lstm",
    "LSTMObserverConfig": "lstm",
    "TransformerObserver": "transformer",
    "TransformerObserverConfig": "transformer",
    "MemoryObserver": "memory",
    "MemoryObserverConfig": "memory",
    "BayesObserver": "bayes",
    "BayesObserverConfig": "bayes",
    "FAMILIES": "families",
    "load_observer": "families",
    "pretrain": "pretrain",
    "DataConfig": "pretrain",
    "TrainConfig": "pretrain",
    "generate_pretraining_data": "pretrain",
    "rational_check": "rational",
    "RationalReport": "rational",
    "RationalThresholds": "rational",
    "trajectory_suite": "rational",
}

__all__ = [
    "GoalObserver",
    "FixedObserver",
    "entropy_bits",
    "softmax_rows",
    "AMObserver",
    "DEAMObserver",
    "divergence",
    "MastersSardinaObserver",
    *_LAZY,
]


def __getattr__(name: str):
    if name in _LAZY:
        value = getattr(import_module(f".{_LAZY[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
