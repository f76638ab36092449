"""Masters & Sardina's deceptive strategies and cost differences on a weighted graph (:class:`dpp.graphs.GraphProblem`).

Their definitions (:mod:`planners.masters_sardina` for the grid) are about optimal costs and paths, so they
carry over with ``optc(a, b)`` the exact shortest-path cost on the directed graph (the CSR Numba Dijkstra,
:func:`planners.graph.graph_fields`) and every optimal leg the field's greedy walk (ties to the lowest
out-edge slot, i.e. the lowest head index: :func:`planners.graph.graph_optimal_walk`):

* ``g*``: the fake goal with the smallest ``optc(g, rg)`` (first in goal order on ties; a fake goal that
  cannot reach the real goal on a one-way network never qualifies);
* rmp ``= (optc(g*, rg) + optc(s, rg) − optc(s, g*)) / 2``;
* ``costdif(g, n) = optc(n, g) − optc(s, g)`` rounded to 3 decimals (halves away from zero); a node is
  *truthful* iff it is not a fake goal and ``costdif(g, n) > costdif(rg, n)`` for every fake ``g``; the real
  goal is truthful.  A node that reaches the real goal but not some fake goal has ``costdif = inf`` for that
  goal, which counts as greater: from there only the real goal is left.  A node that cannot reach the real
  goal is never truthful;
* target ``t`` (the last deceptive point): walk the optimal path ``g* → rg`` adding edge weights while the
  cost walked is below ``optc(g*, rg) − rmp``, then step back along it while the node reached is truthful.

The strategies:

* **ds1** ``s → g* → rg`` and **ds2** ``s → t → rg``: two optimal legs (graph-native: node costs only);
* **ds4** ``s → t`` never entering a truthful node, then ``t → rg``: on the grid an A* with a consistent
  heuristic that never pushes a truthful cell, which returns an optimal path of the map without the
  truthful cells; here exactly that, an optimal path of the graph without the truthful nodes (Dijkstra on
  the pruned graph; graph-native).  :class:`~dpp.errors.PlanningError` when every route to ``t`` crosses one;
* **ds3** A* ``s → t`` whose heuristic is inflated ×1.5 where the real goal is nearer (straight-line) than
  ``g*``, then ``t → rg``: ds3 is defined by a search's behaviour under a distance heuristic, so it needs
  **node coordinates**.  The grid's octile distance is the tightest consistent heuristic of its moves;
  on a graph the tightest consistent straight-line heuristic is ``κ · ‖xy(n) − xy(t)‖`` with
  ``κ = min over edges of weight / straight-line length`` (then ``h(u) ≤ w(u, v) + h(v)`` on every edge,
  whatever the coordinates' unit), and "nearer" compares straight-line distances to ``rg`` and ``g*`` as the
  grid compares octile distances.  The A* follows the reference's rules (:mod:`planners.astar`): a heap of
  ``(f, g, node, parent)``, duplicates pushed, a node closed at its first pop, closed nodes never pushed,
  the search ends at the target's first pop.  A graph without coordinates refuses ds3 with a
  :class:`~dpp.errors.PlanningError` naming the reason.

The ``complex`` (Ramírez–Geffner) cost difference carries over as the grid defines it
(:mod:`observers.masters_sardina`): ``optc(s0, ¬O, g)`` is the cheapest ``s0 → g`` walk that never enters
the last observed node ``n``, one Dijkstra from ``s0`` on the graph with ``n`` removed per distinct
observed node (``inf`` when ``n`` is ``g``, the start again, or a cut node between ``s0`` and ``g``).
"""

from __future__ import annotations

from dataclasses import dataclass
from heapq import heappop, heappush

import numpy as np

from dpp.errors import InvalidProblemError, InvalidTrajectoryError, PlanningError
from dpp.graphs import GraphProblem, GraphTrajectory, RoadGraph

from .. import kernels as K
from .fields import graph_fields
from .walks import graph_optimal_walk

__all__ = ["GRAPH_STRATEGIES", "DS3_FACTOR", "GraphDeceptionPlan", "graph_costdif", "graph_truthful_mask",
           "graph_nearest_fake_goal", "graph_rmp", "graph_find_target", "graph_deception_plan", "graph_ds_path",
           "graph_truthful_fraction", "graph_cost_differences", "graph_costs_avoiding", "heuristic_scale",
           "graph_astar"]

