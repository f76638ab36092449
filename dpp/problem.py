"""Deceptive path planning problems and ``drl.GR``-style problem files."""

from __future__ import annotations

import csv
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import InvalidProblemError, MapFormatError, UnreachableGoalError
from .grid import WATER, GridMap, read_map
from .moves import SQRT2

__all__ = ["Problem", "ProblemRecord", "read_problems", "reachable_mask", "region_labels"]

Cell = tuple[int, int]

_FOUR = np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]])
_EIGHT = np.ones((3, 3), dtype=int)


def region_labels(grid: GridMap, connectivity: int = 8, corner_cutting: bool = False) -> np.ndarray | None:
    """Connected regions of a map without water: int array ``[y, x]``, 0 on blocked cells, equal
    positive labels for cells that reach each other; ``None`` for a map with water.

    Without water every move can be reversed, so reachability is symmetric and is the connected
    component.  Without corner cutting a diagonal move needs both orthogonal neighbours free, so it
    joins cells that two straight moves already join: 8-connected reachability is then 4-connected
    labelling (``scipy.ndimage.label``, linear time, no move graph to build).  Water is entered only
    from water, which makes the graph directed: ``None`` then (use :func:`reachable_mask`).
    """
    if connectivity not in (4, 8):
        raise ValueError(f"connectivity must be 4 or 8, got {connectivity}")
    if (grid.terrain == WATER).any():
        return None
    from scipy import ndimage  # imported on first use: keeps `import dpp` light

    structure = _EIGHT if connectivity == 8 and corner_cutting else _FOUR
    labels, _ = ndimage.label(grid.passable, structure=structure)
    return labels


def reachable_mask(grid: GridMap, start: Cell, connectivity: int = 8, corner_cutting: bool = False) -> np.ndarray:
    """Boolean array ``[y, x]`` of the cells reachable from ``start`` with the project's moves.

    Maps without water: the start's region (:func:`region_labels`); maps with water: a breadth-first
    search of the directed move graph (``scipy.sparse.csgraph``).
    """
    labels = region_labels(grid, connectivity, corner_cutting)
    x, y = int(start[0]), int(start[1])
    if labels is not None:
        return (labels == labels[y, x]) & grid.passable
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import breadth_first_order

    nbr = grid.neighbours(connectivity, corner_cutting)
    rows, acts = np.nonzero(nbr >= 0)
    graph = csr_matrix((np.ones(rows.size, dtype=np.int8), (rows, nbr[rows, acts])), shape=(grid.n_cells,) * 2)
    order = breadth_first_order(graph, grid.index(start), directed=True, return_predecessors=False)
    mask = np.zeros(grid.n_cells, dtype=bool)
    mask[order] = True
    return mask.reshape(grid.shape)


def _as_cell(value, what: str) -> Cell:
    try:
        x, y = value
        if int(x) != x or int(y) != y:
            raise ValueError
        return (int(x), int(y))
    except (TypeError, ValueError):
        raise InvalidProblemError(f"{what} must be an (x, y) pair of integers, got {value!r}") from None


class GoalSet:
    """What a problem of either domain knows of its candidate goals (a mixin of :class:`Problem` and
    :class:`dpp.continuous.ContinuousProblem`: ``goals`` and ``true_goal`` are their fields)."""

    __slots__ = ()

    @property
    def n_goals(self) -> int:
        return len(self.goals)

    @property
    def real_goal(self):
        """The true goal's cell (grid) or point (continuous)."""
        return self.goals[self.true_goal]

    @property
    def fake_goals(self) -> tuple:
        return tuple(g for i, g in enumerate(self.goals) if i != self.true_goal)


def require_two_goals(goals: tuple) -> None:
    """Raise :class:`InvalidProblemError` unless there are at least two candidate goals."""
    if len(goals) < 2:
        raise InvalidProblemError(
            f"a deceptive problem needs at least two candidate goals, got {len(goals)}; add fake goals"
        )


def check_candidates(start, goals: tuple, true_goal) -> int:
    """Validate the candidate goals against the start and the true goal's index; return the index as int.

    Raises
    ------
    InvalidProblemError
        A goal listed twice, the start equal to a goal, or ``true_goal`` not an index of ``goals``.
    """
    if len(set(goals)) != len(goals):
        dup = next(g for g in goals if goals.count(g) > 1)
        raise InvalidProblemError(f"goal {dup} is listed twice; candidate goals must be distinct")
    if start in goals:
        raise InvalidProblemError(f"the start {start} equals goal {goals.index(start)}; start elsewhere")
    ti = true_goal
    if isinstance(ti, bool) or not isinstance(ti, (int, np.integer)) or not 0 <= int(ti) < len(goals):
        raise InvalidProblemError(f"true_goal must be an index in [0, {len(goals) - 1}], got {ti!r}")
    return int(ti)


