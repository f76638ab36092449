"""Deceptive strategies ds1–ds4 of Masters & Sardina (IJCAI 2017), exactly as the reference code.

Definitions (Masters & Sardina, "Deceptive Path-Planning", IJCAI 2017, and their published code), with ``s`` the
start, ``rg`` the real goal and every ``optc`` the cost of the reference A* (:mod:`planners.astar`):

* ``g*``: the fake goal nearest the real goal (smallest ``optc(g, rg)``, first in goal order on ties).
* rmp (radius of maximum probability) ``= (optc(g*, rg) + optc(s, rg) - optc(s, g*)) / 2``.
* ``costdif(g, n) = optc(n, g) - optc(s, g)``, rounded to 3 decimals (halves away from zero).  A cell
  ``n`` is *truthful* iff it is not a fake goal and ``costdif(g, n) > costdif(rg, n)`` for every fake
  ``g``; the real goal itself counts as truthful.
* Target ``t`` (the last deceptive point, ``find_target``): walk the A* path ``g* -> rg``, adding step
  costs, while the cost walked is below ``optc(g*, rg) - rmp``; then step back along the path while the
  cell reached is truthful.
* ds1 ``s -> g* -> rg``; ds2 ``s -> t -> rg``; ds3 A* ``s -> t`` whose octile heuristic is multiplied
  by 1.5 where ``octile(n, rg) < octile(n, g*)``, then ``t -> rg``; ds4 A* ``s -> t`` that never pushes
  a truthful cell (nor a closed or already pruned one), then ``t -> rg``.  All other legs are plain
  reference A*.

The truthful test uses the exact Dijkstra fields of :func:`planners.fields.problem_fields` for every
cell at once; after the 3-decimal rounding they equal the A* costs of the reference code (costs are
sums of 1 and ``diagonal_cost``, so float noise is ~1e-12, far from a rounding half).  The legs
themselves always come from the reference A*, so the cells match the original cell for cell.

On a road graph (:class:`dpp.graphs.GraphProblem`) the same definitions hold with exact shortest-path
costs on the directed graph: ds1, ds2 and ds4 are graph-native, ds3 needs node coordinates, and
:func:`ds_path`, :func:`deception_plan`, :func:`truthful_mask` and :func:`truthful_fraction` ask the
problem's domain (:meth:`dpp.domain.Domain.ds_path` and its namesakes), which hands a graph problem to
:mod:`planners.graph.masters_sardina` (it says how each carries over); the ``grid_`` functions are the
grid domain's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dpp.domain import domain_of
from dpp.errors import InvalidProblemError, InvalidTrajectoryError, PlanningError
from dpp.moves import move_costs
from dpp.problem import Problem
from dpp.trajectory import Trajectory

from . import kernels as K
from .astar import astar_path, octile_field
from .fields import problem_fields

__all__ = [
    "round_half_away",
    "costdif_fields",
    "truthful_mask",
    "nearest_fake_goal",
    "radius_of_maximum_probability",
    "find_target",
    "DeceptionPlan",
    "deception_plan",
    "ds_path",
    "grid_ds_path",
    "grid_deception_plan",
    "grid_truthful_mask",
    "grid_truthful_fraction",
    "grid_cost_differences",
    "truthful_fraction",
    "MastersSardinaPlanner",
]

Cell = tuple[int, int]
STRATEGIES = (1, 2, 3, 4)
#: Factor of ds3's heuristic in the region nearer (octile) the real goal than g*.
DS3_FACTOR = 1.5


def round_half_away(x, decimals: int = 3) -> np.ndarray:
    """Round to ``decimals`` decimals with halves away from zero (Python 2 ``round``), elementwise.

    Examples
    --------
    >>> round_half_away([0.0005, -0.0005, 1.2344], 3).tolist()
    [0.001, -0.001, 1.234]
    """
    a = np.asarray(x, dtype=np.float64)
    scale = 10.0**decimals
    with np.errstate(invalid="ignore"):
        return np.sign(a) * np.floor(np.abs(a) * scale + 0.5) / scale


def costdif_fields(problem: Problem) -> np.ndarray:
    """Rounded ``costdif(g, n) = optc(n, g) - optc(s, g)`` for every goal and cell.

    Returns
    -------
    ndarray of float64, shape (G, height, width)
        Goals in ``problem.goals`` order; ``inf`` in blocked or unreachable cells.
    """
    f = problem_fields(problem)
    s = problem.grid.index(problem.start)
    d = f.dist  # (G, N) cost n -> g
    cd = round_half_away(d - d[:, s : s + 1], 3)
    return cd.reshape(problem.n_goals, *problem.grid.shape)


def truthful_mask(problem: Problem) -> np.ndarray:
    """Masters & Sardina's truthful cells, boolean array ``[y, x]``.

    A cell is truthful iff it is not a fake goal and every fake goal's rounded ``costdif`` is strictly
    greater than the real goal's; the real goal is truthful.  Blocked and unreachable cells are not.

    On a graph problem: bool (N,), one per node (:func:`planners.graph.graph_truthful_mask`).

    Examples
    --------
    >>> from dpp import GridMap, Problem
    >>> p = Problem(GridMap.from_string("....."), (2, 0), [(0, 0), (4, 0)], 0, 1.414)
    >>> truthful_mask(p).astype(int).tolist()
    [[1, 1, 0, 0, 0]]
    """
    return domain_of(problem).truthful_mask(problem)


def grid_truthful_mask(problem: Problem) -> np.ndarray:
    """:func:`truthful_mask` on a grid problem (the grid domain's :meth:`~dpp.domain.Domain.truthful_mask`)."""
    cd = costdif_fields(problem)
    rg = problem.true_goal
    fakes = [i for i in range(problem.n_goals) if i != rg]
    mask = np.all(cd[fakes] > cd[rg][None], axis=0)
    for i in fakes:
        x, y = problem.goals[i]
        mask[y, x] = False
    x, y = problem.real_goal
    mask[y, x] = True
    return mask


def _cost(problem: Problem, a: Cell, b: Cell) -> float:
    return astar_path(problem.grid, a, b, problem.diagonal_cost)[1]


def nearest_fake_goal(problem: Problem) -> int:
    """Index (into ``problem.goals``) of ``g*``, the fake goal with the smallest A* ``optc(g, rg)``.

    Ties go to the first in goal order.
    """
    best, arg = float("inf"), -1
    for i, g in enumerate(problem.goals):
        if i == problem.true_goal:
            continue
        c = _cost(problem, g, problem.real_goal)
        if c < best:
            best, arg = c, i
    if arg < 0:
        raise InvalidProblemError(f"{problem!r}: no fake goal reaches the real goal; ds1-ds4 need one")
    return arg


def radius_of_maximum_probability(problem: Problem, fake_goal: int | None = None) -> float:
    """rmp ``= (optc(g*, rg) + optc(s, rg) - optc(s, g*)) / 2`` with reference A* costs.

    Parameters
    ----------
    problem : Problem
    fake_goal : int, optional
        Index of ``g*`` in ``problem.goals`` (default :func:`nearest_fake_goal`).
    """
    gi = nearest_fake_goal(problem) if fake_goal is None else int(fake_goal)
    gs, rg, s = problem.goals[gi], problem.real_goal, problem.start
    return (_cost(problem, gs, rg) + _cost(problem, s, rg) - _cost(problem, s, gs)) / 2


def find_target(problem: Problem, rmp: float, fake_goal: int, truthful: np.ndarray | None = None) -> Cell:
    """The last deceptive point ``t`` on the A* path ``g* -> rg`` (the reference ``findTarget``).

    Walk the path from ``g*``, adding step costs, while the cost walked is below
    ``optc(g*, rg) - rmp``; then step back while the cell reached is truthful.  With ``rmp <= 0`` (no
    step from the start can deceive) the walk stops at the real goal before stepping back, where the
    reference code would index past the path.

    Parameters
    ----------
    problem : Problem
    rmp : float
    fake_goal : int
        Index of ``g*`` in ``problem.goals``.
    truthful : ndarray of bool, shape (height, width), optional
        :func:`truthful_mask` (computed when omitted).
    """
    if truthful is None:
        truthful = grid_truthful_mask(problem)
    gs = problem.goals[fake_goal]
    path, cost = astar_path(problem.grid, gs, problem.real_goal, problem.diagonal_cost)
    target_cost = cost - rmp
    diag = problem.diagonal_cost
    walked, nxt = 0.0, 1
    while walked < target_cost and nxt < len(path):
        (x0, y0), (x1, y1) = path[nxt - 1], path[nxt]
        walked = walked + (diag if (x0 != x1 and y0 != y1) else 1.0)
        nxt += 1
    while truthful[path[nxt - 1][1], path[nxt - 1][0]]:
        nxt -= 1
    return path[nxt - 1]


@dataclass(frozen=True)
class DeceptionPlan:
    """The quantities every Masters & Sardina strategy shares.

    Attributes
    ----------
    fake_goal : int
        Index of ``g*`` in ``problem.goals``.
    rmp : float
        Radius of maximum probability.
    target : (x, y)
        The last deceptive point ``t``.
    truthful : ndarray of bool, shape (height, width)
    """

    fake_goal: int
    rmp: float
    target: Cell
    truthful: np.ndarray


def deception_plan(problem: Problem) -> DeceptionPlan:
    """Compute ``g*``, rmp, the truthful cells and the target ``t`` of a problem (of a graph problem: a
    :class:`planners.graph.GraphDeceptionPlan`, whose target is a node index)."""
    return domain_of(problem).deception_plan(problem)


def grid_deception_plan(problem: Problem) -> DeceptionPlan:
    """:func:`deception_plan` on a grid problem (the grid domain's :meth:`~dpp.domain.Domain.deception_plan`)."""
    gi = nearest_fake_goal(problem)
    r = radius_of_maximum_probability(problem, gi)
    truthful = grid_truthful_mask(problem)
    return DeceptionPlan(gi, r, find_target(problem, r, gi, truthful), truthful)


def _ds3_heuristic(problem: Problem, target: Cell, fake_goal: Cell) -> np.ndarray:
    grid, c = problem.grid, problem.diagonal_cost
    h = octile_field(grid, target, c)
    nearer_real = octile_field(grid, problem.real_goal, c) < octile_field(grid, fake_goal, c)
    return np.where(nearer_real, h * DS3_FACTOR, h)


def ds_path(problem: Problem, strategy: int, plan: DeceptionPlan | None = None) -> Trajectory:
    """A Masters & Sardina deceptive path (strategy 1–4) from the start to the real goal.

    Parameters
    ----------
    problem : Problem
    strategy : {1, 2, 3, 4}
    plan : DeceptionPlan, optional
        Reuse a :func:`deception_plan` of the same problem (computed when omitted).

    Returns
    -------
    Trajectory
        Start and real goal included.  ``info``: ``strategy`` ("ds1" …), ``rmp``, ``fake_goal`` (index
        of ``g*``), ``fake_goal_cell``, ``target`` (``t``, or ``g*`` for ds1's waypoint), ``waypoint``
        (the cell joining the two legs) and ``cost`` (sum of the A* leg costs).

    Raises
    ------
    InvalidProblemError
        ``strategy`` not in 1–4.
    PlanningError
        ds4 finds no path to ``t`` avoiding every truthful cell (never on the benchmark problems); a strategy
        that does not carry over to the problem's domain (ds3 and ds4 in the plane, ds3 on a graph without
        node coordinates).

    Examples
    --------
    >>> from dpp import GridMap, Problem
    >>> p = Problem(GridMap.from_string("....."), (2, 0), [(0, 0), (4, 0)], 0, 1.414)
    >>> ds_path(p, 1).to_list()
    [[2, 0], [3, 0], [4, 0], [3, 0], [2, 0], [1, 0], [0, 0]]
    """
    if strategy not in STRATEGIES:
        raise InvalidProblemError(f"Masters & Sardina strategy must be 1, 2, 3 or 4, got {strategy!r}")
    return domain_of(problem).ds_path(problem, strategy, plan)


def grid_ds_path(problem: Problem, strategy: int, plan: DeceptionPlan | None = None) -> Trajectory:
    """:func:`ds_path` on a grid problem (the grid domain's :meth:`~dpp.domain.Domain.ds_path`)."""
    plan = grid_deception_plan(problem) if plan is None else plan
    grid, c, s, rg = problem.grid, problem.diagonal_cost, problem.start, problem.real_goal
    gs = problem.goals[plan.fake_goal]
    t = plan.target
    if strategy == 1:
        way = gs
        leg1 = astar_path(grid, s, gs, c)
    elif strategy == 2:
        way = t
        leg1 = astar_path(grid, s, t, c)
    elif strategy == 3:
        way = t
        leg1 = astar_path(grid, s, t, c, heuristic=_ds3_heuristic(problem, t, gs))
    else:
        way = t
        try:
            leg1 = astar_path(grid, s, t, c, avoid=plan.truthful)
        except PlanningError:
            raise PlanningError(
                f"ds4 on {problem!r}: every route from the start to the target {t} crosses a truthful "
                f"cell; use ds2 or ds3 for this problem"
            ) from None
    leg2 = astar_path(grid, way, rg, c)
    cells = leg1[0] + leg2[0][1:]
    info = {
        "strategy": f"ds{strategy}",
        "rmp": plan.rmp,
        "fake_goal": plan.fake_goal,
        "fake_goal_cell": gs,
        "target": t,
        "waypoint": way,
        "cost": leg1[1] + leg2[1],
    }
    return Trajectory.from_cells(cells, info)


def truthful_fraction(problem: Problem, trajectory: Trajectory, truthful: np.ndarray | None = None) -> float:
    """Fraction of a path's steps that are truthful (Masters & Sardina's metric).

    Step ``k`` (``k = 1 … T``) is truthful when the cell it moves into, ``cells[k]``, is truthful
    (:func:`truthful_mask`); the final step into the real goal therefore always counts as truthful.
    The deceptive fraction is ``1 - truthful_fraction``.

    Raises
    ------
    InvalidTrajectoryError
        The trajectory has no step or leaves the map.
    """
    return domain_of(problem).truthful_fraction(problem, trajectory, truthful)


def grid_truthful_fraction(problem: Problem, trajectory: Trajectory, truthful: np.ndarray | None = None) -> float:
    """:func:`truthful_fraction` on a grid problem (the grid domain's :meth:`~dpp.domain.Domain.truthful_fraction`)."""
    if len(trajectory) == 0:
        raise InvalidTrajectoryError("truthful_fraction needs a trajectory with at least one step")
    grid = problem.grid
    cells = trajectory.cells[1:]
    if (cells[:, 0] < 0).any() or (cells[:, 0] >= grid.width).any() or (cells[:, 1] < 0).any() or (cells[:, 1] >= grid.height).any():
        raise InvalidTrajectoryError(f"trajectory leaves the {grid.width} x {grid.height} map {grid.name!r}")
    mask = grid_truthful_mask(problem) if truthful is None else truthful
    return float(mask[cells[:, 1], cells[:, 0]].mean())


class MastersSardinaPlanner:
    """ds1–ds4 as a planner object: ``plan(problem) -> Trajectory`` (deterministic).

    Parameters
    ----------
    strategy : {1, 2, 3, 4}
    """

    def __init__(self, strategy: int) -> None:
        if strategy not in STRATEGIES:
            raise InvalidProblemError(f"Masters & Sardina strategy must be 1, 2, 3 or 4, got {strategy!r}")
        self.strategy = int(strategy)
        self.name = f"ds{self.strategy}"

    def plan(self, problem: Problem, rng=None) -> Trajectory:
        """The strategy's path (``rng`` is ignored: the strategies are deterministic)."""
        return ds_path(problem, self.strategy)

    def __repr__(self) -> str:
        return f"MastersSardinaPlanner({self.strategy})"


def _costs_avoiding(problem: Problem, avoid_flat: np.ndarray) -> np.ndarray:
    """Cheapest cost ``s0 -> goal`` avoiding one cell, for each cell of ``avoid_flat``: shape (K, G)."""
    grid = problem.grid
    nbr = grid.neighbours(8, False)
    costs = move_costs(problem.diagonal_cost)
    s0 = np.array([grid.index(problem.start)], dtype=np.int64)
    goals = np.array([grid.index(g) for g in problem.goals], dtype=np.int64)
    out = np.empty((avoid_flat.size, problem.n_goals))
    dist = np.empty((1, grid.n_cells))
    cache: dict[int, np.ndarray] = {}
    for k, n in enumerate(avoid_flat.tolist()):
        if n not in cache:
            if n == s0[0]:
                cache[n] = np.full(problem.n_goals, np.inf)
            else:
                cut = nbr.copy()
                cut[n, :] = -1
                cut[cut == n] = -1
                # Dijkstra over successors from s0 = cost *from* s0 (the kernel relaxes "pred" edges).
                K.dijkstra_to_targets(cut, costs, s0, dist)
                cache[n] = dist[0, goals].copy()
        out[k] = cache[n]
    return out


def grid_cost_differences(problem: Problem, trajectory: Trajectory | None, form: str) -> np.ndarray:
    """Masters & Sardina's cost difference Δ_g after every prefix of a grid walk, (T + 1, G), unrounded
    (the grid domain's :meth:`~dpp.domain.Domain.cost_differences`; the forms are those of
    :mod:`observers.masters_sardina`).  ``trajectory=None`` checks nothing (every form carries over).

    Raises
    ------
    InvalidTrajectoryError
        The trajectory is illegal or does not start at the problem's start.
    """
    if trajectory is None:
        return np.zeros((0, problem.n_goals))
    grid = problem.grid
    trajectory.validate(grid)
    if trajectory.start != problem.start:
        raise InvalidTrajectoryError(
            f"the trajectory starts at {trajectory.start} but the problem's start is {problem.start}; "
            f"observe trajectories of this problem only"
        )
    f = problem_fields(problem)
    flat = trajectory.flat(grid)
    d_here = f.dist[:, flat].T  # (T+1, G): optc(n_i, g)
    d_start = f.dist[:, flat[0]][None, :]  # (1, G): optc(s0, g)
    walked = np.zeros(flat.size)
    np.cumsum(move_costs(problem.diagonal_cost)[trajectory.actions], out=walked[1:])
    with np.errstate(invalid="ignore"):
        through = walked[:, None] + d_here  # optc(s0, O, g)
        if form == "minimal":
            delta = d_here - d_start
        elif form == "simple":
            delta = through - d_start
        else:
            avoiding = np.zeros_like(through)
            avoiding[0] = through[0]
            if flat.size > 1:
                avoiding[1:] = _costs_avoiding(problem, flat[1:])
            delta = through - avoiding
            delta[0] = 0.0
            delta = np.where(np.isinf(through), np.inf, delta)  # inf - inf: g unreachable from n
    return delta
