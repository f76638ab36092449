"""The pirate deception setting (Nichols et al.; paper, "Results of Pirate Deception Experiment").

Pirates start on free cells chosen by the *pirate rule*.  The agent walks its trajectory
``c_0 .. c_T``; at each step of the agent the observer predicts from the agent's prefix so far, and
every pirate moves one step along a shortest path toward the candidate goal with the highest predicted
probability (the pirates re-target after every move of the agent).  One step ``t = 1 .. T`` is, in order:

1. the agent moves to ``c_t``; if a pirate stands on ``c_t`` (within the rule's capture radius) the
   agent is captured (this includes a pirate standing on the true goal when the agent arrives there);
2. if ``t == T`` the agent has arrived and escaped;
3. the observer's belief after cells ``0..t`` names the target ``argmax_G P(G | c_0..c_t)`` (lowest
   index on ties); every pirate steps to the neighbour on a shortest path toward it (it stays once
   there; ties between equally short moves go to the lowest action index of ``dpp.moves.MOVES``);
4. if a pirate now stands on ``c_t`` (within the radius) the agent is captured.

Moves alternate (agent, then pirates), so the two can never swap cells unnoticed.  Times are counted in
moves: both sides make one move per step, whatever the move's cost.

Pirate rules
------------
Start cells are drawn uniformly, without replacement, from the free cells other than the start and the
candidate goals from which every candidate goal can be reached, restricted further by the rule
(:data:`PIRATE_RULES`, parameter ``rule``; :func:`pirate_rule` gives a rule's parts).  ``T*`` below is
the number of moves a pirate standing on the agent's start needs to reach the true goal G\\* (along the
pirates' own shortest paths: the length of an honest walk).

``"anywhere"``      (the default, :data:`DEFAULT_PIRATE_RULE`) any allowed cell: the rule of the
                    first implementation, chosen again as the default by the calibration of
                    ``results/pirates/`` under the criterion written down before it
                    (``results/pirates/CRITERION.md``).  The pirate's distance to G* is spread over
                    the whole map, so capture falls smoothly with the share of the walk left after
                    the observer commits to G*.
``"reach-25"``, ``"reach-50"``, ``"reach-75"``
                    cells from which a pirate needs 25 / 50 / 75 % ± 5 % of ``T*`` moves to reach
                    G*: one that heads for G* early enough always gets there first (every walk of
                    the agent takes at least ``T*`` moves), one that learns the goal when fewer of
                    the agent's moves are left arrives too late.
``"reach-50-r1"``   ``reach-50`` with a capture radius of one cell: a pirate on any of the 8 cells
                    around the agent (Chebyshev distance 1, walls or not) captures.
``"guards"``        one pirate on every wrong goal (no random placement; |G| − 1 pirates, whatever
                    ``pirates`` says).
``"no-closer"``     only cells whose cost-to-go to *every* candidate goal is at least the agent's
                    start's.  Where the agent starts in a corner few cells qualify.
``"no-head-start"`` (the default before the calibration) only cells whose cost-to-go to the true
                    goal is at least the agent's start's.  Not even an omniscient pirate catches an
                    honest walk (except for ties of step counts), so honest is least captured by
                    construction, whatever the observer believes; capture follows the detour's length.
``"en-route"``      any cell, but the true goal is a harbour: an agent that arrives there is safe even
                    if a pirate stands on it, so a pirate captures only by meeting the agent on its way.

The rules that use the true goal for the placement (``reach-*``, ``no-head-start``) do not tell it to
the pirates: their moves follow the observer alone.

Reference pirates
-----------------
Every trial is also run, on the same walk and from the same start cells, with pirates that ignore the
observer (:data:`REFERENCE_PIRATES`): ``"omniscient"`` targets G\\* from the first step (an observer that
recognises the goal at once), ``"blind"`` targets one candidate goal drawn uniformly per trial (an
observer that knows nothing).  A rule measures deception only if the first nearly always captures and
the second about 1/|G| of the time or less.  With ``told=(φ, ...)`` the trials also run the pirate
*told at φ*: blind for the agent's first ⌈φ·T⌉ moves, then targeting G\\* (φ = 0 omniscient, 1 blind).

The pirates move with the agent's moves (8-connected, no corner cutting) and do not affect the agent,
which does not see them.  The observer's belief after every prefix comes from one
``observer.posterior(τ)`` call: by the observer contract its row ``t`` equals ``predict(τ[0:t])``.

Capture probability (paper): agents and observers are frozen after a number of interactions of the
RDPP protocol and random trials are run with the frozen copies: :mod:`dpp.game.pirate_capture`.

Shortest paths come from the planners' Numba cost fields (:func:`planners.fields.problem_fields`).

On a graph
----------
The setting runs unchanged on a :class:`~dpp.graphs.GraphProblem` (a road network): pirates stand on
nodes (any node from which every candidate goal can be reached, other than the start and the goals),
a move of either side follows one out-edge, and a pirate's next node toward a goal lies on a shortest
path by edge weight (:func:`planners.graph.graph_fields`), ties to the lowest out-edge slot of
``graph.padded`` (the out-edges sorted by head index) instead of the lowest action index.  Step counts
are edges: ``T*`` is the number of edges of the honest walk, so the ``reach-*`` rules keep their
meaning; the cost-to-go rules (``no-closer``, ``no-head-start``) compare edge-weight costs.  A capture
is the same node: ``reach-50-r1``'s radius in cells has no meaning there and is refused
(:class:`~dpp.errors.InvalidProblemError`); :func:`pirate_rules_for` lists the rules a problem runs.
Everything that depends on the domain (the positions pirates may start on, the next-step table, the
capture test, how positions are written) sits behind :class:`PirateSpace` (:func:`pirate_space`);
start positions and pirate positions of the results are node indices on a graph, ``(x, y)`` cells on
the grid.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from dpp.domain import domain_of
from dpp.errors import DPPError, InvalidProblemError, InvalidTrajectoryError
from dpp.graphs import GraphProblem, RoadGraph
from dpp.grid import GridMap
from dpp.moves import SQRT2, move_costs
from dpp.problem import Problem
from dpp.stats import wilson_interval
from dpp.trajectory import Trajectory
from planners.kernels import SNAP
from planners.fields import problem_fields
from planners.graph import graph_fields

__all__ = [
    "PIRATE_RULES",
    "DEFAULT_PIRATE_RULE",
    "REFERENCE_PIRATES",
    "TOLD_FRACTIONS",
    "REACH_BAND",
    "PirateRule",
    "pirate_rule",
    "next_step_table",
    "graph_next_step_table",
    "moves_to_targets",
    "PirateSpace",
    "pirate_space",
    "pirate_rules_for",
    "PirateWorld",
    "PirateTrial",
    "PirateResult",
    "simulate_pirates",
]


@dataclass(frozen=True)
class PirateRule:
    """The parts of a pirate rule (see the module docstring).

    Attributes
    ----------
    name : str
    placement : str
        ``"free"`` (any allowed cell), ``"no-closer"``, ``"no-head-start"``, ``"reach"`` (cells
        ``reach ± REACH_BAND`` of ``T*`` moves from G*) or ``"guards"`` (one pirate on every wrong goal).
    reach : float or None
        For ``placement == "reach"``: the pirate's moves to G* as a fraction of ``T*``.
    radius : int
        Capture radius in cells (Chebyshev distance; 0: the same cell).
    harbour : bool
        The true goal is safe: arriving there ends the trial uncaptured.
    """

    name: str
    placement: str = "free"
    reach: float | None = None
    radius: int = 0
    harbour: bool = False

    @property
    def fixed_starts(self) -> bool:
        """The start cells are fixed by the problem (no random draw)."""
        return self.placement == "guards"


#: Half-width of the ``reach`` rules' band, as a fraction of ``T*`` (``reach-50``: 45-55 % of ``T*``).
REACH_BAND = 0.05

_RULES = {r.name: r for r in (
    PirateRule("anywhere"),
    PirateRule("no-closer", "no-closer"),
    PirateRule("no-head-start", "no-head-start"),
    PirateRule("en-route", harbour=True),
    PirateRule("reach-25", "reach", 0.25),
    PirateRule("reach-50", "reach", 0.50),
    PirateRule("reach-75", "reach", 0.75),
    PirateRule("reach-50-r1", "reach", 0.50, radius=1),
    PirateRule("guards", "guards"),
)}

#: Pirate rules (start cells and what counts as a capture); see the module docstring.
PIRATE_RULES: tuple[str, ...] = tuple(_RULES)
#: The rule of :func:`~dpp.game.pirate_capture.capture_probability` and
#: :func:`~dpp.game.pirate_capture.run_pirate_study` unless told otherwise.
DEFAULT_PIRATE_RULE = "anywhere"
#: The pirates every trial also runs beside the observer-guided one (``reference_capture``).
REFERENCE_PIRATES: tuple[str, ...] = ("omniscient", "blind")
#: The φ of the pirates told at φ in a calibration (:func:`~dpp.game.pirate_capture.run_pirate_study` with
#: ``calibrate=True``).
TOLD_FRACTIONS: tuple[float, ...] = tuple(i / 10 for i in range(11))


def pirate_rule(rule: str) -> PirateRule:
    """The parts of pirate rule ``rule``.

    Raises
    ------
    DPPError
        An unknown rule (the message lists the known ones).
    """
    try:
        return _RULES[rule]
    except (KeyError, TypeError):
        raise DPPError(f"unknown pirate rule {rule!r}; choose one of {', '.join(PIRATE_RULES)}") from None


def _check_rule(rule: str) -> str:
    return pirate_rule(rule).name




def _next_steps(nbr: np.ndarray, costs: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """The next-step table of :func:`next_step_table` for any move encoding, shape (G, N).

    ``nbr`` (N, D): the position each slot leads to (-1: none); ``costs``: each slot's cost, (D,) or
    (N, D) (broadcast against ``nbr``); ``dist`` (G, N) the cost-to-go fields.  The successor minimises
    the snapped ``c(a) + d(s') - d(s)``, ties to the lowest slot.
    """
    dist = np.atleast_2d(dist)
    costs = np.asarray(costs, dtype=np.float64)
    costs = costs[None, :] if costs.ndim == 1 else costs
    n = nbr.shape[0]
    table = np.empty(dist.shape, dtype=np.int64)
    safe = np.where(nbr >= 0, nbr, 0)
    for g in range(dist.shape[0]):
        here = np.where(np.isfinite(dist[g]), dist[g], 0.0)[:, None]
        qdiff = np.where(nbr >= 0, costs + dist[g][safe] - here, np.inf)  # (N, D)
        through = np.rint(qdiff * SNAP) / SNAP  # inf stays inf
        best = np.argmin(through, axis=1)
        nxt = nbr[np.arange(n), best]
        stay = ~np.isfinite(through[np.arange(n), best]) | (dist[g] == 0) | ~np.isfinite(dist[g])
        table[g] = np.where(stay, np.arange(n), nxt)
    return table


def next_step_table(grid: GridMap, dist: np.ndarray, diagonal_cost: float = SQRT2) -> np.ndarray:
    """For each target and cell, the next cell of a shortest path toward the target, shape (G, N).

    The successor minimises ``move cost + cost-to-go`` (lowest action index on ties); a target cell,
    and a cell from which the target cannot be reached, map to themselves.  Ties are exact: the
    Q-differences ``c(a) + d(s') − d(s)`` are snapped to multiples of 1e-6 first (as the planners
    do), since routes of equal cost in exact arithmetic (sums of 1 and √2 accumulated in other
    orders) can differ by float rounding.  (On a graph :func:`graph_next_step_table`.)
    """
    return _next_steps(grid.neighbours(8, False), move_costs(diagonal_cost), dist)


def graph_next_step_table(graph: RoadGraph, dist: np.ndarray) -> np.ndarray:
    """For each target and node, the next node of a shortest path toward the target, shape (G, N).

    :func:`next_step_table` on a graph: the successor minimises ``edge weight + cost-to-go`` over the
    node's out-edges (snapped to 1e-6), ties to the lowest out-edge slot of ``graph.padded`` (the
    out-edges sorted by head index); a target, and a node that cannot reach it, map to themselves.

    Examples
    --------
    >>> g = RoadGraph.from_edges(4, [(0, 1, 1.0), (0, 2, 1.0), (1, 3, 1.0), (2, 3, 1.0)])
    >>> graph_next_step_table(g, np.array([[2.0, 1.0, 1.0, 0.0]])).tolist()   # 0 -> 1 or 2: slot 0
    [[1, 3, 3, 3]]
    """
    nbr, cost = graph.padded
    return _next_steps(nbr, cost, dist)


def moves_to_targets(table: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """Number of moves from every cell to every target along the paths of ``table``, shape (G, N).

    ``table`` is :func:`next_step_table` of the cost-to-go fields ``dist`` (G, N); a cell that cannot
    reach the target gets -1.  Each successor lies strictly closer in cost than its cell (move costs
    are positive), so one pass in order of increasing cost-to-go counts every path.
    """
    table = np.atleast_2d(table)
    dist = np.atleast_2d(dist)
    moves = np.full(dist.shape, -1, dtype=np.int64)
    for g in range(dist.shape[0]):
        reach = np.flatnonzero(np.isfinite(dist[g]))
        order = reach[np.argsort(dist[g, reach], kind="stable")]
        row, nxt = moves[g], table[g]
        for c in order.tolist():
            n = nxt[c]
            row[c] = 0 if n == c else row[n] + 1
    return moves


class PirateSpace:
    """What the pirate setting needs from a problem's domain: the one seam between the rules and the map.

    :func:`pirate_space` gives a problem's space.  Positions inside the setting are flat indices
    ``0 .. N - 1`` (grid: ``y * width + x``; graph: node indices).

    Attributes
    ----------
    problem : Problem or GraphProblem
    kind : str
        The domain's name (``"grid"``, ``"graph"``).
    dist : ndarray of float64, shape (G, N)
        Cost-to-go of every position to every candidate goal (cost units; ``inf``: unreachable).
    standable : ndarray of bool, shape (N,)
        The positions a pirate may stand on (grid: the free cells; graph: every node).
    """

    kind = ""
    #: What a position is called in messages.
    unit = "position"
    #: Whether a capture radius in cells has a meaning here (the grid's Chebyshev distance).
    has_radius = False

    def __init__(self, problem) -> None:
        self.problem = problem

    def table(self) -> np.ndarray:
        """The next step toward every goal along a shortest path (G, N), the documented tie rule."""
        raise NotImplementedError

    def index(self, position) -> int:
        """The flat index of a position of the problem (a cell ``(x, y)``, a node index)."""
        raise NotImplementedError

    def positions(self, flat: np.ndarray) -> np.ndarray:
        """Flat indices (any shape ``S``) as the problem's positions: grid ``S + (2,)`` ``(x, y)``; graph ``S``."""
        raise NotImplementedError

    def walk(self, trajectory) -> np.ndarray:
        """The flat positions ``(T + 1,)`` of the agent's walk, which must start at the problem's start.

        Raises
        ------
        InvalidTrajectoryError
            A walk from elsewhere.
        """
        if trajectory.start != self.problem.start:
            raise InvalidTrajectoryError(f"the trajectory starts at {trajectory.start}, not at the start "
                                         f"{self.problem.start}")
        return self._flat(trajectory)

    def _flat(self, trajectory) -> np.ndarray:
        raise NotImplementedError

    def check_rule(self, spec: PirateRule) -> None:
        """Raise :class:`~dpp.errors.InvalidProblemError` where rule ``spec`` does not carry over here."""
        if spec.radius > 0 and not self.has_radius:
            fits = ", ".join(_rules_of(type(self)))
            raise InvalidProblemError(
                f"pirate rule {spec.name!r} captures within {spec.radius} cell(s) (Chebyshev distance on a grid), which "
                f"has no meaning on a {self.kind} ({self.problem!r}: a capture there is the same {self.unit}); choose "
                f"a rule without a radius: {fits}")

    def near(self, pos: np.ndarray, cell: int, radius: int) -> np.ndarray:
        """Whether some pirate of each variant captures an agent on ``cell``: (V,) bool of pos (V, P)."""
        return (pos == cell).any(axis=1)


