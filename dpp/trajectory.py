"""Trajectories: a walk on the grid as cells and actions."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import InvalidTrajectoryError
from .grid import GridMap
from .moves import MOVES, SQRT2, move_costs

__all__ = ["Trajectory"]

_ACTION_TABLE = np.full((3, 3), -1, dtype=np.int64)
for _a, (_dx, _dy) in enumerate(MOVES):
    _ACTION_TABLE[_dy + 1, _dx + 1] = _a


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A walk ``s_0, a_0, s_1, ..., s_T``.

    Attributes
    ----------
    cells : ndarray of int64, shape (T + 1, 2)
        ``(x, y)`` of every visited cell, start included.
    actions : ndarray of int64, shape (T,)
        Action index (into :data:`dpp.moves.MOVES`) of every step.
    info : dict
        Free-form facts from the producer (e.g. ``{"truncated": True}``).
    """

    cells: np.ndarray
    actions: np.ndarray
    info: dict = field(default_factory=dict)

    #: The key of the vertices in records (``{"cells": [[x, y], ...]}``).
    RECORD_KEY = "cells"
    #: Whether the vertices are in map units (True) or in cell coordinates (False): here cell coordinates (a cell's centre at its integer coordinates).
    MAP_UNITS = False
    #: The dtype the vertices are stored in (observer files): the narrowest that holds them exactly.
    STORE_DTYPE = np.int32

    @classmethod
    def from_cells(cls, cells, info: dict | None = None) -> "Trajectory":
        """Build from a sequence of ``(x, y)`` cells; consecutive cells must be 8-neighbours.

        Raises
        ------
        InvalidTrajectoryError
            If the sequence is empty, not (n, 2), or two consecutive cells are not neighbours.
        """
        raw = np.asarray(cells)
        if raw.dtype.kind not in "iu" and not (raw.dtype.kind == "f" and np.all(np.mod(raw, 1) == 0)):
            raise InvalidTrajectoryError("cells must be integer (x, y) pairs; got non-integer coordinates")
        c = raw.astype(np.int64)
        if c.ndim != 2 or c.shape[1] != 2 or c.shape[0] < 1:
            raise InvalidTrajectoryError(f"cells must be a non-empty (n, 2) array of (x, y), got shape {c.shape}")
        step = np.diff(c, axis=0)
        if step.size and (np.abs(step).max() > 1 or np.any(np.all(step == 0, axis=1))):
            bad = int(np.flatnonzero((np.abs(step).max(axis=1) > 1) | np.all(step == 0, axis=1))[0])
            raise InvalidTrajectoryError(
                f"cells {tuple(int(v) for v in c[bad])} -> {tuple(int(v) for v in c[bad + 1])} (step {bad}) are not "
                f"8-neighbours; a trajectory moves one cell per step"
            )
        actions = _ACTION_TABLE[step[:, 1] + 1, step[:, 0] + 1] if step.size else np.empty(0, np.int64)
        c.setflags(write=False)
        actions.setflags(write=False)
        return cls(c, actions, dict(info or {}))

    @classmethod
    def from_flat(cls, grid: GridMap, flat, info: dict | None = None) -> "Trajectory":
        """Build from flat cell indices ``y * width + x``."""
        f = np.asarray(flat, dtype=np.int64)
        return cls.from_cells(np.stack([f % grid.width, f // grid.width], axis=1), info)

    @classmethod
    def from_vertices(cls, vertices, info: dict | None = None) -> "Trajectory":
        """Build from :attr:`vertices` (the domain interface's name for :meth:`from_cells`)."""
        return cls.from_cells(vertices, info)

    def __len__(self) -> int:
        """Number of steps T."""
        return int(self.actions.shape[0])

    @property
    def vertices(self) -> np.ndarray:
        """The visited positions as stored: the cells, int64 (T + 1, 2)."""
        return self.cells

    def positions(self) -> np.ndarray:
        """The visited positions in cell coordinates (a cell's centre at its integer coordinates),
        float64 (T + 1, 2): what drawings and figures plot."""
        return self.cells.astype(np.float64)

    def visited_cells(self, width: int, height: int) -> np.ndarray:
        """The map cell of every position, int64 (T + 1, 2) (for visit counts)."""
        return np.asarray(self.cells, dtype=np.int64)

    def arc_length(self) -> np.ndarray:
        """Euclidean length walked after every prefix, float (T + 1,) (0 at the start)."""
        out = np.zeros(len(self) + 1)
        if len(self):
            np.cumsum(np.hypot(*np.diff(self.cells, axis=0).T.astype(np.float64)), out=out[1:])
        return out

    @property
    def start(self) -> tuple[int, int]:
        return (int(self.cells[0, 0]), int(self.cells[0, 1]))

    @property
    def end(self) -> tuple[int, int]:
        return (int(self.cells[-1, 0]), int(self.cells[-1, 1]))

    def flat(self, grid: GridMap) -> np.ndarray:
        """Flat cell indices, shape (T + 1,)."""
        return self.cells[:, 1] * grid.width + self.cells[:, 0]

    def cost(self, diagonal_cost: float = SQRT2) -> float:
        """Path cost: straight steps cost 1, diagonal steps ``diagonal_cost``."""
        return float(move_costs(diagonal_cost)[self.actions].sum())

    def prefix(self, steps: int) -> "Trajectory":
        """The first ``steps`` moves (``steps + 1`` cells)."""
        steps = max(0, min(int(steps), len(self)))
        return Trajectory(self.cells[: steps + 1], self.actions[:steps], dict(self.info))

    def with_info(self, info: dict | None = None) -> "Trajectory":
        """The same walk with ``info`` of its own (a copy of the dict; the cells and actions are shared)."""
        return Trajectory(self.cells, self.actions, dict(info or {}))

    def invalid_reason(self, grid: GridMap, connectivity: int = 8, corner_cutting: bool = False) -> str | None:
        """Why this walk is illegal on ``grid`` (None when it is legal)."""
        x, y = self.cells[:, 0], self.cells[:, 1]
        inside = (x >= 0) & (x < grid.width) & (y >= 0) & (y < grid.height)
        if not inside.all():
            i = int(np.flatnonzero(~inside)[0])
            return f"cell {(int(x[i]), int(y[i]))} (index {i}) is outside the {grid.width} x {grid.height} map"
        free = grid.passable[y, x]
        if not free.all():
            i = int(np.flatnonzero(~free)[0])
            return f"cell {(int(x[i]), int(y[i]))} (index {i}) is blocked"
        nbr = grid.neighbours(connectivity, corner_cutting)
        flat = self.flat(grid)
        ok = nbr[flat[:-1], self.actions] == flat[1:]
        if not ok.all():
            i = int(np.flatnonzero(~ok)[0])
            return (
                f"move {i} from {tuple(int(v) for v in self.cells[i])} to {tuple(int(v) for v in self.cells[i + 1])} "
                f"is illegal (corner cut or water entered from land)"
            )
        return None

    def is_valid(self, grid: GridMap, connectivity: int = 8, corner_cutting: bool = False) -> bool:
        """True when every cell is in bounds and passable and every move legal."""
        return self.invalid_reason(grid, connectivity, corner_cutting) is None

    def validate(self, grid: GridMap, connectivity: int = 8, corner_cutting: bool = False) -> "Trajectory":
        """Return self, or raise :class:`InvalidTrajectoryError` naming the first illegal cell or move."""
        reason = self.invalid_reason(grid, connectivity, corner_cutting)
        if reason is not None:
            raise InvalidTrajectoryError(f"invalid trajectory on map {grid.name!r}: {reason}")
        return self

    def to_list(self) -> list[list[int]]:
        """Cells as a JSON-friendly list of ``[x, y]``."""
        return self.cells.tolist()

    def __repr__(self) -> str:
        return f"Trajectory(steps={len(self)}, start={self.start}, end={self.end})"