#: The strategies that carry over to graphs (ds3 only on a graph with node coordinates).
GRAPH_STRATEGIES = (1, 2, 3, 4)
#: ds3's inflation of the heuristic where the real goal is nearer than g* (as on the grid).
DS3_FACTOR = 1.5


def _round3(x) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        return np.sign(a) * np.floor(np.abs(a) * 1000.0 + 0.5) / 1000.0


def graph_costdif(problem: GraphProblem) -> np.ndarray:
    """Rounded ``costdif(g, n) = optc(n, g) − optc(s, g)`` for every goal and node: float64 (G, N), ``inf``
    where ``n`` cannot reach ``g``."""
    d = graph_fields(problem).dist
    with np.errstate(invalid="ignore"):
        return _round3(d - d[:, problem.start : problem.start + 1])


def graph_truthful_mask(problem: GraphProblem) -> np.ndarray:
    """Masters & Sardina's truthful nodes, bool (N,) (see the module docstring).

    Examples
    --------
    >>> from dpp.graphs import GraphProblem, RoadGraph
    >>> g = RoadGraph.from_edges(5, [(i, i + 1, 1.0) for i in range(4)], directed=False)
    >>> graph_truthful_mask(GraphProblem(g, 2, (0, 4))).astype(int).tolist()
    [1, 1, 0, 0, 0]
    """
    cd = graph_costdif(problem)
    rg = problem.true_goal
    fakes = [i for i in range(problem.n_goals) if i != rg]
    with np.errstate(invalid="ignore"):
        mask = np.all(cd[fakes] > cd[rg][None], axis=0) & np.isfinite(cd[rg])
    mask[[problem.goals[i] for i in fakes]] = False
    mask[problem.goals[rg]] = True
    return mask


def graph_nearest_fake_goal(problem: GraphProblem) -> int:
    """Index of ``g*``: the fake goal with the smallest ``optc(g, rg)``, the first in goal order on ties.

    Raises
    ------
    InvalidProblemError
        No fake goal reaches the real goal (a one-way network).
    """
    d = graph_fields(problem).dist[problem.true_goal]
    best, arg = np.inf, -1
    for i, node in enumerate(problem.goals):
        if i != problem.true_goal and d[node] < best:
            best, arg = float(d[node]), i
    if arg < 0:
        raise InvalidProblemError(f"{problem!r}: no fake goal can reach the real goal on graph {problem.graph.name!r} "
                                  f"(one-way edges); ds1-ds4 need one that does")
    return arg


def graph_rmp(problem: GraphProblem, fake_goal: int | None = None) -> float:
    """rmp ``= (optc(g*, rg) + optc(s, rg) − optc(s, g*)) / 2`` (cost units)."""
    gi = graph_nearest_fake_goal(problem) if fake_goal is None else int(fake_goal)
    d, rg, s = graph_fields(problem).dist, problem.true_goal, problem.start
    return float((d[rg, problem.goals[gi]] + d[rg, s] - d[gi, s]) / 2)


def graph_find_target(problem: GraphProblem, rmp: float, fake_goal: int, truthful: np.ndarray | None = None) -> int:
    """The last deceptive point ``t`` (a node index) on the optimal walk ``g* → rg`` (see the module docstring).

    With ``rmp <= 0`` the walk runs to the real goal before stepping back, as on the grid.
    """
    if truthful is None:
        truthful = graph_truthful_mask(problem)
    path = graph_optimal_walk(problem, problem.true_goal, problem.goals[fake_goal])
    steps = problem.graph.edge_weights(path[:-1], path[1:])
    target_cost = graph_fields(problem).dist[problem.true_goal, path[0]] - rmp
    walked, nxt = 0.0, 1
    while walked < target_cost and nxt < len(path):
        walked = walked + steps[nxt - 1]
        nxt += 1
    while truthful[path[nxt - 1]]:  # g* is a fake goal, never truthful: the loop stops there at the latest
        nxt -= 1
    return int(path[nxt - 1])