@dataclass(frozen=True, eq=False)
class Problem(GoalSet):
    """A deceptive path planning problem.

    Parameters
    ----------
    grid : GridMap
        The map.
    start : (x, y)
        The agent's start cell.
    goals : sequence of (x, y)
        The candidate goals (at least two), in a fixed order; observers report posteriors in it.
    true_goal : int
        Index into ``goals`` of the agent's real goal; the others are the fake goals.
    diagonal_cost : float
        Cost of a diagonal move (straight moves cost 1); 1.414 reproduces ``drl.GR``.
    name : str
        A label.

    Raises
    ------
    InvalidProblemError
        Start or a goal out of bounds or blocked, duplicate goals, the start equal to a goal, fewer
        than two candidates, or a ``true_goal`` index out of range.
    UnreachableGoalError
        A goal cannot be reached from the start.
    """

    grid: GridMap
    start: Cell
    goals: tuple[Cell, ...]
    true_goal: int = 0
    diagonal_cost: float = SQRT2
    name: str = ""

    def __post_init__(self) -> None:
        start = _as_cell(self.start, "start")
        try:
            goals = tuple(_as_cell(g, f"goal {i}") for i, g in enumerate(self.goals))
        except TypeError:
            raise InvalidProblemError(f"goals must be a sequence of (x, y) cells, got {self.goals!r}") from None
        object.__setattr__(self, "start", start)
        object.__setattr__(self, "goals", goals)
        grid = self.grid
        require_two_goals(goals)
        for what, cell in [("start", start)] + [(f"goal {i}", g) for i, g in enumerate(goals)]:
            if not grid.in_bounds(cell):
                raise InvalidProblemError(
                    f"{what} {cell} is outside the {grid.width} x {grid.height} map {grid.name!r}; "
                    f"x must be in [0, {grid.width - 1}] and y in [0, {grid.height - 1}]"
                )
            if not grid.is_passable(cell):
                raise InvalidProblemError(f"{what} {cell} is in a blocked cell of map {grid.name!r}; choose a free cell")
        object.__setattr__(self, "true_goal", check_candidates(start, goals, self.true_goal))
        c = float(self.diagonal_cost)
        if not np.isfinite(c) or c <= 0:
            raise InvalidProblemError(f"diagonal_cost must be a positive number, got {self.diagonal_cost!r}")
        object.__setattr__(self, "diagonal_cost", c)
        labels = region_labels(grid)
        if labels is not None:  # no water: a goal is reachable iff it lies in the start's region
            home = labels[start[1], start[0]]
            reached = [labels[g[1], g[0]] == home for g in goals]
        else:
            reach = reachable_mask(grid, start)
            reached = [reach[g[1], g[0]] for g in goals]
        for i, g in enumerate(goals):
            if not reached[i]:
                raise UnreachableGoalError(
                    f"goal {i} {g} cannot be reached from the start {start} on map {grid.name!r}; "
                    f"move it into the start's connected region"
                )

    def with_true_goal(self, index: int) -> "Problem":
        """The same map, start and candidates with another true goal."""
        return Problem(self.grid, self.start, self.goals, index, self.diagonal_cost, self.name)

    def with_start(self, start: Cell) -> "Problem":
        return Problem(self.grid, start, self.goals, self.true_goal, self.diagonal_cost, self.name)

    def __repr__(self) -> str:
        return (
            f"Problem(map={self.grid.name!r}, start={self.start}, goals={list(self.goals)}, "
            f"true_goal={self.true_goal})"
        )


@dataclass(frozen=True)
class ProblemRecord:
    """One row of a ``drl.GR``-style file: the problem and its recorded optimal cost."""

    row: int
    map_name: str
    optcost: float
    problem: Problem


def read_problems(path: str | os.PathLike, diagonal_cost: float = 1.414, map_dir: str | os.PathLike | None = None) -> list[ProblemRecord]:
    """Read a ``drl.GR``-style CSV: ``map,optcost,#goals,start_x,start_y,goal0_x,goal0_y,...``.

    ``goal0`` is the real goal and ``#goals`` counts the fake goals.  Map names resolve to
    ``NAME.map`` in ``map_dir`` (default: beside the file).  The true goal is index 0.

    Raises
    ------
    MapFormatError
        Missing file, bad header, wrong field counts or non-numeric fields (names file and line).
    InvalidProblemError
        A row describes an ill-posed problem (the message names the line).
    """
    p = Path(path)
    base = Path(map_dir) if map_dir is not None else p.parent
    try:
        text = p.read_text(encoding="ascii")
    except FileNotFoundError:
        raise MapFormatError(f"{p}: problem file not found") from None
    except (UnicodeDecodeError, OSError) as exc:
        raise MapFormatError(f"{p}: cannot read the problem file ({exc})") from None
    rows = list(csv.reader(text.splitlines()))
    if not rows or [h.strip() for h in rows[0][:3]] != ["map", "optcost", "#goals"]:
        raise MapFormatError(f"{p}, line 1: expected the header 'map,optcost,#goals,start_x,start_y,goal0_x,...'")
    maps: dict[str, GridMap] = {}
    records: list[ProblemRecord] = []
    for lineno, row in enumerate(rows[1:], start=2):
        row = [f.strip() for f in row]
        while row and row[-1] == "":
            row.pop()
        if not row:
            continue
        try:
            n_fake = int(row[2])
            nums = [int(v) for v in row[3:]]
            optcost = float(row[1])
        except (ValueError, IndexError):
            raise MapFormatError(f"{p}, line {lineno}: non-numeric or missing fields in {','.join(row)!r}") from None
        if len(nums) != 2 * (n_fake + 2):
            raise MapFormatError(
                f"{p}, line {lineno}: #goals={n_fake} needs {2 * (n_fake + 2)} coordinates (start, real goal and "
                f"{n_fake} fake goals), got {len(nums)}"
            )
        name = row[0]
        if name not in maps:
            maps[name] = read_map(base / f"{name}.map")
        start = (nums[0], nums[1])
        goals = tuple((nums[i], nums[i + 1]) for i in range(2, len(nums), 2))
        try:
            problem = Problem(maps[name], start, goals, 0, diagonal_cost, name=f"{p.stem}-{lineno - 1}")
        except InvalidProblemError as exc:
            raise type(exc)(f"{p}, line {lineno}: {exc}") from None
        records.append(ProblemRecord(lineno - 2, name, optcost, problem))
    return records
