"""The candidate routes an anticipating agent chooses among (:class:`RouteLibrary`).

The routes of one problem and true goal, built once: honest; AM; AM with each fake goal alone as the
decoy (AM on the problem restricted to the true goal and that fake goal); DEAM (test-time); Masters &
Sardina ds1–ds4, also per decoy; segments (an optimal walk a fraction of the way to a fake goal, then
optimally to the true goal); and waypoint routes (optimal legs start → w → true goal through the cells
w of a coarse lattice).  Only routes whose cost ratio is at most the budget (default: AM's cost ratio
on the problem) are kept.  :mod:`learners.anticipate` scores them by look-ahead against its surrogate
of the observer; :mod:`dpp.studies.learning_check` uses the best static route as a reference.

Each domain has its own library class, found by the domain's name (:attr:`dpp.domain.Domain.name`) in
:data:`ROUTE_LIBRARIES` (:func:`route_library_class`): the grid's :class:`RouteLibrary`, the graph's
:class:`learners.graph_routes.GraphRouteLibrary`.  A new domain's library (a subclass with the same
``build``, ``cache_key``, ``routes``, ``names``, ``cost_ratios`` and ``budget``) is added with
:func:`register_route_library`, as a learned agent's action space is with
:func:`learners.actions.register_action_space`; the anticipating agent and the static frontier
(:mod:`dpp.game.frontier`) then reach it with no other change.
"""

from __future__ import annotations

import math
from importlib import import_module
from typing import Callable, Sequence

import numpy as np

from dpp.domain import domain_of
from dpp.errors import DPPError, InvalidProblemError, PlanningError
from dpp.problem import Problem
from dpp.trajectory import Trajectory
from planners.am import am_path
from planners.deam import DEAMPlanner
from planners.fields import CostFields, problem_fields
from planners.masters_sardina import ds_path

__all__ = ["SEGMENT_FRACTIONS", "RouteLibrary", "ROUTE_LIBRARIES", "register_route_library", "route_library_class",
           "has_route_library"]

#: Fractions of the way to a fake goal at which segment routes turn to the true goal.
SEGMENT_FRACTIONS = (0.25, 0.5, 0.75, 1.0)