@dataclass(frozen=True)
class GraphDeceptionPlan:
    """What every strategy shares on a graph problem.

    Attributes
    ----------
    fake_goal : int
        Index of ``g*`` in ``problem.goals``.
    rmp : float
        Radius of maximum probability (cost units).
    target : int
        The last deceptive point ``t`` (a node index).
    truthful : ndarray of bool, shape (N,)
    """

    fake_goal: int
    rmp: float
    target: int
    truthful: np.ndarray


def graph_deception_plan(problem: GraphProblem) -> GraphDeceptionPlan:
    """``g*``, rmp, the truthful nodes and the target ``t`` of a graph problem."""
    gi = graph_nearest_fake_goal(problem)
    r = graph_rmp(problem, gi)
    truthful = graph_truthful_mask(problem)
    return GraphDeceptionPlan(gi, r, graph_find_target(problem, r, gi, truthful), truthful)


def _pruned_reverse(graph: RoadGraph, removed: np.ndarray | None):
    """The reversed CSR arrays without the edges that touch a removed node."""
    indptr, heads, weights = graph.reverse
    if removed is None or not removed.any():
        return indptr, heads, weights
    tails = np.repeat(np.arange(graph.n_nodes), np.diff(indptr))
    keep = ~removed[tails] & ~removed[heads]
    counts = np.bincount(tails[keep], minlength=graph.n_nodes)
    return np.concatenate([[0], np.cumsum(counts)]).astype(np.int64), heads[keep], weights[keep]


def _walk_to(problem: GraphProblem, a: int, b: int, removed: np.ndarray | None = None) -> np.ndarray:
    """Node indices of an optimal walk ``a → b`` (ties to the lowest out-edge slot) avoiding the removed nodes;
    empty when there is none."""
    g = problem.graph
    ip, hd, w = _pruned_reverse(g, removed)
    dist = K.csr_dijkstra(ip, hd, w, np.array([b], dtype=np.int64), np.empty((1, g.n_nodes)))[0]
    nbr, cost = g.padded
    return K.greedy_path(dist, nbr, cost, int(a), int(b), g.n_nodes)


def heuristic_scale(graph: RoadGraph) -> float:
    """``κ = min over edges of weight / straight-line length`` (edges of zero length left out; 0 when every edge
    has zero length): ``κ · ‖xy(u) − xy(v)‖`` is then a consistent heuristic of the graph's costs.

    Raises
    ------
    PlanningError
        The graph has no node coordinates.
    """
    if graph.coords is None:
        raise PlanningError(f"graph {graph.name!r} has no node coordinates, and a straight-line heuristic needs them")
    tails = np.repeat(np.arange(graph.n_nodes), graph.out_degree)
    length = np.hypot(*(graph.coords[graph.heads] - graph.coords[tails]).T)
    ok = length > 0
    return float((graph.weights[ok] / length[ok]).min()) if ok.any() else 0.0


def graph_astar(graph: RoadGraph, start: int, target: int, h: np.ndarray) -> tuple[np.ndarray, float]:
    """A* ``start → target`` with the heuristic ``h`` (float64 (N,)), by the reference's rules (module docstring).

    Returns
    -------
    (ndarray of int64, float)
        The node indices (both ends included) and the accumulated ``g`` of the target.

    Raises
    ------
    PlanningError
        The target is unreachable.
    """
    hl = np.asarray(h, dtype=np.float64).tolist()
    indptr, heads, weights = graph.indptr.tolist(), graph.heads.tolist(), graph.weights.tolist()
    closed: dict[int, int] = {}
    heap: list = [(hl[start], 0.0, int(start), -1)]
    while heap:
        _f, g, i, parent = heappop(heap)
        if i in closed:
            continue
        closed[i] = parent
        if i == target:
            path = [i]
            while closed[path[-1]] >= 0:
                path.append(closed[path[-1]])
            return np.array(path[::-1], dtype=np.int64), g
        for e in range(indptr[i], indptr[i + 1]):
            j = heads[e]
            if j in closed:
                continue
            ng = g + weights[e]
            heappush(heap, (ng + hl[j], ng, j, i))
    raise PlanningError(f"A*: no walk from node {graph.plain_id(start)!r} to node {graph.plain_id(target)!r} "
                        f"on graph {graph.name!r}")


