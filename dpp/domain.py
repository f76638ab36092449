"""The domain interface: what the planners, observers, protocol and figures need from a problem.

A *domain* is a kind of world an agent walks in: the 8-connected grid (:class:`dpp.Problem`,
:class:`dpp.Trajectory`), the continuous plane (:class:`dpp.continuous.ContinuousProblem`,
:class:`dpp.continuous.PointTrajectory`) and weighted graphs such as road networks
(:class:`dpp.graphs.GraphProblem`, :class:`dpp.graphs.GraphTrajectory`) are the three shipped.  Code above the domains never asks which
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
1. Write its problem type: a frozen dataclass with its map (``grid`` for the grid and the plane, the map
   drawn under it and named in fingerprints; a graph's ``graph``, which its domain's :meth:`Domain.map_entry`
   names instead), ``start``, ``goals``, ``true_goal``,
   ``name``, ``with_true_goal(i)`` and ``with_start(s)``; :class:`dpp.problem.GoalSet` gives ``n_goals``,
   ``real_goal`` and ``fake_goals``, and :func:`dpp.problem.check_candidates` validates the goals.
2. Write its trajectory type, with what :class:`dpp.Trajectory` and
   :class:`dpp.continuous.PointTrajectory` both have: ``vertices``, ``start``, ``end``, ``info``,
   ``__len__`` (steps), ``prefix(steps)``, ``with_info(info)`` (the same walk with an ``info`` of its own), ``cost()``, ``to_list()``, ``arc_length()`` (T + 1,),
   ``positions()`` (float (T + 1, 2) in cell coordinates, for drawing: a graph's node coordinates),
   ``visited_cells(width, height)`` (int (T + 1, 2), for visit heatmaps), and the class attributes
   ``RECORD_KEY`` (the key of the vertices in records, e.g. ``"nodes"``), ``STORE_DTYPE`` (the dtype of
   the vertices in observer files), ``MAP_UNITS`` (whether ``vertices`` are in map units) and the
   class method ``from_vertices(array, info=None)``.
3. Subclass :class:`Domain` and implement every abstract method (a missing one makes the subclass
   impossible to instantiate; ``tests/test_domain.py`` checks the shipped ones against oracles: run it on
   the new one too).  Its numpy code (features, pretraining walks) lives beside its planners, at the
   planners' layer, as the grid's does (:mod:`planners.features`, :mod:`planners.pretraining`).  The
   defaults of the other methods read the raster ``problem.grid`` (the map's identity :meth:`Domain.map_sha256`
   and :meth:`Domain.map_summary`, its size :meth:`Domain.size_scale`) and count a step as one cost unit
   (:meth:`Domain.step_scale`); a domain whose map is no raster overrides them, as the graph's does
   (:mod:`planners.graph.features`, :mod:`planners.graph.pretraining`).
4. Register it beside the two shipped ones, ``register_domain(MyProblem, MyDomain())``, in
   :mod:`planners.domains` (imported with :mod:`planners`, which every layer above the core imports).
   Nothing else changes: the planners, observers, protocol, CLI and figures reach the new domain through
   this interface, and records written for the grid and the plane stay as they were.

For a road graph (:mod:`planners.domains.graph`, the third domain, built by these steps): positions are node indices; ``validate`` checks that each step follows an
out-edge; costs are the sums of edge weights; ``cost_to_go_along`` reads one Dijkstra field per goal
(the Numba CSR Dijkstra :func:`planners.kernels.csr_dijkstra` on the reversed edges) at the walk's nodes; ``honest_path``
follows the field's argmin out-edge (or samples out-edges by ``exp(-beta · Q-difference)``);
``observer_features`` measures the groups with the nodes' coordinates; ``ds_strategies`` lists the
Masters & Sardina strategies its planner supports.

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

from .errors import InvalidProblemError, InvalidTrajectoryError, PlanningError

__all__ = ["Domain", "register_domain", "unregister_domain", "domain_of", "registered_domains", "trajectory_from_record"]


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
    feature_groups : tuple of str
        The learned observer's feature groups (:data:`observers.lstm.FEATURE_GROUPS`) this domain's
        :meth:`observer_features` measures; the observer refuses the others by name.
    vertex_shape : tuple of int
        The shape of one vertex of a walk (``(2,)``: a cell or a point; ``()``: a node index), for
        readers of flattened walks (an observer file's held-out split).
    """

    name: str = ""
    trajectory_type: type = object
    #: Whether the problems have a raster map (``problem.grid``) that grid figures (visit heatmaps) draw on.
    has_raster: bool = True
    ds_strategies: tuple[int, ...] = (1, 2, 3, 4)
    pretrain_ignored: tuple[str, ...] = ()
    feature_groups: tuple[str, ...] = ("cell", "move", "offsets", "distance", "progress", "costs")
    vertex_shape: tuple[int, ...] = (2,)

    # -- identity ------------------------------------------------------------------------------
    def kind_entry(self) -> dict:
        """The ``{"kind": name}`` entry of the records that identify a problem of this domain.

        The grid, the domain of the records written before there were two, returns ``{}`` so that
        its fingerprints, cache keys and observer files stay as they were.
        """
        return {"kind": self.name}

    def plain_position(self, position) -> Any:
        """A position as a JSON value, for fingerprints, cache keys and files: ``[x, y]`` (grid, plane);
        a graph overrides it (a node id)."""
        return list(position)

    def map_entry(self, problem) -> dict:
        """The entries of a problem's fingerprint that identify its map: the grid's (and the plane's raster's)
        ``map``, ``width``, ``height`` and ``terrain_sha1``; a graph overrides it (``map``, ``nodes``,
        ``edges``, ``graph_sha1``)."""
        import hashlib

        grid = problem.grid
        digest = hashlib.sha1(np.ascontiguousarray(grid.terrain).tobytes()).hexdigest()[:16]
        return {"map": grid.name, "width": grid.width, "height": grid.height, "terrain_sha1": digest}

    def map_sha256(self, problem) -> str:
        """SHA-256 (64 hex digits) of the map's content, which identifies the map a learned observer was
        trained on (observer files, cache keys): the grid's (and the plane's raster's) terrain and shape; a
        graph overrides it (its edges, weights and coordinates)."""
        import hashlib

        t = problem.grid.terrain
        h = hashlib.sha256(f"{t.shape[0]}x{t.shape[1]}:".encode())
        h.update(np.ascontiguousarray(t).tobytes())
        return h.hexdigest()

    def map_summary(self, problem) -> dict:
        """The map's name and size as an observer file records them (``map_name``, then the size entries):
        ``width`` and ``height`` (grid, plane); a graph overrides it (``nodes``, ``edges``)."""
        g = problem.grid
        return {"map_name": g.name, "width": g.width, "height": g.height}

    def size_scale(self, problem) -> float:
        """A cost that measures the map's size (cost units), for settings given as a share of it (the
        learned observer's varied starts lie ``DataConfig.min_start_cost`` times it from their goal):
        ``max(width, height)`` of the grid (and of the plane's raster); a graph: its largest finite
        cost-to-go to a candidate goal."""
        return float(max(problem.grid.width, problem.grid.height))

    def drawing_shape(self, problem) -> tuple[float, float]:
        """``(width, height)`` of the map as figures and path encodings normalise positions by (a position
        over ``(width - 1, height - 1)`` is a fraction of the map's side, :func:`dpp.metrics.path_waypoints`):
        the grid's size (and the plane's raster's); a graph: ``(S + 1, S + 1)``, ``S`` the larger side of its
        coordinates' bounding box."""
        return (problem.grid.width, problem.grid.height)

    def bind_walk(self, problem, trajectory):
        """``trajectory`` as one of ``problem``'s walks, with what drawing and costing it need (a walk read
        from a record without its problem: a graph walk gets its graph); the walk itself elsewhere."""
        return trajectory

    def step_scale(self, problem) -> float:
        """The cost of a typical step (cost units), which the rationalities ``β`` of the learned observer's
        pretraining walks and of the rational-observer check's walks are counted in (``β / step_scale``
        per cost unit): 1 on the grid (a straight move) and in the plane (its ``β`` stay per map unit); a
        graph: its median edge weight (metres on the shipped roads, where ``β = 1`` per metre would make
        every noisy walk optimal)."""
        return 1.0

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

    @abstractmethod
    def moves(self, problem, position, n_actions: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The discrete actions at ``position``, for agents that choose among them: ``(next, legal, cost)``
        with ``next`` the position each action reaches (A, 2) (the position itself where illegal),
        ``legal`` bool (A,) and ``cost`` float (A,) in cost units.  Grid: the 8 moves of
        :data:`dpp.moves.MOVES` in that order (``n_actions`` must be None or 8); plane: ``n_actions``
        headings ``2πk / n`` of the step length, legal where the segment is free; graph: the out-edges
        (padded to the largest out-degree)."""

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

    # -- Masters & Sardina's analysis (not every domain has it: the defaults refuse) ------------------
    def deception_plan(self, problem):
        """Masters & Sardina's ``g*``, rmp, truthful positions and target ``t`` of ``problem``
        (:func:`planners.deception_plan`; what :meth:`ds_path` takes as ``plan``).

        Raises
        ------
        PlanningError
            The domain has no truthful positions (the default; the plane's truthful test is per point).
        """
        raise self._no_truthful_positions(problem, "deception_plan")

    def truthful_mask(self, problem) -> np.ndarray:
        """Masters & Sardina's truthful positions of ``problem``, bool: ``[y, x]`` per cell (grid), (N,) per
        node (graph) (:func:`planners.truthful_mask`).

        Raises
        ------
        PlanningError
            The domain has no truthful positions (the default).
        """
        raise self._no_truthful_positions(problem, "truthful_mask")

    def truthful_fraction(self, problem, trajectory, truthful: np.ndarray | None = None) -> float:
        """The fraction of the walk's steps that enter a truthful position (:func:`planners.truthful_fraction`;
        ``truthful`` a precomputed :meth:`truthful_mask`).

        Raises
        ------
        PlanningError
            The domain has no truthful positions (the default).
        """
        raise self._no_truthful_positions(problem, "truthful_fraction")

    def _no_truthful_positions(self, problem, what: str) -> PlanningError:
        label = getattr(problem, "name", "") or type(problem).__name__
        return PlanningError(f"{what} on {label}: the {self.name} domain has no table of Masters & Sardina's truthful "
                             f"positions; its strategies are ds_path(problem, s) for s in {list(self.ds_strategies)}")

    # -- the learned observer ------------------------------------------------------------------
    @abstractmethod
    def observer_tables(self, problem, need_costs: bool) -> Any:
        """The constants of the learned observer's features on ``problem`` (scales, goal array, and the
        normalised cost-to-go when ``need_costs``), computed once per observer."""

    @abstractmethod
    def observer_step_width(self, features: Sequence[str], n_goals: int) -> int:
        """Width F of the per-step feature rows of the feature groups ``features``
        (:data:`observers.lstm.FEATURE_GROUPS`) with ``n_goals`` goals."""

    def observer_width(self, problem, features: Sequence[str], tables) -> int:
        """Width F of the per-step feature rows on ``problem`` (``tables`` its :meth:`observer_tables`):
        :meth:`observer_step_width`; a domain whose width depends on the map (a graph's out-edge groups,
        padded to its largest out-degree) overrides it."""
        return self.observer_step_width(features, problem.n_goals)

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


def unregister_domain(problem_type: type) -> None:
    """Forget the domain of ``problem_type`` (registered by :func:`register_domain`; a test's own domain)."""
    _REGISTRY.pop(problem_type, None)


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


def trajectory_from_record(record: dict, info: dict | None = None):
    """The walk a record holds under its trajectory type's ``RECORD_KEY`` (``"cells"``, ``"points"``), for
    readers that have the record but not the problem (each record holds one walk, under one key).

    Raises
    ------
    InvalidTrajectoryError
        No registered domain's key is in the record.
    """
    for domain in _REGISTRY.values():
        path_type = domain.trajectory_type
        if path_type.RECORD_KEY in record:
            return path_type.from_vertices(record[path_type.RECORD_KEY], info)
    keys = ", ".join(repr(d.trajectory_type.RECORD_KEY) for d in _REGISTRY.values()) or "none registered"
    raise InvalidTrajectoryError(f"the record holds no walk (none of the keys {keys}); it is not a record of a path")
