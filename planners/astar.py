"""The reference A* of the Masters & Sardina code base, reproduced convention for convention.

Every optimal leg of the deceptive strategies ds1–ds4 (and their ``optc``) comes from this search,
because the exact cells of a path depend on how A* breaks ties (checked against the original paths in
``dpp/data/drl/reference_sample.json``):

* heuristic: octile ``h = max(|dx|, |dy|) + (diag - 1) · min(|dx|, |dy|)``, where ``diag - 1`` is
  ``diagonal_cost - 1`` computed in float (0.41399999999999992 for 1.414).  The float value matters:
  ties among equal-``f`` entries are decided by 1-ulp differences of ``g + h``, and only the unrounded
  surcharge reproduces all 20 legs of the original ds1/ds2 paths in ``reference_sample.json`` (the
  literal 0.414 gets 16 of 20, and so moves row 9's target from (17, 9) to (17, 8));
* ``g`` is accumulated as ``parent g + step cost``, ``f = g + h``;
* the open list is a binary heap of ``(f, g, x, y, parent)`` compared in that order (equal ``f``:
  smaller ``g`` first, then smaller ``x``, smaller ``y``, then the smaller parent ``(px, py)``);
  duplicates are pushed freely; a cell is closed at its first pop; the search ends at the first pop
  of the target; the path follows the parents.

Moves are the project's 8-connected moves without corner cutting (:meth:`dpp.grid.GridMap.neighbours`).
Plain Python with :mod:`heapq`: a few ms on the 100 × 100 benchmark maps (the heuristic is tight).
"""

from __future__ import annotations

import weakref
from collections.abc import Callable
from heapq import heappop, heappush

import numpy as np

from dpp.errors import InvalidProblemError, PlanningError
from dpp.grid import GridMap
from dpp.moves import SQRT2, move_costs

__all__ = ["astar_path", "octile_constant", "octile_field", "octile"]

Cell = tuple[int, int]

_GRAPH_CACHE: "weakref.WeakKeyDictionary[GridMap, list]" = weakref.WeakKeyDictionary()


def octile_constant(diagonal_cost: float = SQRT2) -> float:
    """The octile heuristic's diagonal surcharge ``diagonal_cost - 1`` in float arithmetic.

    For 1.414 this is 0.41399999999999992, *not* the literal 0.414: only the unrounded value
    reproduces the reference paths (see the module docstring).
    """
    return float(diagonal_cost) - 1.0


def octile(a: Cell, b: Cell, diagonal_cost: float = SQRT2) -> float:
    """Octile distance ``max(|dx|, |dy|) + octile_constant · min(|dx|, |dy|)`` between two cells.

    Examples
    --------
    >>> round(octile((0, 0), (3, 1), 1.414), 12)
    3.414
    """
    dx, dy = abs(int(a[0]) - int(b[0])), abs(int(a[1]) - int(b[1]))
    return max(dx, dy) + octile_constant(diagonal_cost) * min(dx, dy)


def octile_field(grid: GridMap, target: Cell, diagonal_cost: float = SQRT2) -> np.ndarray:
    """Octile distance from every cell to ``target``, float64 array ``[y, x]``.

    Bit-identical to :func:`octile` cell by cell (same IEEE operations in the same order).
    """
    ys, xs = np.mgrid[0 : grid.height, 0 : grid.width]
    dx = np.abs(xs - int(target[0])).astype(np.float64)
    dy = np.abs(ys - int(target[1])).astype(np.float64)
    return np.maximum(dx, dy) + octile_constant(diagonal_cost) * np.minimum(dx, dy)


def _graph(grid: GridMap) -> list:
    """Successor lists of the 8-connected no-corner-cutting graph as Python lists (cached per map)."""
    hit = _GRAPH_CACHE.get(grid)
    if hit is None:
        hit = grid.neighbours(8, False).tolist()
        _GRAPH_CACHE[grid] = hit
    return hit


def _check_cell(grid: GridMap, cell, what: str) -> Cell:
    try:
        x, y = int(cell[0]), int(cell[1])
    except (TypeError, ValueError, IndexError):
        raise InvalidProblemError(f"A* {what} must be an (x, y) pair of integers, got {cell!r}") from None
    if not grid.in_bounds((x, y)):
        raise InvalidProblemError(
            f"A* {what} {(x, y)} is outside the {grid.width} x {grid.height} map {grid.name!r}"
        )
    if not grid.is_passable((x, y)):
        raise InvalidProblemError(f"A* {what} {(x, y)} is a blocked cell of map {grid.name!r}; choose a free cell")
    return (x, y)


