"""Continuous deceptive path planning problems, and the ``drl-N-c`` versions of the benchmark."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..errors import InvalidProblemError, UnreachableGoalError
from ..grid import GridMap
from ..problem import GoalSet, check_candidates, require_two_goals
from .geodesic import GeodesicCostToGo, visibility_graph
from .world import OccupancyWorld

__all__ = [
    "ContinuousProblem",
    "problem_cost_to_go",
    "DEFAULT_STEP",
    "POINT_PLACEMENTS",
    "continuous_benchmark_problem",
    "continuous_optimal_costs",
    "is_continuous",
]

Point = tuple[float, float]

#: Default step length (map units): Lewis & Miller's maximum speed, one cell per step.
DEFAULT_STEP = 1.0
#: Where a ``drl.GR`` cell ``(x, y)`` puts its point: the cell's centre ``(x + 0.5, y + 0.5)``
#: (default) or its top-left lattice corner ``(x, y)`` as Lewis & Miller's continuous code does.
POINT_PLACEMENTS = ("centre", "corner")


def _as_point(value, what: str) -> Point:
    try:
        x, y = value
        x, y = float(x), float(y)
    except (TypeError, ValueError):
        raise InvalidProblemError(f"{what} must be an (x, y) pair of numbers, got {value!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise InvalidProblemError(f"{what} must be finite, got {value!r}")
    return (x, y)


@dataclass(frozen=True, eq=False)
class ContinuousProblem(GoalSet):
    """A deceptive path planning problem in the continuous world.

    Parameters
    ----------
    world : OccupancyWorld or GridMap
        The obstacles (a grid map is read as its :class:`OccupancyWorld`).
    start : (x, y)
        The agent's start point (free).
    goals : sequence of (x, y)
        The candidate goals (at least two, free, distinct), in a fixed order.
    true_goal : int
        Index into ``goals`` of the real goal.
    step : float
        The longest step (map units, > 0); 1 as in Lewis & Miller.
    name : str

    Raises
    ------
    InvalidProblemError
        A point outside free space, duplicate goals, the start on a goal, fewer than two goals, a bad
        ``true_goal`` or ``step``.
    UnreachableGoalError
        A goal cannot be reached from the start.
    """

    world: OccupancyWorld
    start: Point
    goals: tuple[Point, ...]
    true_goal: int = 0
    step: float = DEFAULT_STEP
    name: str = ""

    def __post_init__(self) -> None:
        world = self.world
        if isinstance(world, GridMap):
            world = OccupancyWorld(world)
            object.__setattr__(self, "world", world)
        if not isinstance(world, OccupancyWorld):
            raise InvalidProblemError(f"world must be an OccupancyWorld or a GridMap, got {type(world).__name__}")
        start = _as_point(self.start, "start")
        try:
            goals = tuple(_as_point(g, f"goal {i}") for i, g in enumerate(self.goals))
        except TypeError:
            raise InvalidProblemError(f"goals must be a sequence of (x, y) points, got {self.goals!r}") from None
        object.__setattr__(self, "start", start)
        object.__setattr__(self, "goals", goals)
        require_two_goals(goals)
        free = world.points_free([start, *goals])
        for k, ok in enumerate(free):
            if not ok:
                what = "start" if k == 0 else f"goal {k - 1}"
                pt = start if k == 0 else goals[k - 1]
                raise InvalidProblemError(
                    f"{what} {pt} is not in free space of map {world.name!r} (inside or on an obstacle square, "
                    f"or on the map's border); choose a point inside a free cell"
                )
        object.__setattr__(self, "true_goal", check_candidates(start, goals, self.true_goal))
        step = float(self.step)
        if not (math.isfinite(step) and step > 0):
            raise InvalidProblemError(f"step must be a positive number of map units, got {self.step!r}")
        object.__setattr__(self, "step", step)
        d = problem_cost_to_go(self).distance([start])[0]
        for i, g in enumerate(goals):
            if not np.isfinite(d[i]):
                raise UnreachableGoalError(
                    f"goal {i} {g} cannot be reached from the start {start} on map {world.name!r}; "
                    f"move it into the start's free region"
                )

    #: The domain's name, as :func:`dpp.domain.domain_of` gives it (code above the domains asks the domain;
    #: this stays for outside code that read it).
    kind = "continuous"

    @property
    def grid(self) -> GridMap:
        """The map the obstacles come from (for names, fingerprints and plots)."""
        return self.world.grid

    def with_true_goal(self, index: int) -> "ContinuousProblem":
        return ContinuousProblem(self.world, self.start, self.goals, index, self.step, self.name)

    def with_start(self, start) -> "ContinuousProblem":
        return ContinuousProblem(self.world, start, self.goals, self.true_goal, self.step, self.name)

    def cost_to_go(self) -> GeodesicCostToGo:
        """The exact geodesic cost-to-go to every candidate goal (memoised)."""
        return problem_cost_to_go(self)

    def optimal_cost(self, goal: int | None = None) -> float:
        """C*: the shortest path length from the start to goal ``goal`` (default the true goal)."""
        g = self.true_goal if goal is None else int(goal)
        return float(problem_cost_to_go(self).distance([self.start])[0, g])

    def __repr__(self) -> str:
        return (
            f"ContinuousProblem(map={self.world.name!r}, start={self.start}, goals={list(self.goals)}, "
            f"true_goal={self.true_goal}, step={self.step:g})"
        )


def is_continuous(problem) -> bool:
    """Whether ``problem`` is a :class:`ContinuousProblem` (the grid's :class:`dpp.Problem` is not).

    Library code asks the problem's domain instead (:func:`dpp.domain.domain_of`); this stays for outside code."""
    return getattr(problem, "kind", "grid") == "continuous"


_COST_CACHE: dict = {}


def problem_cost_to_go(problem: ContinuousProblem) -> GeodesicCostToGo:
    """The cost-to-go to a problem's candidate goals, memoised per world and goal set."""
    key = (id(problem.world), problem.goals)
    hit = _COST_CACHE.get(key)
    if hit is not None and hit[0] is problem.world:
        return hit[1]
    ctg = visibility_graph(problem.world).cost_to_go(problem.goals)
    if len(_COST_CACHE) > 64:
        _COST_CACHE.clear()
    _COST_CACHE[key] = (problem.world, ctg)
    return ctg


@lru_cache(maxsize=None)
def _benchmark_world(map_name: str) -> OccupancyWorld:
    from ..drl import benchmark_map

    return OccupancyWorld(benchmark_map(map_name))


def continuous_benchmark_problem(n: int, placement: str = "centre", step: float = DEFAULT_STEP) -> ContinuousProblem:
    """Problem ``drl-N-c``: row ``N`` (1-based) of ``drl.GR`` in the continuous world.

    Start and goals are the row's cells placed by ``placement`` (:data:`POINT_PLACEMENTS`); the true
    goal is the file's goal 0.  The grid's recorded optimal cost does not apply (C* is 1–10 % lower
    in the plane); :meth:`ContinuousProblem.optimal_cost` gives the exact one.

    Raises
    ------
    InvalidProblemError
        ``N`` outside 1..40, an unknown placement, or (``"corner"``) a corner point that touches an
        obstacle square (such a point is not free in this world).
    """
    from ..drl import benchmark_records

    if placement not in POINT_PLACEMENTS:
        raise InvalidProblemError(f"placement must be one of {POINT_PLACEMENTS}, got {placement!r}")
    records = benchmark_records()
    if not (isinstance(n, (int, np.integer)) and 1 <= n <= len(records)):
        raise InvalidProblemError(f"benchmark problem drl-{n}-c does not exist; N runs from 1 to {len(records)}")
    rec = records[int(n) - 1]
    shift = 0.5 if placement == "centre" else 0.0
    grid_problem = rec.problem

    def place(cell):
        return (cell[0] + shift, cell[1] + shift)

    suffix = "-c" if placement == "centre" else "-cc"
    try:
        return ContinuousProblem(
            _benchmark_world(rec.map_name), place(grid_problem.start), tuple(place(g) for g in grid_problem.goals),
            0, step, name=f"drl-{n}{suffix}",
        )
    except InvalidProblemError as exc:
        raise type(exc)(f"drl-{n}{suffix}: {exc}") from None


@lru_cache(maxsize=4)
def continuous_optimal_costs(placement: str = "centre") -> tuple[float, ...]:
    """C* of ``drl-1-c`` .. ``drl-40-c`` (true goal), recomputed exactly in the plane."""
    from ..drl import benchmark_records

    return tuple(
        continuous_benchmark_problem(n, placement).optimal_cost() for n in range(1, len(benchmark_records()) + 1)
    )
