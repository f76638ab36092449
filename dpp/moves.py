"""Grid moves: the 8-connected action set in the reference order, and their costs.

Conventions (shared by every module of the project)
---------------------------------------------------
* A cell is ``(x, y)`` = ``(column, row)``; ``(0, 0)`` is the top-left cell, ``y`` grows downward.
* Actions are indices into :data:`MOVES`, the order used by the original AM code:
  ``NW N NE E SE S SW W``.
* A straight move costs 1, a diagonal move ``diagonal_cost`` (default sqrt(2); 1.414 reproduces the
  ``drl.GR`` optimal costs).  Without corner cutting a diagonal move needs both orthogonal neighbours
  passable.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "MOVES",
    "MOVE_NAMES",
    "DIAGONAL",
    "SQRT2",
    "move_costs",
    "action_between",
    "octile_distance",
]

#: (dx, dy) of the 8 actions, reference order NW N NE E SE S SW W.  Shape (8, 2), int64.
MOVES: np.ndarray = np.array(
    [[-1, -1], [0, -1], [1, -1], [1, 0], [1, 1], [0, 1], [-1, 1], [-1, 0]], dtype=np.int64
)
MOVES.setflags(write=False)
MOVE_NAMES: tuple[str, ...] = ("NW", "N", "NE", "E", "SE", "S", "SW", "W")
#: Boolean mask of the diagonal actions, shape (8,).
DIAGONAL: np.ndarray = (MOVES[:, 0] != 0) & (MOVES[:, 1] != 0)
DIAGONAL.setflags(write=False)
SQRT2: float = math.sqrt(2.0)

_ACTION_OF = {(int(dx), int(dy)): a for a, (dx, dy) in enumerate(MOVES)}


def move_costs(diagonal_cost: float = SQRT2) -> np.ndarray:
    """Cost of each action, shape (8,), float64: 1 straight, ``diagonal_cost`` diagonal."""
    c = float(diagonal_cost)
    if not math.isfinite(c) or c <= 0:
        raise ValueError(f"diagonal_cost must be a positive finite number, got {diagonal_cost!r}")
    return np.where(DIAGONAL, c, 1.0).astype(np.float64)


def action_between(a: tuple[int, int], b: tuple[int, int]) -> int:
    """Index of the action moving from cell ``a`` to the adjacent cell ``b``.

    Raises
    ------
    ValueError
        If ``b`` is not one of the 8 neighbours of ``a``.
    """
    key = (int(b[0]) - int(a[0]), int(b[1]) - int(a[1]))
    try:
        return _ACTION_OF[key]
    except KeyError:
        raise ValueError(f"cells {tuple(a)} and {tuple(b)} are not 8-neighbours") from None


def octile_distance(a, b, diagonal_cost: float = SQRT2) -> float:
    """Octile distance between two cells (the obstacle-free cost with these moves)."""
    dx, dy = abs(int(a[0]) - int(b[0])), abs(int(a[1]) - int(b[1]))
    return max(dx, dy) + (diagonal_cost - 1.0) * min(dx, dy)
