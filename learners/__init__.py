"""Learned RDPP agents: discrete SAC on Dijkstra-field features, behaviour cloning of AM, the naive
adapter (the paper's baseline 4) and Deceptive Meta Planning (DeMP).

Modules: ``config`` (settings), ``features`` (state features), ``networks`` (MLPs, NumPy policy),
``sac`` (discrete SAC losses and learner), ``buffer`` (replay), ``rollout`` (sampled walks with the
honest finish), ``imitation`` (behaviour cloning, critic warm start, fidelity), ``meta`` (functional
inner steps with SGD or Adam, second- and first-order meta-gradients), ``agents`` (the one SAC agent,
:class:`SACAgent`, and its update rules :class:`NaiveAgent`, :class:`FrozenAgent`), ``demp``
(:class:`DeMPAgent`), ``action_space`` (the strategies an agent acts through: :class:`GridMoves`, the
policy heads), ``continuous_agents`` (:class:`Headings`), ``gaussian`` (:class:`GaussianSteps`),
``actions`` (:func:`action_strategy`, the domain's choice), ``diagnostics`` (how far a policy moved),
``factories`` (the agents by name on either domain, :func:`load_agent`), ``surrogate`` (the
anticipating agent's own model of the observer), ``routes`` (:class:`RouteLibrary`, the candidate
routes it chooses among, and the route library of each domain by name: ``route_library_class``;
``graph_routes`` the graph's) and
``anticipate`` (:class:`AnticipatingAgent`: receding-horizon look-ahead over routes against the
surrogate's future).  This layer sits above ``planners`` and ``observers`` and below ``dpp.game``,
which it never imports.  The torch-based modules are imported on first use.
"""

from importlib import import_module

from .config import INITS, LearnerConfig

_LAZY = {
    "SACAgent": "agents", "NaiveAgent": "agents", "FrozenAgent": "agents", "DeMPAgent": "demp", "load_agent": "factories",
    "make_frozen": "factories", "make_naive": "factories", "make_demp": "factories", "make_demp_fo": "factories",
    "action_strategy": "actions", "GridMoves": "action_space", "Headings": "continuous_agents",
    "GaussianSteps": "gaussian",
    "AnticipateConfig": "anticipate", "AnticipatingAgent": "anticipate", "RouteLibrary": "routes",
    "lookahead": "anticipate", "make_anticipating_agent": "anticipate",
    "RouteBatch": "surrogate", "SimulatedObserver": "surrogate", "Surrogate": "surrogate",
    "SurrogateConfig": "surrogate", "prefix_weights": "surrogate", "surrogate_seed": "surrogate",
}

__all__ = ["LearnerConfig", "INITS", *_LAZY]


def __getattr__(name: str):
    if name in _LAZY:
        value = getattr(import_module(f".{_LAZY[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
