"""The exact search behind the static frontier: every route within a cost budget, scored.

:func:`exact_frontier` finds the least expected revealed probability of the true goal,
``D(r) = E_α[P(G* | r[0:⌊α T⌋])]`` (a probability; ``α ~ U[lo, hi]``), over *every* route within a
cost-ratio budget (path cost / optimal cost, dimensionless), not just a library of candidates, so
:func:`dpp.game.frontier.static_frontier` can say how far its route library is from the optimum.  Two
methods: an enumeration (any static observer, small maps) and a dynamic programme (observers whose
belief depends on the last cell only, :func:`depends_on_last_cell`; the benchmark's 49 × 49 maps).
Both walk the grid's 8 moves (the programme counts diagonal moves to know a walk's cost), so the exact
search is for grid problems (:func:`check_exact_domain`); the frontier of another domain (a road graph)
is its route library's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from dpp.errors import DPPError, InvalidProblemError
from dpp.problem import Problem
from dpp.trajectory import Trajectory
from learners.surrogate import prefix_weights
from planners.fields import problem_fields

__all__ = [
    "DEFAULT_PREFIX_RANGE",
    "EXACT_ROUTE_SETS",
    "MAX_EXACT_ROUTES",
    "MAX_PROGRAMME_WORK",
    "ExactSearch",
    "check_budgets",
    "check_exact_domain",
    "within_budget",
    "best_within",
    "expected_p_true",
    "pareto_staircase",
    "depends_on_last_cell",
    "exact_frontier",
]

#: The protocol's range of the prefix fraction α (the paper's and the experiments').
DEFAULT_PREFIX_RANGE = (0.4, 0.6)
#: Route sets of the exact search: every walk the game allows, or simple paths only.
EXACT_ROUTE_SETS = ("walks", "simple")
#: The most routes :func:`exact_frontier` enumerates by default (about a minute against a cost-based observer).
MAX_EXACT_ROUTES = 200_000
#: The most work (cells × Σ_T Σ_k k, element updates per move) of the exact dynamic programme: about five
#: minutes on one core; drl-13 (49 × 49) at budget 2 is about a tenth of it.
MAX_PROGRAMME_WORK = 1e9
# the library's own tolerance on the budget (RouteLibrary.build)
_REL_TOL, _ABS_TOL = 1e-12, 1e-9


def within_budget(cost_ratio: np.ndarray | float, budget: float) -> np.ndarray | bool:
    """Whether a cost ratio is within ``budget`` (with the route library's tolerance)."""
    return np.asarray(cost_ratio) <= budget * (1 + _REL_TOL) + _ABS_TOL


def check_budgets(budgets: Sequence[float]) -> tuple[float, ...]:
    """The budgets as floats, checked: at least one, each a finite cost ratio ``>= 1``.

    Raises
    ------
    DPPError
        No budget, or one below 1 or not finite (the message names it).
    """
    out = tuple(float(b) for b in budgets)
    if not out:
        raise DPPError("give at least one budget (a cost ratio >= 1, e.g. 1.25)")
    for b in out:
        if not (math.isfinite(b) and b >= 1.0):
            raise DPPError(f"budget {b!r} is not a cost ratio >= 1 (path cost / optimal cost; 1 = honest only), "
                           f"e.g. 1.1,1.25,1.5,2.0")
    return out


def check_exact_domain(problem) -> None:
    """Refuse an exact search on a problem that is not a grid problem (module docstring).

    Raises
    ------
    InvalidProblemError
        ``problem`` is not a :class:`dpp.Problem`; the message names it and the alternative.
    """
    if not isinstance(problem, Problem):  # an input check: the search's moves are the grid's 8
        label = getattr(problem, "name", "") or type(problem).__name__
        raise InvalidProblemError(
            f"{label} is a {type(problem).__name__}: the exact search walks a grid's 8 moves, so it is for grid "
            f"problems (e.g. drl-N); leave out --exact (exact=False) for this problem's route-library frontier")


def expected_p_true(observer, problem: Problem, route: Trajectory,
                    prefix_range: tuple[float, float] = DEFAULT_PREFIX_RANGE,
                    posterior: np.ndarray | None = None) -> float:
    """``D(r) = E_α[P(G* | r[0:⌊α T⌋])]``, ``α ~ U[prefix_range]``, of one route under a static observer.

    Parameters
    ----------
    observer
        Has ``posterior(trajectory) -> (T + 1, G)``.
    problem : Problem
        Gives the true goal.
    route : Trajectory
    prefix_range : (float, float)
    posterior : ndarray, optional
        ``observer.posterior(route)`` when already computed.

    Returns
    -------
    float
        A probability, the same number as :meth:`learners.anticipate.RouteLibrary.expected_p_true`.
    """
    post = observer.posterior(route) if posterior is None else posterior
    return float(prefix_weights(len(route), prefix_range) @ np.asarray(post)[:, problem.true_goal])


def pareto_staircase(cost_ratios: np.ndarray, p_true: np.ndarray) -> list[tuple[float, float, int]]:
    """The routes on the lower-left Pareto front: ``(cost_ratio, p_true, index)``, by increasing cost ratio,
    each strictly below the one before (ties to the cheaper, then the lower index).

    The frontier at budget ``b`` is the ``p_true`` of the last step with ``cost_ratio <= b``.
    """
    order = np.lexsort((np.arange(len(cost_ratios)), p_true, cost_ratios))
    out, best = [], math.inf
    for i in order:
        if p_true[i] < best:
            best = float(p_true[i])
            out.append((float(cost_ratios[i]), best, int(i)))
    return out


def best_within(cost_ratios: np.ndarray, p_true: np.ndarray, budget: float) -> int | None:
    """Index of the least ``p_true`` among the routes within ``budget`` (ties to the cheaper, then the
    lower index); None when none is."""
    ok = np.flatnonzero(within_budget(cost_ratios, budget))
    if ok.size == 0:
        return None
    return int(ok[np.lexsort((ok, cost_ratios[ok], p_true[ok]))[0]])


@dataclass
class ExactSearch:
    """Every route within a budget, scored: the outcome of :func:`exact_frontier`.

    Attributes
    ----------
    route_set : {"walks", "simple"}
        Which routes were searched (:func:`exact_frontier`).
    max_budget : float
        The largest budget searched (cost ratio).
    cells : list of ndarray
        Each route's cells, shape (T + 1, 2).
    cost_ratios, p_true : ndarray of float64, shape (N,)
        Each route's cost ratio and ``D``.
    counts : ndarray of float64, shape (N,)
        How many routes each stands for: 1 each when enumerated; with the dynamic programme each is the
        best of the routes with its number of moves and of diagonal moves (so its cost), and counts them.
    method : {"enumeration", "dynamic programme"}
        How the routes were searched (:func:`exact_frontier`).
    """

    route_set: str
    max_budget: float
    cells: list
    cost_ratios: np.ndarray
    p_true: np.ndarray
    counts: np.ndarray | None = None
    method: str = "enumeration"

    def __post_init__(self) -> None:
        if self.counts is None:
            self.counts = np.ones(len(self.p_true))

    def at(self, budget: float) -> dict:
        """The optimum within ``budget``: ``p_true``, ``cost_ratio``, ``path`` (cells), ``routes`` (how many
        routes lie within the budget, all scored; a float past 2**53), ``route_set`` and ``method``.

        Raises
        ------
        DPPError
            ``budget`` above the largest budget searched.
        """
        if not within_budget(budget, self.max_budget):
            raise DPPError(f"budget {budget:g} is above the largest budget searched, {self.max_budget:g}; search "
                           f"again with the larger one")
        i = best_within(self.cost_ratios, self.p_true, budget)
        n = float(self.counts[within_budget(self.cost_ratios, budget)].sum())
        return {"budget": float(budget), "p_true": float(self.p_true[i]), "cost_ratio": float(self.cost_ratios[i]),
                "path": self.cells[i].tolist(), "routes": int(n) if n < 2 ** 53 else n,
                "route_set": self.route_set, "method": self.method}


def _enumerate_routes(problem: Problem, max_cost: float, simple: bool, max_routes: int) -> list[tuple[list[int], float]]:
    """Depth-first: every route (flat cells) from the start to the true goal of cost at most ``max_cost``
    that reaches the true goal only at its end, pruned by the true goal's cost-to-go."""
    f = problem_fields(problem)
    nbr, costs = f.nbr, f.costs
    to_goal = f.dist[problem.true_goal]
    start, goal = problem.grid.index(problem.start), int(f.goal_cells[problem.true_goal])
    out: list[tuple[list[int], float]] = []
    path, on_path = [start], {start}

    def refuse() -> DPPError:
        return DPPError(
            f"the exact search finds more than {max_routes:,} routes within cost ratio {max_cost / to_goal[start]:g} "
            f"on {problem.name or problem.grid.name} ({problem.grid.width}x{problem.grid.height}); it is for small "
            f"maps: give smaller budgets, a smaller map, simple paths only, or a larger route limit")

    def visit(cell: int, cost: float) -> None:
        for a in range(8):
            nxt = int(nbr[cell, a])
            if nxt < 0:
                continue
            c = cost + costs[a]
            if c + to_goal[nxt] > max_cost:
                continue
            if nxt == goal:
                if len(out) >= max_routes:
                    raise refuse()
                out.append((path + [nxt], c))
                continue
            if simple and nxt in on_path:
                continue
            path.append(nxt)
            on_path.add(nxt)
            visit(nxt, c)
            path.pop()
            if simple:
                on_path.discard(nxt)

    if start == goal:
        raise DPPError("the start is the true goal: there is no route to search")
    visit(start, 0.0)
    return out


def depends_on_last_cell(observer) -> bool:
    """Whether ``observer``'s belief after a prefix depends on the prefix's last cell only.

    True for AM's and DEAM's observers and Masters & Sardina's ``minimal`` form: their logits differ from
    goal to goal only by ``d_g(start) − d_g(cell)`` (the cost walked is common to every goal and cancels
    in the normalisation; AM's Q-differences are snapped to 1e-6, so up to that).  Masters & Sardina's
    ``simple`` and ``complex`` forms depend on the cost walked, a learned observer on the whole prefix.
    """
    from observers.cost_based import AMObserver, DEAMObserver
    from observers.masters_sardina import MastersSardinaObserver

    return isinstance(observer, (AMObserver, DEAMObserver)) or (
        isinstance(observer, MastersSardinaObserver) and observer.form == "minimal")


def _walk_programme(problem: Problem, observer, max_cost: float,
                    prefix_range: tuple[float, float]) -> list[tuple[np.ndarray, float, float]]:
    """The best walk (least ``D``) for every number of moves ``T`` and of diagonal moves, by dynamic
    programming, for an observer whose belief depends on the last cell only (:func:`depends_on_last_cell`).

    ``D = Σ_k w_T[k] h(cell_k)`` with ``h`` the belief in the true goal at a cell, so per ``T`` a forward
    pass over (moves so far, cell, diagonal moves so far) finds the least sum; the cost of a state is
    ``straight + diagonal × diagonal_cost``, pruned by the true goal's cost-to-go as the enumeration is.
    Returns ``(flat cells, cost, number of walks)`` per final state reached.
    """
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import dijkstra

    from dpp.moves import DIAGONAL

    f = problem_fields(problem)
    grid, tg = problem.grid, problem.true_goal
    nbr, costs = f.nbr, f.costs
    to_goal = f.dist[tg]
    start, goal = grid.index(problem.start), int(f.goal_cells[tg])
    rows, acts = np.nonzero(nbr >= 0)
    graph = csr_matrix((costs[acts], (rows, nbr[rows, acts])), shape=(grid.n_cells,) * 2)
    from_start, pred = dijkstra(graph, indices=start, return_predecessors=True)
    keep = np.flatnonzero(from_start + to_goal <= max_cost)  # the cells some route within the budget visits
    m = keep.size
    local = np.full(grid.n_cells, -1)
    local[keep] = np.arange(m)

    def walk_to(cell: int) -> list[int]:  # a legal walk from the start (a shortest one)
        out = [cell]
        while out[-1] != start:
            out.append(int(pred[out[-1]]))
        return out[::-1]

    h = np.array([float(observer.posterior(Trajectory.from_flat(grid, np.array(walk_to(int(c)))))[-1, tg])
                  for c in keep])
    moves = []  # per action: (sources, targets) among the kept cells, and whether it is diagonal
    for a in range(8):
        ok = (nbr[keep, a] >= 0) & (local[np.maximum(nbr[keep, a], 0)] >= 0)
        moves.append((np.flatnonzero(ok), local[nbr[keep[ok], a]], int(DIAGONAL[a])))
    pred_of = [np.full(m, -1) for _ in range(8)]
    for a, (src, dst, _) in enumerate(moves):
        pred_of[a][dst] = src
    g_local, s_local = int(local[goal]), int(local[start])
    to_goal_local = to_goal[keep]
    diagonal_cost = float(costs[DIAGONAL][0])
    max_moves = int(math.floor(max_cost / min(1.0, diagonal_cost) + 1e-9))
    work = m * max_moves ** 3 / 6
    if work > MAX_PROGRAMME_WORK:
        raise DPPError(f"the exact search over walks within cost ratio {max_cost / to_goal[start]:g} on "
                       f"{problem.name or grid.name} ({m} cells, up to {max_moves} moves) is about "
                       f"{work / MAX_PROGRAMME_WORK:.1f} times the work allowed (minutes each); give smaller budgets "
                       f"or a smaller map")
    out = []
    for t in range(1, max_moves + 1):
        w = prefix_weights(t, prefix_range)
        value = np.full((m, 1), np.inf)
        value[s_local, 0] = w[0] * h[s_local]
        count = np.zeros((m, 1))
        count[s_local, 0] = 1.0
        back = []
        for k in range(t):
            nxt = np.full((m, k + 2), np.inf)
            nxt_count = np.zeros((m, k + 2))
            step = np.full((m, k + 2), -1, dtype=np.int8)
            for a, (src, dst, sh) in enumerate(moves):
                cand, here = value[src], nxt[dst, sh: sh + k + 1]
                better = cand < here
                nxt[dst, sh: sh + k + 1] = np.where(better, cand, here)
                step[dst, sh: sh + k + 1] = np.where(better, a, step[dst, sh: sh + k + 1])
                nxt_count[dst, sh: sh + k + 1] += count[src]
            diag = np.arange(k + 2)
            cost = (k + 1 - diag) + diag * diagonal_cost
            dead = cost[None, :] + to_goal_local[:, None] > max_cost
            if k + 1 < t:
                dead[g_local] = True  # an episode ends at the true goal
            else:
                dead[np.arange(m) != g_local] = True
            nxt[dead], nxt_count[dead] = np.inf, 0.0
            value, count = nxt + w[k + 1] * np.where(np.isfinite(h), h, 0.0)[:, None], nxt_count
            back.append(step)
            if not np.isfinite(value).any():
                break
        else:
            for nd in np.flatnonzero(np.isfinite(value[g_local])):
                cells, c, d = [g_local], g_local, int(nd)
                for k in range(t - 1, -1, -1):
                    a = int(back[k][c, d])
                    c, d = int(pred_of[a][c]), d - moves[a][2]
                    cells.append(c)
                cost = (t - nd) + nd * diagonal_cost
                out.append((keep[np.array(cells[::-1])], float(cost), float(count[g_local, nd])))
    return out


def exact_frontier(problem: Problem, observer, max_budget: float,
                   prefix_range: tuple[float, float] = DEFAULT_PREFIX_RANGE, route_set: str = "walks",
                   max_routes: int = MAX_EXACT_ROUTES, method: str = "auto") -> ExactSearch:
    """Search every route within ``max_budget``: the exact frontier.

    Route sets
    ----------
    ``"walks"`` (default): every walk of legal moves (8-connected, no corner cutting, the map's water rule)
    from the start to the true goal, revisits allowed, that reaches the true goal only at its end (where
    an episode ends) and costs at most ``max_budget × C*``.  These are all the routes the game allows
    within the budget, so the optimum is the true one and ``library − exact >= 0`` is the library's
    exact distance from it.  ``"simple"``: simple paths only (no cell twice), far fewer; its optimum
    bounds only the simple-path optimum (a route library route with a revisit may beat it).

    Methods
    -------
    ``"enumeration"``: every route is listed (depth first, pruned by the true goal's cost-to-go) and
    scored with the observer; for small maps (the count grows exponentially with the budget's slack) and
    any static observer.  ``"programme"``: for every walk at once, a dynamic programme over (moves, cell,
    diagonal moves), valid for an observer whose belief depends on the last cell only
    (:func:`depends_on_last_cell`: AM, DEAM, ms-minimal); polynomial (cells × moves³), so it reaches the
    benchmark's maps; the best walk found for each number of moves and of diagonal moves is scored again
    with the observer itself (the numbers reported are the observer's).  ``"auto"``: the programme where
    it is valid (walks, such an observer), else the enumeration.

    Parameters
    ----------
    problem : Problem
        A grid problem.
    observer
        Static: ``posterior(trajectory) -> (T + 1, G)`` (``posteriors(list)`` is used when it has one).
    max_budget : float
        The largest cost ratio searched (>= 1).
    prefix_range : (float, float)
    route_set : {"walks", "simple"}
    max_routes : int
        Enumeration: refuse (before scoring any) when more routes than this lie within the budget.
    method : {"auto", "enumeration", "programme"}

    Returns
    -------
    ExactSearch

    Raises
    ------
    DPPError
        A bad budget, route set or method, the programme asked for where it is not valid, or more than
        ``max_routes`` routes to enumerate (the message says what to shrink).
    """
    check_exact_domain(problem)
    (max_budget,) = check_budgets([max_budget])
    if route_set not in EXACT_ROUTE_SETS:
        raise DPPError(f"route_set must be one of {', '.join(EXACT_ROUTE_SETS)}, got {route_set!r}")
    if int(max_routes) != max_routes or max_routes < 1:
        raise DPPError(f"max_routes must be a positive integer, got {max_routes!r}")
    if method not in ("auto", "enumeration", "programme"):
        raise DPPError(f"method must be auto, enumeration or programme, got {method!r}")
    valid = route_set == "walks" and depends_on_last_cell(observer)
    if method == "programme" and not valid:
        raise DPPError("the dynamic programme searches walks against an observer whose belief depends on the last "
                       "cell only (am, deam, ms-minimal); use the enumeration (small maps)")
    programme = valid and method != "enumeration"
    f = problem_fields(problem)
    opt = f.optimal_cost(problem.start, problem.true_goal)
    max_cost = max_budget * opt * (1 + _REL_TOL) + _ABS_TOL
    if programme:
        found = _walk_programme(problem, observer, max_cost, tuple(prefix_range))
    else:
        found = [(flat, c, 1.0) for flat, c in _enumerate_routes(problem, max_cost, route_set == "simple",
                                                                 int(max_routes))]
    grid = problem.grid
    routes = [Trajectory.from_flat(grid, np.asarray(flat, dtype=np.int64)) for flat, _, _ in found]
    batched = getattr(observer, "posteriors", None)
    posts = batched(routes) if callable(batched) else [observer.posterior(r) for r in routes]
    p_true = np.array([expected_p_true(observer, problem, r, prefix_range, post) for r, post in zip(routes, posts)])
    ratios = np.array([c for _, c, _ in found]) / opt
    return ExactSearch(route_set, max_budget, [r.cells for r in routes], ratios, p_true,
                       np.array([n for _, _, n in found]), "dynamic programme" if programme else "enumeration")
