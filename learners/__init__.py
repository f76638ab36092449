"""Learned agents of repeated deceptive path planning."""

from .anticipate import AnticipateConfig, AnticipatingAgent, RouteLibrary, lookahead
from .surrogate import RouteBatch, SimulatedObserver, Surrogate, SurrogateConfig, prefix_weights, surrogate_seed

__all__ = [
    "AnticipateConfig",
    "AnticipatingAgent",
    "RouteLibrary",
    "lookahead",
    "RouteBatch",
    "SimulatedObserver",
    "Surrogate",
    "SurrogateConfig",
    "prefix_weights",
    "surrogate_seed",
]