def _ds3_heuristic(problem: GraphProblem, target: int, fake_node: int) -> np.ndarray:
    g = problem.graph
    xy = g.coords
    kappa = heuristic_scale(g)
    h = kappa * np.hypot(*(xy - xy[target]).T)
    nearer_real = np.hypot(*(xy - xy[problem.goals[problem.true_goal]]).T) < np.hypot(*(xy - xy[fake_node]).T)
    return np.where(nearer_real, h * DS3_FACTOR, h)


def graph_ds_path(problem: GraphProblem, strategy: int, plan: GraphDeceptionPlan | None = None) -> GraphTrajectory:
    """:func:`planners.ds_path` on a graph problem (the graph domain's :meth:`~dpp.domain.Domain.ds_path`).

    Returns
    -------
    GraphTrajectory
        Start and real goal included.  ``info``: ``strategy`` ("ds1" …), ``rmp``, ``fake_goal`` (index of
        ``g*``), ``fake_goal_node`` (its own id), ``target`` (``t``, a node index), ``waypoint`` (the node
        joining the two legs, an index) and ``cost`` (the sum of the legs' edge weights).

    Raises
    ------
    InvalidProblemError
        ``strategy`` not in 1–4, ``plan`` not a :class:`GraphDeceptionPlan`, no fake goal reaches the real goal.
    PlanningError
        ds3 on a graph without node coordinates; ds4 when every route to ``t`` crosses a truthful node.

    Examples
    --------
    >>> from dpp.graphs import GraphProblem, RoadGraph
    >>> g = RoadGraph.from_edges(5, [(i, i + 1, 1.0) for i in range(4)], directed=False)
    >>> graph_ds_path(GraphProblem(g, 2, (0, 4)), 1).to_list()
    [2, 3, 4, 3, 2, 1, 0]
    """
    if strategy not in GRAPH_STRATEGIES:
        raise InvalidProblemError(f"Masters & Sardina strategy must be 1, 2, 3 or 4, got {strategy!r}")
    if plan is None:
        plan = graph_deception_plan(problem)
    elif not isinstance(plan, GraphDeceptionPlan):
        raise InvalidProblemError(f"a graph problem's ds_path needs a GraphDeceptionPlan (graph_deception_plan), got "
                                  f"{type(plan).__name__}")
    graph, s = problem.graph, problem.start
    gs = problem.goals[plan.fake_goal]
    t = plan.target
    if strategy == 3 and graph.coords is None:
        raise PlanningError(f"Masters & Sardina ds3 on {problem!r}: ds3 inflates a straight-line A* heuristic where the "
                            f"real goal is nearer, and graph {graph.name!r} has no node coordinates; use ds1, ds2 or ds4 "
                            f"(or give the nodes a 'pos')")
    if strategy == 1:
        way, leg1 = gs, graph_optimal_walk(problem, plan.fake_goal, s)
    elif strategy == 2:
        way, leg1 = t, _walk_to(problem, s, t)
    elif strategy == 3:
        way, leg1 = t, graph_astar(graph, s, t, _ds3_heuristic(problem, t, gs))[0]
    else:
        # neither the start (costdif 0 for every goal) nor t (the step back stops at a non-truthful node) is truthful
        way, leg1 = t, _walk_to(problem, s, t, plan.truthful)
        if leg1.size == 0:
            raise PlanningError(f"ds4 on {problem!r}: every route from the start to the target node "
                                f"{graph.plain_id(t)!r} crosses a truthful node; use ds2 or ds3 for this problem")
    leg2 = graph_optimal_walk(problem, problem.true_goal, way)
    nodes = np.concatenate([leg1, leg2[1:]])
    walk = problem.walk(nodes)
    info = {
        "strategy": f"ds{strategy}",
        "rmp": float(plan.rmp),
        "fake_goal": int(plan.fake_goal),
        "fake_goal_node": graph.plain_id(gs),
        "target": int(t),
        "waypoint": int(way),
        "cost": walk.cost(),
        "truncated": False,
    }
    return problem.walk(nodes, info)


