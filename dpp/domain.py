"""The domain interface: what the planners, observers, protocol and figures need from a problem.

A *domain* is a kind of world an agent walks in: the 8-connected grid (:class:`dpp.Problem`,
:class:`dpp.Trajectory`) and the continuous plane (:class:`dpp.continuous.ContinuousProblem`,
:class:`dpp.continuous.PointTrajectory`) are the two shipped.  Code above the domains never asks which
domain a problem is in: it asks the problem's :class:`Domain` (``domain_of(problem)``) for what it
needs, and each domain answers in its own terms.

Terms every method uses, whatever the domain:

* a *position* is where the agent is: a grid cell ``(x, y)`` of ints, a point ``(x, y)`` of floats in
  map units, a node of a graph;
* a *trajectory* is a walk ``s_0, ..., s_T`` of ``T`` steps (``len(trajectory) == T``), of the domain's
  :attr:`Domain.trajectory_type`; its ``vertices`` are the ``T + 1`` positions as an array (cells
  ``(T + 1, 2)`` int64, points ``(T + 1, 2)`` float64, nodes ``(T + 1,)`` int64);
* *cost* is in the domain's cost unit (grid: 1 per straight move, ``diagonal_cost`` per diagonal one;
  plane: map units of length; graph: the sum of the edge weights); ``G`` is the number of candidate goals;
* the *cost-to-go* ``d_g(s)`` is the optimal cost from ``s`` to goal ``g`` (``inf`` when unreachable),
  ``V_g(s) = -d_g(s)``, ``Q_g(s, a) = -c - d_g(s')`` for a step ``s -> s'`` of cost ``c``, and the
  Q-difference of the step is ``V_g(s) - Q_g(s, a) = c + d_g(s') - d_g(s)`` (``>= 0``; 0 on an optimal
  step towards ``g``).

How to add a domain
-------------------
1. Write its problem type (frozen dataclass with ``grid`` or another map, ``start``, ``goals``,
   ``true_goal``, ``name``, ``with_true_goal`` and ``with_start``; :class:`dpp.problem.GoalSet` gives
   ``n_goals``, ``real_goal`` and ``fake_goals``) and its trajectory type (``vertices``, ``start``, ``end``,
   ``__len__``, ``prefix(steps)``, ``cost()``, ``to_list()``, ``info``, ``arc_length()``, ``positions()``,
   ``visited_cells(width, height)``, the class attribute ``RECORD_KEY`` naming its vertices in records, and
   ``from_vertices(array)``).
2. Subclass :class:`Domain` and implement every abstract method (the abstract class lists them; a
   missing one makes the subclass impossible to instantiate).
3. Register it beside the two shipped ones, with ``register_domain(MyProblem, MyDomain())``; the shipped
   ones are registered in :mod:`planners.domains` when :mod:`planners` is imported (every layer above the
   core imports it).  Nothing else changes: the planners, observers, protocol, CLI and figures work on
   the new domain through this interface.

A method a domain cannot honour (e.g. a Masters & Sardina strategy that needs cells) raises
:class:`~dpp.errors.PlanningError` or :class:`~dpp.errors.InvalidProblemError` with a message naming
the domain and the alternative.

Examples
--------
>>> import planners  # registers the shipped domains
>>> from dpp import builtin_problem
>>> d = domain_of(builtin_problem("standard-49"))
>>> d.name, d.optimal_cost(builtin_problem("standard-49"), 0) > 0
('grid', True)
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from typing import Any, Sequence

import numpy as np

from .errors import InvalidProblemError

__all__ = ["Domain", "register_domain", "domain_of", "registered_domains"]


class Domain(ABC):
    """The operations a domain offers to the layers above it (see the module docstring).

    Attributes
    ----------
    name : str
        The domain's name (``"grid"``, ``"continuous"``); records write it as ``"kind"`` (protocol
        headers, observer files and cache keys) or ``"domain"`` (``dpp plan`` records).
    trajectory_type : type
        The class of this domain's walks; the protocol refuses an agent's walk of another type.
    ds_strategies : tuple of int
        The Masters & Sardina strategies (1-4) that carry over to this domain.
    pretrain_ignored : tuple of str
        Fields of the observer's pretraining data configuration that have no effect here (they are left
        out of the observer's cache key, so observers keep their keys).
    """

    name: str = ""
    trajectory_type: type = object
    ds_strategies: tuple[int, ...] = (1, 2, 3, 4)
    pretrain_ignored: tuple[str, ...] = ()

    # -- identity ------------------------------------------------------------------------------
    def kind_entry(self) -> dict:
        """The ``{"kind": name}`` entry of the records that identify a problem of this domain.

        The grid, the domain of the records written before there were two, returns ``{}`` so that
        its fingerprints, cache keys and observer files stay as they were.
        """
        return {"kind": self.name}

    @abstractmethod
    def parameters(self, problem) -> dict:
        """The domain's own numbers that identify a problem beside its map, start and goals, as plain
        floats: ``{"diagonal_cost": c}`` (grid), ``{"step": ℓ}`` (plane, map units); a graph: its
        weight scale, or ``{}``.  Fingerprints, cache keys and observer files record them."""

    @abstractmethod
    def parameter_mismatch(self, problem, recorded: dict) -> str | None:
        """Why an observer trained with the recorded :meth:`parameters` ``recorded`` does not fit
        ``problem`` (one sentence naming both values and the fix), or None when it fits."""

    # -- trajectories ----------------------------------------------------------------------------
    @abstractmethod
    def validate(self, problem, trajectory) -> None:
        """Raise :class:`~dpp.errors.InvalidTrajectoryError` unless every position of ``trajectory``
        is legal in ``problem``'s world and every step a legal move (grid: 8-neighbours, no corner
        cutting; plane: free points, collision-free steps no longer than the step length; graph:
        existing out-edges).  The start is not checked."""

    @abstractmethod
    def path_cost(self, problem, trajectory) -> float:
        """The cost of the whole walk, in the domain's cost unit."""

    # -- costs per goal --------------------------------------------------------------------------
    @abstractmethod
    def optimal_cost(self, problem, goal: int) -> float:
        """C*: the optimal cost from ``problem.start`` to goal ``goal`` (cost units)."""

    def honest_steps(self, problem, goal: int) -> int:
        """The number of steps of the deterministic honest path from the start to goal ``goal``
        (:meth:`honest_path` with its defaults)."""
        return len(self.honest_path(problem, goal))

    def step_cap(self, factor: float, optimal_cost: float, honest_steps: int) -> int:
        """The most steps the protocol lets an episode walk: ``ceil(factor · n)``, at least 1, where ``n``
        is the least number of steps a walk to the goal can take.  The base rule counts ``n`` as the
        optimal cost (a step costs at least one unit: grid, unit-weight graphs); a domain whose steps
        can cost less (the plane) counts the honest path's steps instead."""
        return max(1, int(math.ceil(factor * optimal_cost - 1e-9)))

    @abstractmethod
    def cost_to_go_along(self, problem, trajectory) -> np.ndarray:
        """``d_g(s_t)`` at every position of the walk: float (T + 1, G), ``inf`` where unreachable."""

    @abstractmethod
    def q_differences(self, problem, trajectory) -> np.ndarray:
        """The Q-difference ``V_g(s_t) - Q_g(s_t, a_t)`` of every step: float (T, G), ``>= 0`` (``inf``
        where a step leaves the region from which ``g`` is reachable; snapped to 0 within float noise).
        Summed over a walk it telescopes to ``cost walked + d_g(s_T) - d_g(s_0)``."""

    @abstractmethod
    def cost_differences(self, problem, trajectory, form: str) -> np.ndarray:
        """Masters & Sardina's cost difference ``Δ_g`` after every prefix, float (T + 1, G), unrounded
        (``form`` one of ``"simple"``, ``"minimal"``, ``"complex"``: see
        :mod:`observers.masters_sardina`); raises :class:`~dpp.errors.InvalidProblemError` for a form
        that does not carry over.  ``trajectory=None`` only checks that ``form`` carries over."""

    # -- planners --------------------------------------------------------------------------------
    @abstractmethod
    def honest_path(self, problem, goal: int | None = None, start=None, tie_break: str = "first",
                    beta: float | None = None, rng: np.random.Generator | None = None,
                    max_steps: int | None = None):
        """A (near-)optimal walk from ``start`` (default the problem's) to goal ``goal`` (default the true
        goal): optimal moves (``tie_break`` ``"first"`` or ``"random"``), or Boltzmann-rational ones
        with ``beta`` (1 / cost unit), capped at ``max_steps`` and finished optimally past it
        (``info["truncated"]``).  See :func:`planners.honest_path`."""

    @abstractmethod
    def am_path(self, problem, max_steps: int | None = None):
        """The AM ambiguous walk to the true goal (:func:`planners.am_path`)."""

    @abstractmethod
    def deam_plan(self, planner, problem, rng: np.random.Generator | None = None):
        """One DEAM episode of ``planner`` (a :class:`planners.DEAMPlanner`, whose settings and learned
        tables it reads) on ``problem`` (:meth:`planners.DEAMPlanner.plan`)."""

    @abstractmethod
    def ds_path(self, problem, strategy: int, plan=None):
        """Masters & Sardina's strategy ``strategy`` (one of :attr:`ds_strategies`; the others raise
        :class:`~dpp.errors.PlanningError`); ``plan`` a precomputed grid deception plan
        (:func:`planners.ds_path`)."""

    # -- the learned observer ------------------------------------------------------------------
    @abstractmethod
    def observer_tables(self, problem, need_costs: bool) -> Any:
        """The constants of the learned observer's features on ``problem`` (scales, goal array, and the
        normalised cost-to-go when ``need_costs``), computed once per observer."""

    @abstractmethod
    def observer_step_width(self, features: Sequence[str], n_goals: int) -> int:
        """Width F of the per-step feature rows of the feature groups ``features``
        (:data:`observers.lstm.FEATURE_GROUPS`) with ``n_goals`` goals."""

    @abstractmethod
    def observer_features(self, problem, trajectory, features: Sequence[str], tables) -> tuple[np.ndarray, np.ndarray]:
        """Per-step features float32 (T + 1, F) and per-goal head features float32 (T + 1, G, 5) of a
        walk; row ``i`` depends only on positions ``0..i``.  The groups keep their meaning in every
        domain (``cell`` where the agent is, ``move`` the last step, ``offsets`` / ``distance`` to every
        goal, ``progress`` towards each, ``costs`` the cost-to-go); the head's five numbers are the goal's
        normalised position (2), its offset (2) and its distance (1).  Raises
        :class:`~dpp.errors.InvalidTrajectoryError` for a walk that leaves the map."""

    @abstractmethod
    def pretraining_walks(self, problem, config, rng: np.random.Generator,
                          min_cost: float) -> tuple[list, list[int], list[str]]:
        """The non-deceptive walks a learned observer is pretrained on: ``(trajectories, goal labels,
        kinds)``, per goal ``config.n_honest`` honest, ``config.n_noisy`` Boltzmann-noisy and
        ``config.n_varied`` from other starts at least ``min_cost`` from the goal (``config`` an
        :class:`observers.pretrain.DataConfig`; every random choice from ``rng``)."""


