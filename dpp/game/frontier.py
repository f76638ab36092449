"""The static deception–cost frontier: how unrecognisable a walk can be at each cost budget.

For a problem and an observer that does not learn (a cost-based one, or a learned one held fixed), every
route ``r`` from the start to the true goal has

* a **cost ratio** ``c(r) = cost(r) / C*`` (path cost over the optimal cost to the true goal;
  dimensionless, 1 for an optimal route), and
* an **expected revealed probability of the true goal** ``D(r) = E_α[P(G* | r[0:⌊α T⌋])]`` over the
  protocol's prefix fraction ``α ~ U[lo, hi]`` (``T`` the route's number of moves; computed exactly by
  :func:`learners.surrogate.prefix_weights`, as :meth:`learners.anticipate.RouteLibrary.expected_p_true`
  does).  Against an observer that never learns this is what walking ``r`` every episode earns.

The frontier at a budget ``b`` (a cost ratio ``>= 1``) is ``min {D(r) : c(r) <= b}``; it is
non-increasing in ``b``.  :func:`static_frontier` gives

* ``route_library``: the frontier over the anticipating agent's candidate routes (the route library of
  the problem's domain, :func:`learners.routes.route_library_class`: on a grid
  :class:`learners.routes.RouteLibrary`, on a graph :class:`learners.graph_routes.GraphRouteLibrary`;
  honest, AM, DEAM, ds1–ds4 where the domain has them, their single-decoy variants, segment and
  waypoint routes), the route reaching it, and the whole library's Pareto staircase;
* ``planners``: every static planner (:data:`dpp.game.registry.PLANNER_METHODS`) as a point
  ``(c, D)`` of its own planned route, scored the same way, so points and frontier are comparable;
* ``exact`` (optional): the true optimum over *every* route within the largest budget
  (:func:`exact_frontier`: a dynamic programme against AM, DEAM and ms-minimal, which reaches the 49 × 49
  benchmark maps; an enumeration, small maps only, against any other static observer), and the gap
  ``library − exact`` (``>= 0``: the library's routes are among them), i.e. how far the library is from
  the optimum.  The exact search walks the grid's 8 moves (its dynamic programme counts diagonal moves),
  so it is for grid problems; on another domain (a road graph) the frontier is the library's and the
  planners' only.

The library and the exact search are built once at the largest budget; the point at a smaller budget
is the best route within it (a route library built at that budget holds exactly those routes).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from dpp.domain import domain_of
from dpp.errors import DPPError, PlanningError
from dpp.problem import Problem
from learners.routes import RouteLibrary, route_library_class
from learners.surrogate import prefix_weights

from .registry import PLANNER_METHODS, make_planner
# the exact search and the scoring it shares with the frontier, re-exported: one import for a user
from .route_search import (DEFAULT_PREFIX_RANGE, EXACT_ROUTE_SETS, MAX_EXACT_ROUTES, MAX_PROGRAMME_WORK, ExactSearch,
                           best_within, check_budgets, check_exact_domain, depends_on_last_cell, exact_frontier,
                           expected_p_true, pareto_staircase, within_budget)

__all__ = [
    "DEFAULT_BUDGETS",
    "DEFAULT_PREFIX_RANGE",
    "EXACT_ROUTE_SETS",
    "MAX_EXACT_ROUTES",
    "MAX_PROGRAMME_WORK",
    "FrontierResult",
    "ExactSearch",
    "expected_p_true",
    "route_kind",
    "pareto_staircase",
    "check_budgets",
    "exact_frontier",
    "depends_on_last_cell",
    "static_frontier",
    "plot_frontier",
]

#: The budgets of the issue's question ("at most 25 % longer than the shortest route ...").
DEFAULT_BUDGETS = (1.1, 1.25, 1.5, 2.0)


def route_kind(name: str) -> str:
    """The strategy family of a route library name: ``honest``, ``am``, ``deam``, ``ds1``–``ds4`` (also for
    their single-decoy variants ``am/g2``, ``ds3/g1``), ``segment`` (``via/g1@0.5``) or ``waypoint``
    (``via/(12,47)``).

    Examples
    --------
    >>> [route_kind(n) for n in ("honest", "ds3/g1", "via/g2@0.75", "via/(12,47)")]
    ['honest', 'ds3', 'segment', 'waypoint']
    """
    head, _, tail = str(name).partition("/")
    if head == "via":
        return "segment" if "@" in tail else "waypoint"
    return head


# -- the frontier ----------------------------------------------------------------------------------
@dataclass
class FrontierResult:
    """The static frontier of one problem against one observer (:func:`static_frontier`).

    Every ``cost_ratio`` is path cost / optimal cost to the true goal (dimensionless, ``>= 1``); every
    ``p_true`` is ``D = E_α[P(G* | prefix)]``, a probability.

    Attributes
    ----------
    problem, observer : str
        Their names.
    budgets : tuple of float
        The cost-ratio budgets, as given.
    prefix_range : (float, float)
        The range of α.
    optimal_cost : float
        ``C*`` (the map's cost units).
    route_library : list of dict
        Per budget: ``budget``, ``cost_ratio`` and ``p_true`` of the library's best route within it, its
        ``name`` and ``kind`` (:func:`route_kind`), and ``routes`` (library routes within the budget).
    staircase : list of dict
        The library's Pareto front up to the largest budget: ``cost_ratio``, ``p_true``, ``name``.
    planners : dict of str to dict
        Per static planner: ``cost_ratio``, ``p_true``, ``steps``, ``truncated``, ``within`` (the
        smallest budget its cost ratio fits, or None); ``error`` (and null numbers) where it cannot plan.
    exact : list of dict, optional
        Per budget (:meth:`ExactSearch.at`), with ``gap`` = library − exact ``p_true``; None when not
        searched.
    exact_staircase : list of dict, optional
        The exact Pareto front (``cost_ratio``, ``p_true``).
    """

    problem: str
    observer: str
    budgets: tuple
    prefix_range: tuple
    optimal_cost: float
    route_library: list
    staircase: list
    planners: dict
    exact: list | None = None
    exact_staircase: list | None = None

    def to_dict(self) -> dict:
        """A JSON-ready dict: the CLI's ``--json`` object."""
        out = {"problem": self.problem, "observer": self.observer, "budgets": list(self.budgets),
               "prefix_range": list(self.prefix_range), "optimal_cost": self.optimal_cost,
               "route_library": self.route_library, "staircase": self.staircase, "planners": self.planners}
        if self.exact is not None:
            out["exact"] = self.exact
            out["exact_staircase"] = self.exact_staircase
        return out


def _cost_observer(name: str, problem: Problem):
    """A cost-based observer by name; a learned one must be built and held fixed by the caller."""
    from .observers import COST_OBSERVERS, build_observer
    from .names import SETTINGS_SEPARATOR

    if name.strip().split(SETTINGS_SEPARATOR)[0] not in COST_OBSERVERS:
        raise DPPError(f"observer {name!r}: a static frontier takes a cost-based observer by name "
                       f"({', '.join(COST_OBSERVERS)}); build a learned one held fixed and pass it "
                       f"(dpp.game.observers.build_observer(name, problem, seed, fixed=True).observer)")
    return build_observer(name, problem).observer


def _planner_points(problem, observer, methods: Sequence[str], prefix_range, opt: float,
                    budgets: Sequence[float], seed: int) -> dict:
    domain = domain_of(problem)
    out = {}
    for method in methods:
        try:
            route = make_planner(method).plan(problem, np.random.default_rng(seed))
        except PlanningError as exc:
            out[method] = {"cost_ratio": None, "p_true": None, "error": str(exc)}
            continue
        ratio = domain.path_cost(problem, route) / opt
        fits = [b for b in sorted(budgets) if within_budget(ratio, b)]
        out[method] = {"cost_ratio": float(ratio), "p_true": expected_p_true(observer, problem, route, prefix_range),
                       "steps": len(route), "truncated": bool((route.info or {}).get("truncated", False)),
                       "within": fits[0] if fits else None}
    return out


def static_frontier(problem, observer, budgets: Sequence[float] = DEFAULT_BUDGETS,
                    prefix_range: tuple[float, float] = DEFAULT_PREFIX_RANGE, *,
                    methods: Sequence[str] = PLANNER_METHODS, exact: bool = False, exact_route_set: str = "walks",
                    max_exact_routes: int = MAX_EXACT_ROUTES, seed: int = 0,
                    library: RouteLibrary | None = None) -> FrontierResult:
    """The static deception–cost frontier of ``problem`` against ``observer`` (module docstring).

    Parameters
    ----------
    problem : Problem or GraphProblem
        A problem of a domain with a route library (:data:`learners.routes.ROUTE_LIBRARIES`: the grid, a
        graph); ``exact`` needs a grid problem.
    observer : object or str
        A static observer (``posterior(trajectory)``): a cost-based one, or a learned one held fixed
        (:func:`dpp.game.observers.build_observer` with ``fixed=True``); it is never updated here.  A
        cost-based observer's name (``"am"``, ``"ms-minimal:beta=1"``) is built for ``problem``.
    budgets : sequence of float
        Cost-ratio budgets (path cost / optimal cost), each ``>= 1``.
    prefix_range : (float, float)
        The range of the prefix fraction α of ``D``.
    methods : sequence of str
        The static planners scored as points (default all of :data:`PLANNER_METHODS`).
    exact : bool
        Also run :func:`exact_frontier` up to the largest budget (its ``"auto"`` method: the dynamic
        programme against AM, DEAM, ms-minimal; else the enumeration, small maps only).
    exact_route_set : {"walks", "simple"}
        Its route set (:func:`exact_frontier`).
    max_exact_routes : int
        Its route limit.
    seed : int
        Seeds the planners' random tie-breaks (DEAM's).
    library : RouteLibrary, optional
        A library of the problem's domain built at (at least) the largest budget, reused; default built here.

    Returns
    -------
    FrontierResult

    Raises
    ------
    DPPError
        A bad budget or prefix range, an observer name that is not a cost-based observer's, a problem
        whose domain has no route library, an exact search on a problem that is not a grid problem or
        over its limits.

    Examples
    --------
    >>> from dpp import GridMap, Problem
    >>> from observers.cost_based import AMObserver
    >>> p = Problem(GridMap.from_string("..."), (1, 0), [(2, 0), (0, 0)], 0, 1.414, name="corridor")
    >>> r = static_frontier(p, AMObserver(p), [1.0, 3.0], methods=("honest",), exact=True)
    >>> [round(e["p_true"], 4) for e in r.exact]     # at 3: step to the decoy and back, 1 / (1 + e^2)
    [0.5, 0.1192]
    """
    budgets = check_budgets(budgets)
    prefix_weights(1, prefix_range)  # checks the range before any work
    library_class = route_library_class(problem)  # refuses a domain without one, naming the fix
    if exact:
        check_exact_domain(problem)
    if isinstance(observer, str):
        observer = _cost_observer(observer, problem)
    prefix_range = tuple(float(v) for v in prefix_range)
    top = max(budgets)
    if library is None:
        library = library_class.build(problem, top)
    elif library.budget < top * (1 - 1e-12):
        raise DPPError(f"the route library was built for budget {library.budget:g}, below the largest budget {top:g}")
    d = library.expected_p_true(observer, prefix_range)
    ratios = library.cost_ratios
    opt = domain_of(problem).optimal_cost(problem, problem.true_goal)

    rows = []
    for b in budgets:
        i = best_within(ratios, d, b)  # honest (ratio 1) is always within a budget >= 1
        rows.append({"budget": b, "cost_ratio": float(ratios[i]), "p_true": float(d[i]), "name": library.names[i],
                     "kind": route_kind(library.names[i]), "routes": int(np.count_nonzero(within_budget(ratios, b)))})
    stairs = [{"cost_ratio": c, "p_true": p, "name": library.names[i]}
              for c, p, i in pareto_staircase(ratios, d) if within_budget(c, top)]
    planners = _planner_points(problem, observer, methods, prefix_range, opt, budgets, seed)
    result = FrontierResult(problem.name or domain_of(problem).map_summary(problem)["map_name"], str(getattr(observer, "name", type(observer).__name__)),
                            budgets, prefix_range, float(opt), rows, stairs, planners)
    if exact:
        search = exact_frontier(problem, observer, top, prefix_range, exact_route_set, max_exact_routes)
        result.exact = []
        for b, row in zip(budgets, rows):
            e = search.at(b)
            e["gap"] = row["p_true"] - e["p_true"]
            result.exact.append(e)
        result.exact_staircase = [{"cost_ratio": c, "p_true": p}
                                  for c, p, _ in pareto_staircase(search.cost_ratios, search.p_true)]
    return result


def _steps(stairs: list[dict], right: float) -> tuple[list[float], list[float]]:
    """The x, y of a step curve through Pareto points (held flat to ``right``)."""
    xs, ys = [], []
    for s in stairs:
        if xs:
            xs.append(s["cost_ratio"])
            ys.append(ys[-1])
        xs.append(s["cost_ratio"])
        ys.append(s["p_true"])
    xs.append(max(right, xs[-1]))
    ys.append(ys[-1])
    return xs, ys


def plot_frontier(result: FrontierResult, path) -> None:
    """Draw ``P(G*)`` (``D``) against cost ratio: the library's frontier as a step curve, its point at each
    budget, the exact frontier (dashed) when searched, and the planners as labelled points; saved as PNG.

    Parameters
    ----------
    result : FrontierResult
    path : str or path-like
        The PNG file (its folder must exist).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.0, 4.6), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    top = max(result.budgets)  # both frontiers are known up to the largest budget only
    xs, ys = _steps(result.staircase, top)
    ax.step(xs, ys, where="post", color="tab:blue", lw=2, label="route library frontier")
    ax.plot([r["budget"] for r in result.route_library], [r["p_true"] for r in result.route_library], "o",
            color="tab:blue", mfc="white", label="library best within each budget")
    if result.exact is not None:
        xs, ys = _steps(result.exact_staircase, top)
        ax.step(xs, ys, where="post", color="black", ls="--", lw=1.2,
                label=f"exact ({result.exact[0]['route_set']})")
    for b in result.budgets:
        ax.axvline(b, color="0.85", lw=0.8, zorder=0)
    at: dict[tuple[float, float], list[str]] = {}  # planners on the same point share one label
    for method, v in result.planners.items():
        if v.get("cost_ratio") is not None and v["cost_ratio"] <= 3 * top:  # a truncated walk would squash the axis
            at.setdefault((round(v["cost_ratio"], 4), round(v["p_true"], 4)), []).append(method)
    for (x, y), names in at.items():
        ax.plot(x, y, "s", color="tab:red", ms=6)
        ax.annotate(", ".join(names), (x, y), textcoords="offset points", xytext=(5, 4), fontsize=8)
    ax.plot([], [], "s", color="tab:red", label="static planners")
    lo, hi = result.prefix_range
    ax.set_xlabel("cost ratio (path cost / optimal cost)")
    ax.set_ylabel(f"P(G*) over prefixes α ~ U[{lo:g}, {hi:g}]")
    ax.set_ylim(-0.03, 1.03)
    ax.set_title(f"{result.problem} against {result.observer}: the deception–cost frontier", fontsize=10)
    ax.legend(fontsize=8, loc="upper right")
    fig.savefig(path, dpi=110)