def astar_path(
    grid: GridMap,
    start: Cell,
    goal: Cell,
    diagonal_cost: float = SQRT2,
    heuristic: np.ndarray | Callable[[int, int], float] | None = None,
    avoid: np.ndarray | None = None,
) -> tuple[list[Cell], float]:
    """Reference A* from ``start`` to ``goal`` (see the module docstring for the exact conventions).

    Parameters
    ----------
    grid : GridMap
    start, goal : (x, y)
        Passable cells.
    diagonal_cost : float
        Cost of a diagonal move (straight moves cost 1); 1.414 reproduces ``drl.GR``.
    heuristic : ndarray of float, shape (height, width), or callable ``h(x, y) -> float``, optional
        Estimate of the cost to ``goal`` used for every pushed neighbour; default the octile distance
        to ``goal``.  The start is pushed with the plain octile distance (as in the reference code;
        it is the only entry of the heap then, so its value never matters).
    avoid : ndarray of bool, shape (height, width), optional
        Cells never pushed (pruned).  The start is exempt.  Used by ds4 (truthful cells).

    Returns
    -------
    path : list of (x, y)
        ``start`` … ``goal`` inclusive; ``[start]`` when ``start == goal``.
    cost : float
        The accumulated ``g`` of ``goal`` (sum of the step costs in path order).

    Raises
    ------
    InvalidProblemError
        ``start`` or ``goal`` out of bounds or blocked, or a heuristic/avoid array of the wrong shape.
    PlanningError
        No path (the goal is unreachable, or every route is pruned by ``avoid``).

    Examples
    --------
    >>> from dpp import GridMap
    >>> path, cost = astar_path(GridMap.from_string("...\\n...\\n..."), (0, 0), (2, 1), 1.414)
    >>> path, round(cost, 3)
    ([(0, 0), (1, 0), (2, 1)], 2.414)
    """
    s = _check_cell(grid, start, "start")
    t = _check_cell(grid, goal, "goal")
    costs = move_costs(diagonal_cost).tolist()
    w = grid.width
    if heuristic is None:
        hflat = octile_field(grid, t, diagonal_cost).ravel().tolist()
        hfun = None
    elif callable(heuristic):
        hflat, hfun = None, heuristic
    else:
        h = np.asarray(heuristic, dtype=np.float64)
        if h.shape != grid.shape:
            raise InvalidProblemError(f"A* heuristic must have the map's shape {grid.shape}, got {h.shape}")
        hflat, hfun = h.ravel().tolist(), None
    pruned: list | None = None
    if avoid is not None:
        av = np.asarray(avoid, dtype=bool)
        if av.shape != grid.shape:
            raise InvalidProblemError(f"A* avoid mask must have the map's shape {grid.shape}, got {av.shape}")
        pruned = av.ravel().tolist()
    nbr = _graph(grid)
    ti = t[1] * w + t[0]
    closed: dict[int, int] = {}  # flat cell -> flat parent (-1 for the start)
    heap: list = [(octile(s, t, diagonal_cost), 0.0, s[0], s[1], -1, -1)]
    while heap:
        f, g, x, y, px, py = heappop(heap)
        i = y * w + x
        if i in closed:
            continue
        closed[i] = -1 if px < 0 else py * w + px
        if i == ti:
            path = [i]
            while closed[path[-1]] >= 0:
                path.append(closed[path[-1]])
            path.reverse()
            return [(j % w, j // w) for j in path], g
        row = nbr[i]
        for a in range(8):
            j = row[a]
            if j < 0 or j in closed or (pruned is not None and pruned[j]):
                continue
            jy, jx = divmod(j, w)
            ng = g + costs[a]
            hj = hflat[j] if hfun is None else float(hfun(jx, jy))
            heappush(heap, (ng + hj, ng, jx, jy, x, y))
    why = " (every route crosses a pruned cell)" if pruned is not None else ""
    raise PlanningError(f"A*: no path from {s} to {t} on map {grid.name!r}{why}")