#: problem type -> its domain, in registration order.
_REGISTRY: dict[type, Domain] = {}


def register_domain(problem_type: type, domain: Domain) -> None:
    """Make ``domain`` the domain of ``problem_type`` and its subclasses.

    Raises
    ------
    InvalidProblemError
        ``domain`` is not a :class:`Domain` instance.
    """
    if not isinstance(domain, Domain):
        raise InvalidProblemError(f"register_domain needs a Domain instance, got {type(domain).__name__}")
    _REGISTRY[problem_type] = domain


def registered_domains() -> dict[type, Domain]:
    """The registered problem types and their domains (a copy)."""
    return dict(_REGISTRY)


def domain_of(problem) -> Domain:
    """The :class:`Domain` of ``problem`` (looked up along its type's MRO).

    Raises
    ------
    InvalidProblemError
        No domain is registered for the problem's type.
    """
    for cls in type(problem).__mro__:
        domain = _REGISTRY.get(cls)
        if domain is not None:
            return domain
    known = ", ".join(t.__name__ for t in _REGISTRY) or "none yet"
    raise InvalidProblemError(
        f"no domain is registered for problems of type {type(problem).__name__} (registered: {known}); "
        f"import planners (it registers the shipped domains) or register_domain({type(problem).__name__}, "
        f"YourDomain()) for a new one"
    )