def graph_truthful_fraction(problem: GraphProblem, trajectory: GraphTrajectory, truthful: np.ndarray | None = None) -> float:
    """Fraction of a walk's steps that enter a truthful node (:func:`planners.truthful_fraction` on a graph).

    Raises
    ------
    InvalidTrajectoryError
        The walk has no step or names a node outside the graph.
    """
    if len(trajectory) == 0:
        raise InvalidTrajectoryError("truthful_fraction needs a walk with at least one step")
    v = trajectory.vertices[1:]
    if v.min() < 0 or v.max() >= problem.graph.n_nodes:
        raise InvalidTrajectoryError(f"the walk names a node index outside 0..{problem.graph.n_nodes - 1}")
    mask = graph_truthful_mask(problem) if truthful is None else truthful
    return float(mask[v].mean())


def graph_costs_avoiding(problem: GraphProblem, nodes) -> np.ndarray:
    """Cheapest cost ``s0 → goal`` on the graph without node ``n``, for each ``n`` of ``nodes``: float64 (K, G)
    (``inf`` for the start itself, for a goal's own node and where ``n`` cuts ``s0`` off ``g``)."""
    g = problem.graph
    nodes = np.asarray(nodes, dtype=np.int64).reshape(-1)
    goals = np.asarray(problem.goals, dtype=np.int64)
    s0 = np.array([problem.start], dtype=np.int64)
    tails = np.repeat(np.arange(g.n_nodes), g.out_degree)
    out = np.empty((nodes.size, problem.n_goals))
    dist = np.empty((1, g.n_nodes))
    cache: dict[int, np.ndarray] = {}
    for k, n in enumerate(nodes.tolist()):
        if n not in cache:
            if n == problem.start:
                cache[n] = np.full(problem.n_goals, np.inf)
            else:
                keep = (tails != n) & (g.heads != n)
                counts = np.bincount(tails[keep], minlength=g.n_nodes)
                ip = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
                K.csr_dijkstra(ip, g.heads[keep], g.weights[keep], s0, dist)
                cache[n] = dist[0, goals].copy()
        out[k] = cache[n]
    return out


def graph_cost_differences(problem: GraphProblem, trajectory: GraphTrajectory | None, form: str) -> np.ndarray:
    """Masters & Sardina's cost difference Δ_g after every prefix of a graph walk, float64 (T + 1, G), unrounded
    (the graph domain's :meth:`~dpp.domain.Domain.cost_differences`; the forms of :mod:`observers.masters_sardina`,
    every one carries over).  ``trajectory=None`` checks nothing.

    Raises
    ------
    InvalidProblemError
        An unknown form.
    InvalidTrajectoryError
        A step that follows no edge, or a walk that does not start at the problem's start.
    """
    if form not in ("simple", "minimal", "complex"):
        raise InvalidProblemError(f"the cost difference form must be 'simple', 'minimal' or 'complex', got {form!r}")
    if trajectory is None:
        return np.zeros((0, problem.n_goals))
    t = trajectory.on(problem.graph)
    t.validate()
    if t.start != problem.start:
        raise InvalidTrajectoryError(f"the walk starts at node {problem.graph.plain_id(t.start)!r} but the problem's start "
                                     f"is node {problem.graph.plain_id(problem.start)!r}; observe walks of this problem only")
    d = graph_fields(problem).dist
    v = t.vertices
    d_here = d[:, v].T  # (T + 1, G): optc(n_i, g)
    d_start = d[:, v[0]][None, :]
    walked = t.arc_length()
    with np.errstate(invalid="ignore"):
        through = walked[:, None] + d_here  # optc(s0, O, g): the observed walk, then the cheapest rest
        if form == "minimal":
            return d_here - d_start
        if form == "simple":
            return through - d_start
        avoiding = np.zeros_like(through)
        avoiding[0] = through[0]
        if v.size > 1:
            avoiding[1:] = graph_costs_avoiding(problem, v[1:])
        delta = through - avoiding
        delta[0] = 0.0
        return np.where(np.isinf(through), np.inf, delta)  # inf - inf: g unreachable from n