class _GridSpace(PirateSpace):
    """The 8-connected grid: moves of :data:`dpp.moves.MOVES` (no corner cutting), a radius in cells."""

    kind = "grid"
    unit = "cell"
    has_radius = True

    def __init__(self, problem: Problem) -> None:
        super().__init__(problem)
        self.grid = problem.grid
        self.dist = np.asarray(problem_fields(problem).dist)
        self.standable = self.grid.passable.ravel()

    def table(self) -> np.ndarray:
        return next_step_table(self.grid, self.dist, self.problem.diagonal_cost)

    def index(self, position) -> int:
        return self.grid.index(tuple(int(v) for v in position))

    def positions(self, flat: np.ndarray) -> np.ndarray:
        flat = np.asarray(flat, dtype=np.int64)
        return np.stack([flat % self.grid.width, flat // self.grid.width], axis=-1)

    def _flat(self, trajectory) -> np.ndarray:
        return trajectory.flat(self.grid)

    def near(self, pos: np.ndarray, cell: int, radius: int) -> np.ndarray:
        if radius == 0:
            return (pos == cell).any(axis=1)
        w = self.grid.width
        cheb = np.maximum(np.abs(pos % w - cell % w), np.abs(pos // w - cell // w))
        return (cheb <= radius).any(axis=1)


class _GraphSpace(PirateSpace):
    """A weighted directed graph: moves along out-edges (one edge per move), capture on the same node only."""

    kind = "graph"
    unit = "node"

    def __init__(self, problem: GraphProblem) -> None:
        super().__init__(problem)
        self.graph = problem.graph
        self.dist = np.asarray(graph_fields(problem).dist)
        self.standable = np.ones(self.graph.n_nodes, dtype=bool)

    def table(self) -> np.ndarray:
        return graph_next_step_table(self.graph, self.dist)

    def index(self, position) -> int:
        try:
            i = int(position)
        except (TypeError, ValueError):
            i = -1
        if not 0 <= i < self.graph.n_nodes or isinstance(position, (bool, np.bool_)):
            raise DPPError(f"pirate position {position!r} is not a node index 0..{self.graph.n_nodes - 1} of graph "
                           f"{self.graph.name!r}; give node indices (problem.graph.index(node_id) converts an id)")
        return i

    def positions(self, flat: np.ndarray) -> np.ndarray:
        return np.asarray(flat, dtype=np.int64).copy()

    def _flat(self, trajectory) -> np.ndarray:
        v = np.asarray(trajectory.vertices, dtype=np.int64)
        if v.ndim != 1 or v.min() < 0 or v.max() >= self.graph.n_nodes:
            raise InvalidTrajectoryError(f"the walk is not a sequence of node indices of graph {self.graph.name!r}")
        return v


#: domain name -> its pirate space (:func:`pirate_space`).
_SPACES: dict[str, type[PirateSpace]] = {"grid": _GridSpace, "graph": _GraphSpace}


def _space_class(problem) -> type[PirateSpace]:
    name = domain_of(problem).name
    try:
        return _SPACES[name]
    except KeyError:
        raise InvalidProblemError(f"the pirate setting needs discrete moves; it runs on {' and '.join(_SPACES)} problems, "
                                  f"not on {name!r} ones (a {type(problem).__name__})") from None


def pirate_space(problem) -> PirateSpace:
    """The :class:`PirateSpace` of ``problem``'s domain (:func:`dpp.domain.domain_of`).

    Raises
    ------
    InvalidProblemError
        A domain the pirate setting does not support (the continuous plane: pirates need discrete moves).
    """
    return _space_class(problem)(problem)


def _rules_of(space: type[PirateSpace]) -> tuple[str, ...]:
    return tuple(r for r in PIRATE_RULES if space.has_radius or _RULES[r].radius == 0)


def pirate_rules_for(problem) -> tuple[str, ...]:
    """The rules of :data:`PIRATE_RULES` that run on ``problem``: all on a grid, those without a capture
    radius on a graph.

    Examples
    --------
    >>> from dpp.builtin_problems import builtin_problem
    >>> "reach-50-r1" in pirate_rules_for(builtin_problem("road-oakland-1"))
    False
    """
    return _rules_of(_space_class(problem))


@dataclass
class PirateWorld:
    """Precomputed pirate moves for a problem: distance fields, next-step tables and start positions.

    ``rule`` (one of :data:`PIRATE_RULES`) decides the start positions, the capture radius and whether
    the true goal is a harbour; see the module docstring.  ``moves[g, c]``: the pirate moves from
    position ``c`` to goal ``g`` (:func:`moves_to_targets`).  Positions are flat indices (grid cells
    ``y * width + x``, graph nodes); ``space`` is the problem's :class:`PirateSpace`.
    """

    problem: Problem
    dist: np.ndarray
    table: np.ndarray
    start_cells: np.ndarray
    rule: str = "anywhere"
    moves: np.ndarray | None = None
    space: PirateSpace | None = None

    @classmethod
    def of(cls, problem, rule: str = DEFAULT_PIRATE_RULE) -> "PirateWorld":
        """The world of ``problem`` (a grid or a graph problem) under pirate rule ``rule``.

        Raises
        ------
        DPPError
            An unknown rule, or no position the rule allows.
        InvalidProblemError
            A rule that does not carry over to the problem's domain (a capture radius on a graph), a
            domain without discrete moves.
        """
        spec = pirate_rule(rule)
        space = pirate_space(problem)
        space.check_rule(spec)
        dist = space.dist
        table = space.table()
        moves = moves_to_targets(table, dist)
        s, g = space.index(problem.start), problem.true_goal
        if spec.placement == "guards":
            cells = np.array([space.index(c) for i, c in enumerate(problem.goals) if i != g], dtype=np.int64)
            if cells.size == 0:
                raise DPPError(f"rule 'guards' needs a wrong goal to guard; {problem!r} has one goal")
            return cls(problem, dist, table, cells, spec.name, moves, space)
        ok = space.standable & np.all(np.isfinite(dist), axis=0)
        for c in (problem.start, *problem.goals):
            ok[space.index(c)] = False
        with np.errstate(invalid="ignore"):
            if spec.placement == "no-closer":  # no closer to any goal than the agent's start (float-noise slack)
                ok &= np.all(dist >= dist[:, s : s + 1] - 1e-9, axis=0)
            elif spec.placement == "no-head-start":
                ok &= dist[g] >= dist[g, s] - 1e-9
            elif spec.placement == "reach":
                lo, hi = (spec.reach - REACH_BAND) * moves[g, s], (spec.reach + REACH_BAND) * moves[g, s]
                ok &= (moves[g] >= lo - 1e-9) & (moves[g] <= hi + 1e-9)
        cells = np.flatnonzero(ok)
        if cells.size == 0:
            raise DPPError(f"no free {space.unit} of {problem!r} can start a pirate under rule {rule!r} "
                           f"(every goal must be reachable from it); choose another --pirate-rule")
        return cls(problem, dist, table, cells, spec.name, moves, space)

    def __post_init__(self) -> None:
        if self.space is None:  # a world built field by field (before the space existed)
            self.space = pirate_space(self.problem)

    @property
    def spec(self) -> PirateRule:
        """The parts of the world's rule."""
        return pirate_rule(self.rule)

    def n_pirates(self, requested: int) -> int:
        """Pirates per trial: ``requested``, or the rule's own number where it fixes the start cells."""
        return int(self.start_cells.size) if self.spec.fixed_starts else int(requested)

    def draw_starts(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` distinct random pirate start cells (flat indices); the fixed ones under ``guards``."""
        if self.spec.fixed_starts:
            return self.start_cells.copy()
        if n > self.start_cells.size:
            raise DPPError(f"{n} pirates need {n} free start {self.space.unit}s; {self.problem!r} has "
                           f"{self.start_cells.size} under rule {self.rule!r}")
        return rng.choice(self.start_cells, size=n, replace=False).astype(np.int64)


def _pursue(space: PirateSpace, table: np.ndarray, agent: np.ndarray, targets: np.ndarray, starts: np.ndarray,
            radius: int = 0, harbour: int | None = None, history: list | None = None,
            moved_to: list | None = None) -> np.ndarray:
    """The pursuit of the module docstring for ``V`` variants of one walk at once.

    Parameters
    ----------
    space : PirateSpace
        The problem's space (its capture test).
    table : (G, N) next-step table.
    agent : (T + 1,) flat positions of the walk.
    targets : (V, T + 1) int
        Row ``v``, column ``t``: the goal variant ``v``'s pirates head for after the agent's move ``t``.
    starts : (V, P) flat pirate start positions.
    radius : int
        Capture radius (grid: Chebyshev, cells).
    harbour : int, optional
        A flat position where the agent is safe (``en-route``'s true goal).
    history, moved_to : list, optional
        For ``V == 1``: receive the pirate positions after each move and the target of each move.

    Returns
    -------
    (V,) int
        The agent step at which each variant captures, -1 where it does not.
    """
    pos = np.array(starts, dtype=np.int64, copy=True)
    n = agent.size - 1
    step = np.full(pos.shape[0], -1, dtype=np.int64)

    def near(cell: int) -> np.ndarray:
        return space.near(pos, cell, radius)

    live = np.ones(pos.shape[0], dtype=bool)

    def catch(t: int) -> None:
        hit = live & near(int(agent[t]))
        step[hit] = t
        live[hit] = False

    catch(0)
    for t in range(1, n + 1):
        if not live.any() or (harbour is not None and agent[t] == harbour):
            break  # every variant decided, or safe in the harbour, whoever stands there
        catch(t)
        if t == n or not live.any():
            break
        target = targets[:, t]
        pos = np.where(live[:, None], table[target[:, None], pos], pos)
        if history is not None:
            history.append(pos[0].copy())
            moved_to.append(int(target[0]))
        catch(t)
    return step


@dataclass
class PirateTrial:
    """One pirate trial.

    Attributes
    ----------
    captured : bool
    capture_step : int or None
        The agent step ``t`` (1-based number of moves made) at which it was captured.
    reached_goal : bool
        The agent arrived at its true goal uncaptured.
    pirate_cells : ndarray, shape (S + 1, P, 2) on a grid, (S + 1, P) on a graph
        ``(x, y)`` (grid) or the node index (graph) of every pirate at the start and after each of its
        moves.
    targets : list of int
        The goal the pirates headed for after each agent step.
    """

    captured: bool
    capture_step: int | None
    reached_goal: bool
    pirate_cells: np.ndarray
    targets: list[int] = field(default_factory=list)


def _walk_cells(problem, trajectory) -> np.ndarray:
    return pirate_space(problem).walk(trajectory)


def simulate_pirates(problem: Problem, trajectory: Trajectory, beliefs: np.ndarray, pirate_starts,
                     world: PirateWorld | None = None, rule: str | None = None) -> PirateTrial:
    """Run one pirate trial for a fixed agent trajectory and the observer's beliefs along it.

    Parameters
    ----------
    problem : Problem or GraphProblem
    trajectory : Trajectory or GraphTrajectory
        The agent's walk ``c_0 .. c_T``.
    beliefs : ndarray, shape (T + 1, G)
        Row ``t``: the observer's P(G | c_0..c_t).  (A reference pirate is a one-hot belief: G* in
        every row for the omniscient one.)
    pirate_starts : sequence of (x, y), or of node indices on a graph
        One start position per pirate.
    world : PirateWorld, optional
        Precomputed tables (``PirateWorld.of(problem, rule)``).
    rule : str, optional
        Pirate rule (:data:`PIRATE_RULES`); default ``world.rule``, else :data:`DEFAULT_PIRATE_RULE`.
        With given start cells only the capture radius and the harbour of the rule matter.

    Returns
    -------
    PirateTrial

    Examples
    --------
    >>> g = GridMap.from_string(".....")
    >>> p = Problem(g, (0, 0), ((4, 0), (2, 0)), true_goal=0)
    >>> walk = Trajectory.from_cells([(0, 0), (1, 0), (2, 0), (3, 0), (4, 0)])
    >>> b = np.tile([1.0, 0.0], (5, 1))          # the observer names the true goal at once
    >>> simulate_pirates(p, walk, b, [(3, 0)]).capture_step   # the pirate waits at the goal
    4
    """
    if rule is None:
        rule = world.rule if world is not None else DEFAULT_PIRATE_RULE
    spec = pirate_rule(rule)
    world = world or PirateWorld.of(problem, "anywhere")  # only its move tables are needed here
    space = world.space
    space.check_rule(spec)
    b = np.asarray(beliefs, dtype=np.float64)
    n = len(trajectory)
    if b.shape != (n + 1, problem.n_goals):
        raise DPPError(f"beliefs must have shape {(n + 1, problem.n_goals)} for a {n}-step trajectory, got {b.shape}")
    agent = space.walk(trajectory)
    pos = np.array([space.index(c) for c in pirate_starts], dtype=np.int64)
    if pos.size == 0:
        raise DPPError("a pirate trial needs at least one pirate")
    if not np.all(space.standable[pos]):
        raise DPPError(f"pirate start {space.unit}s {list(pirate_starts)} must be free {space.unit}s of the map")
    goal_cell = space.index(problem.real_goal)
    history, targets = [pos.copy()], []
    step = int(_pursue(space, world.table, agent, np.argmax(b, axis=1)[None, :], pos[None, :], spec.radius,
                       goal_cell if spec.harbour else None, history, targets)[0])
    cells = space.positions(np.stack(history))
    if step >= 0:
        return PirateTrial(True, step, False, cells, targets)
    return PirateTrial(False, None, bool(agent[-1] == goal_cell), cells, targets)


@dataclass
class PirateResult:
    """Capture statistics over random trials (``ci``: 95 % Wilson interval of ``probability``).

    Attributes
    ----------
    probability : float
        Share of the trials in which the observer-guided pirates captured the agent.
    captured : (trials,) bool
    capture_steps : list of int or None
    reached_goal : (trials,) bool
    trials, pirates : int
    starts : (trials, pirates, 2) int on a grid, (trials, pirates) on a graph, optional
        Pirate start cells (x, y) or nodes (indices).
    rule : str
    reference : dict
        ``{name: (trials,) bool}``: the reference pirates' captures on the same trials
        (:data:`REFERENCE_PIRATES`).
    told : dict
        ``{φ: (trials,) bool}``: the captures of the pirates told at φ (empty unless asked for).
    moves, ldp, steps_after_ldp : (trials,) int, optional
        Per trial: the agent's moves, the step of the last deceptive point of the observer's beliefs
        along the walk (:func:`dpp.metrics.last_deceptive_point`) and the steps after it.
    """

    probability: float
    captured: np.ndarray
    capture_steps: list[int | None]
    reached_goal: np.ndarray
    trials: int
    pirates: int
    starts: np.ndarray | None = None
    rule: str = DEFAULT_PIRATE_RULE
    reference: dict = field(default_factory=dict)
    told: dict = field(default_factory=dict)
    moves: np.ndarray | None = None
    ldp: np.ndarray | None = None
    steps_after_ldp: np.ndarray | None = None

    @property
    def ci(self) -> tuple[float, float]:
        """95 % Wilson score interval of the capture probability."""
        return wilson_interval(int(self.captured.sum()), self.trials)

    @property
    def reference_capture(self) -> dict[str, float]:
        """``{reference pirate: capture probability}``."""
        return {k: float(np.mean(v)) for k, v in self.reference.items()}

    def to_dict(self, per_trial: bool | str = False) -> dict:
        """JSON-friendly figures.

        ``per_trial=True`` adds ``per_trial``: every trial's capture by the observer-guided and the
        reference pirates (``"0110..."`` strings, one character per trial), its moves, last deceptive
        point and steps after it; ``per_trial="captures"`` the capture strings alone.
        """
        d = {
            "capture_probability": self.probability,
            "capture_ci": list(self.ci),
            "pirate_rule": self.rule,
            "trials": self.trials,
            "pirates": self.pirates,
            "captured": int(self.captured.sum()),
            "reached_goal": int(self.reached_goal.sum()),
            "reference_capture": self.reference_capture,
            "reference_ci": {k: list(wilson_interval(int(np.sum(v)), self.trials)) for k, v in self.reference.items()},
            "reference_captured": {k: int(np.sum(v)) for k, v in self.reference.items()},
        }
        if self.told:
            d["told_captured"] = {f"{phi:g}": int(np.sum(v)) for phi, v in self.told.items()}
        if per_trial:
            bits = lambda a: "".join("1" if x else "0" for x in np.asarray(a, dtype=bool))  # noqa: E731
            d["per_trial"] = {"captured": bits(self.captured), **{k: bits(v) for k, v in self.reference.items()}}
            for k in ("moves", "ldp", "steps_after_ldp") if per_trial is True else ():
                v = getattr(self, k)
                if v is not None:
                    d["per_trial"][k] = [int(x) for x in v]
        return d
