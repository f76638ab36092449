"""Observers (goal recognisers): cost-based ones here; the learned LSTM observer in ``observers.lstm``."""

from .base import GoalObserver, entropy_bits, softmax_rows
from .cost_based import AMObserver, DEAMObserver, divergence
from .masters_sardina import MastersSardinaObserver

__all__ = [
    "GoalObserver",
    "entropy_bits",
    "softmax_rows",
    "AMObserver",
    "DEAMObserver",
    "divergence",
    "MastersSardinaObserver",
]