class RouteLibrary:
    """The candidate routes of one problem (and true goal), within a cost budget.

    Parameters
    ----------
    problem : Problem
    routes : sequence of Trajectory
        From the start to the true goal, legal on the map.
    names : sequence of str
        One label per route.
    budget : float
        The cost-ratio budget the routes were filtered with.

    Attributes
    ----------
    cost_ratios : ndarray of float64, shape (N,)
    am_cost_ratio : float
        AM's cost ratio on the problem (the default budget), or NaN when not computed.
    """

    def __init__(self, problem: Problem, routes: Sequence[Trajectory], names: Sequence[str], budget: float,
                 am_cost_ratio: float = math.nan) -> None:
        if len(routes) != len(names) or not routes:
            raise DPPError("a RouteLibrary needs one name per route and at least one route")
        self.problem = problem
        self.routes = list(routes)
        self.names = list(names)
        self.budget = float(budget)
        self.am_cost_ratio = float(am_cost_ratio)
        opt = problem_fields(problem).optimal_cost(problem.start, problem.true_goal)
        self.cost_ratios = np.array([r.cost(problem.diagonal_cost) / opt for r in self.routes])

    def __len__(self) -> int:
        return len(self.routes)

    @staticmethod
    def cache_key(problem: Problem) -> tuple:
        """The identity of ``problem``'s map, start, goals, true goal and diagonal cost: two problems with the
        same key have the same library (the anticipating agent's cache key)."""
        return (id(problem.grid), problem.start, problem.goals, problem.true_goal, problem.diagonal_cost)

    def expected_p_true(self, observer, prefix_range: tuple[float, float] = (0.4, 0.6)) -> np.ndarray:
        """``D(r) = E_α[P(G* | r[0:⌊α T⌋])]`` of every route under a static ``observer``, exactly over
        ``α ~ U[prefix_range]`` (:func:`learners.surrogate.prefix_weights`); shape (N,).

        Against an observer that never learns this is what walking the route every episode earns.
        """
        from .surrogate import prefix_weights

        tg = self.problem.true_goal
        return np.array([float(prefix_weights(len(r), prefix_range) @ np.asarray(observer.posterior(r))[:, tg])
                         for r in self.routes])

    def best_route(self, observer, prefix_range: tuple[float, float] = (0.4, 0.6)) -> dict:
        """The route of least :meth:`expected_p_true` under a static ``observer`` (a reference for how low
        a learner walking one route could go at this budget).

        Returns
        -------
        dict
            ``name``, ``index``, ``p_true`` (its D), ``cost_ratio``, and ``honest_p_true`` /
            ``am_p_true`` (D of the library's honest and AM routes; NaN where AM is over the budget).
        """
        d = self.expected_p_true(observer, prefix_range)
        i = int(np.argmin(d))
        am = self.names.index("am") if "am" in self.names else None
        return {"name": self.names[i], "index": i, "p_true": float(d[i]), "cost_ratio": float(self.cost_ratios[i]),
                "honest_p_true": float(d[self.names.index("honest")]),
                "am_p_true": float(d[am]) if am is not None else math.nan, "routes": len(self)}

    @classmethod
    def build(cls, problem: Problem, budget: float | None = None, waypoint_spacing: int = 0) -> "RouteLibrary":
        """Every candidate route of the module docstring whose cost ratio is at most ``budget``.

        Parameters
        ----------
        problem : Problem
        budget : float, optional
            Cost-ratio budget (default: AM's cost ratio on ``problem``).
        waypoint_spacing : int
            Lattice spacing (cells) of the waypoint routes; 0: ``max(2, round(max(width, height) / 10))``;
            negative: no waypoint routes (the ``waypoint_spacing`` of
            :class:`learners.anticipate.AnticipateConfig`).

        Returns
        -------
        RouteLibrary
            Distinct routes (by cells), in a fixed order: honest first.

        Raises
        ------
        DPPError
            ``budget`` below 1.
        """
        f = problem_fields(problem)
        grid, tg = problem.grid, problem.true_goal
        opt = f.optimal_cost(problem.start, tg)
        am = am_path(problem)
        # a walk costs at least C*: a ratio below 1 is the rounding of summing its moves in another order
        am_ratio = max(1.0, am.cost(problem.diagonal_cost) / opt)
        budget = am_ratio if budget is None else float(budget)
        if not budget >= 1.0:
            raise DPPError(f"budget is a cost ratio and must be >= 1, got {budget}")
        out: list[tuple[str, Trajectory]] = [("honest", f.optimal_path(problem.start, tg)), ("am", am)]

        def attempt(name: str, make: Callable[[], Trajectory]) -> None:
            try:
                out.append((name, make()))
            except PlanningError:  # a strategy that cannot be built on this problem is simply absent
                pass

        # test-time DEAM (argmax, pruning 0); its random tie-breaks are fixed so the library is too
        attempt("deam", lambda: DEAMPlanner(mode="argmax", prune=0.0).plan(problem, np.random.default_rng(0)))
        for s in (1, 2, 3, 4):
            attempt(f"ds{s}", lambda s=s: ds_path(problem, s))
        for g in range(problem.n_goals):
            if g == tg:
                continue
            pair = Problem(grid, problem.start, (problem.real_goal, problem.goals[g]), 0, problem.diagonal_cost)
            attempt(f"am/g{g}", lambda pair=pair: am_path(pair))
            for s in (1, 2, 3, 4):
                attempt(f"ds{s}/g{g}", lambda pair=pair, s=s: ds_path(pair, s))
            to_decoy = f.optimal_path(problem.start, g)
            for frac in SEGMENT_FRACTIONS:
                k = max(1, int(round(frac * len(to_decoy))))
                turn = tuple(int(v) for v in to_decoy.cells[k])
                out.append((f"via/g{g}@{frac:g}", _join(to_decoy.cells[: k + 1], f.optimal_path(turn, tg).cells)))
        spacing = int(waypoint_spacing) if waypoint_spacing else max(2, int(round(max(grid.width, grid.height) / 10)))
        if spacing > 0:
            out.extend(_waypoint_routes(problem, f, spacing, budget * opt))

        routes, names, seen = [], [], set()
        for name, r in out:
            info = getattr(r, "info", {}) or {}
            if info.get("truncated") or r.end != problem.real_goal or r.start != problem.start:
                continue
            if r.cost(problem.diagonal_cost) > budget * opt * (1 + 1e-12) + 1e-9:
                continue
            if _visits_goal_early(r, problem.real_goal):
                continue
            key = r.cells.tobytes()
            if key in seen:
                continue
            if r.invalid_reason(grid) is not None:  # e.g. a water rule broken by a joined leg
                continue
            seen.add(key)
            routes.append(Trajectory(r.cells, r.actions, {}))
            names.append(name)
        return cls(problem, routes, names, budget, am_ratio)


def _join(first: np.ndarray, second: np.ndarray) -> Trajectory:
    """Cells of two legs, the second starting where the first ends."""
    return Trajectory.from_cells(np.concatenate([np.asarray(first), np.asarray(second)[1:]]))


def _visits_goal_early(route: Trajectory, goal) -> bool:
    hits = np.flatnonzero((route.cells[:, 0] == goal[0]) & (route.cells[:, 1] == goal[1]))
    return hits.size > 0 and hits[0] != len(route)


def _waypoint_routes(problem: Problem, f: CostFields, spacing: int, max_cost: float) -> list[tuple[str, Trajectory]]:
    """Optimal legs start → w → true goal through lattice cells ``w`` (cost at most ``max_cost``)."""
    grid, tg = problem.grid, problem.true_goal
    xs = np.arange(spacing // 2, grid.width, spacing)
    ys = np.arange(spacing // 2, grid.height, spacing)
    start_field = CostFields.compute(grid, [problem.start], problem.diagonal_cost)
    d_start = start_field.dist[0]
    d_goal = f.dist[tg]
    goals = set(problem.goals)
    pts = []
    for y in ys:
        for x in xs:
            c = (int(x), int(y))
            if not grid.is_passable(c) or c in goals or c == problem.start:
                continue
            i = grid.index(c)
            if np.isfinite(d_start[i]) and d_start[i] + d_goal[i] <= max_cost + 1e-9:
                pts.append(c)
    if not pts:
        return []
    # one multi-target Dijkstra gives the start → w legs (a field per waypoint, followed from the start)
    legs = CostFields.compute(grid, pts, problem.diagonal_cost)
    out = []
    for j, c in enumerate(pts):
        first = legs.optimal_path(problem.start, j)
        out.append((f"via/({c[0]},{c[1]})", _join(first.cells, f.optimal_path(c, tg).cells)))
    return out


#: The route library class of each domain by its name (:attr:`dpp.domain.Domain.name`): a class, or
#: ``"module:Class"`` imported on first use (the graph's library imports this module).
ROUTE_LIBRARIES: dict[str, type[RouteLibrary] | str] = {
    "grid": RouteLibrary,
    "graph": "learners.graph_routes:GraphRouteLibrary",
}


def register_route_library(domain: str, library: type[RouteLibrary] | str) -> None:
    """Make ``library`` (a :class:`RouteLibrary` subclass, or ``"module:Class"``) the route library of the
    problems of the domain named ``domain`` (a new domain's candidate routes for the anticipating agent and
    the static frontier).

    Raises
    ------
    DPPError
        ``library`` is neither a RouteLibrary subclass nor a ``"module:Class"`` string.
    """
    ok = (isinstance(library, str) and library.count(":") == 1) or (
        isinstance(library, type) and issubclass(library, RouteLibrary))
    if not ok:
        raise DPPError(f"register_route_library({domain!r}, ...) needs a RouteLibrary subclass or a 'module:Class' "
                       f"string, got {library!r}")
    ROUTE_LIBRARIES[str(domain)] = library


def route_library_class(problem) -> type[RouteLibrary]:
    """The route library class of ``problem``'s domain (:data:`ROUTE_LIBRARIES`).

    Raises
    ------
    InvalidProblemError
        The problem's domain has no route library (e.g. the continuous plane); the message names the
        problem, its domain and the fix.
    """
    name = domain_of(problem).name
    entry = ROUTE_LIBRARIES.get(name)
    if entry is None:
        known = ", ".join(ROUTE_LIBRARIES)
        label = getattr(problem, "name", "") or type(problem).__name__
        raise InvalidProblemError(
            f"{label} is a problem of the {name} domain, which has no route library (the candidate routes of the "
            f"anticipating agent and the static frontier; domains with one: {known}); use a problem of those "
            f"domains, or register one with learners.routes.register_route_library({name!r}, YourRouteLibrary)")
    if isinstance(entry, str):
        module, _, attr = entry.partition(":")
        entry = ROUTE_LIBRARIES[name] = getattr(import_module(module), attr)
    return entry


def has_route_library(problem) -> bool:
    """Whether ``problem``'s domain has a route library (:func:`route_library_class` would return one)."""
    return domain_of(problem).name in ROUTE_LIBRARIES
