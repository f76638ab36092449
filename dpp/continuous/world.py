"""The continuous world: a MovingAI map read as closed unit obstacle squares in the plane.

Conventions (those of Lewis & Miller's continuous navigation domain, ``gym_navigation_2d``)
-----------------------------------------------------------------------------------------
* A point is ``(x, y)`` in map units; ``x`` grows rightward, ``y`` downward (the grid's rows), so cell
  ``(i, j)`` of the map is the square ``[i, i+1] x [j, j+1]`` and its centre is ``(i + 0.5, j + 0.5)``.
* Every blocked cell (``T``, ``@``, ``O``) is a **closed** square; outside the map ``(0, W) x (0, H)``
  is blocked; free space is the open rest.  Water is free here (the continuous domain has no terrain).
* A step is a straight segment; it is legal when the closed segment touches no obstacle.  Touching
  is exact: a segment through the shared corner of two diagonal obstacle cells is blocked (the gap is
  closed, like the grid's no-corner-cutting rule), and so is one that slides along an obstacle's side.
  Lewis & Miller test the landing point only, so their steps clip corners and hop diagonal gaps.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..errors import InvalidProblemError
from ..grid import BLOCKED, GridMap
from . import _kernels as K

__all__ = ["OccupancyWorld", "CORNER_OFFSETS"]

#: How far a visibility-graph node sits from its obstacle corner, per side: ``(+x, -x, +y, -y)``
#: (map units).  A hair into free space, so that paths around the corner are free; four distinct
#: values so that no segment between two nodes passes exactly through a lattice point (with one
#: value the segment between nodes of opposite corners would, e.g. ``(1+e, 1+e) -> (3-e, -1-e)``
#: through ``(2, 0)``; a float decision there would be a coin toss).  Each bend of a path around a
#: corner is at most ~2e-6 longer than the infimum.
CORNER_OFFSETS = (1.000e-6, 1.213e-6, 1.107e-6, 1.331e-6)


def _as_points(points, what: str = "points") -> np.ndarray:
    p = np.asarray(points, dtype=np.float64)
    if p.ndim == 1:
        p = p.reshape(1, -1)
    if p.ndim != 2 or p.shape[1] != 2:
        raise InvalidProblemError(f"{what} must be (x, y) pairs, shape (n, 2); got shape {np.shape(points)}")
    if not np.all(np.isfinite(p)):
        raise InvalidProblemError(f"{what} must be finite numbers; got {points!r}")
    return np.ascontiguousarray(p)


@dataclass(frozen=True, eq=False)
class OccupancyWorld:
    """Closed unit obstacle squares from a grid map (see the module docstring).

    Parameters
    ----------
    grid : GridMap
        The map; its blocked cells are the obstacles.

    Examples
    --------
    >>> from dpp import GridMap
    >>> w = OccupancyWorld(GridMap.from_string("....\\n.T..\\n..T.\\n...."))
    >>> w.segment_free((0.5, 0.5), (3.5, 0.5)), w.segment_free((0.5, 0.5), (3.5, 3.5))
    (True, False)
    >>> w.segment_free((2.5, 1.5), (1.5, 2.5))  # through the shared corner (2, 2): the gap is closed
    False
    """

    grid: GridMap

    @property
    def name(self) -> str:
        return self.grid.name

    @property
    def width(self) -> int:
        return self.grid.width

    @property
    def height(self) -> int:
        return self.grid.height

    @cached_property
    def blocked(self) -> np.ndarray:
        """``blocked[j, i]``: cell ``(i, j)`` is an obstacle square, bool (H, W)."""
        b = np.ascontiguousarray(self.grid.terrain == BLOCKED)
        b.setflags(write=False)
        return b

    # -- collision ----------------------------------------------------------------------------
    def point_free(self, point) -> bool:
        """True when the point lies in free space (not on or in an obstacle, strictly inside the map)."""
        (x, y), = _as_points(point, "point")
        return bool(K.segment_free(self.blocked, x, y, x, y))

    def points_free(self, points) -> np.ndarray:
        """:meth:`point_free` of every point, bool (n,)."""
        p = _as_points(points)
        out = np.empty(p.shape[0], dtype=np.bool_)
        K.segments_free(self.blocked, p, p, out)
        return out

    def segment_free(self, p, q) -> bool:
        """True when the closed segment ``p -> q`` touches no obstacle and stays inside the map."""
        (px, py), = _as_points(p, "p")
        (qx, qy), = _as_points(q, "q")
        return bool(K.segment_free(self.blocked, px, py, qx, qy))

    def segments_free(self, p, q) -> np.ndarray:
        """:meth:`segment_free` of every pair ``p[k] -> q[k]``, bool (n,) (``p``, ``q``: (n, 2))."""
        a, b = _as_points(p, "p"), _as_points(q, "q")
        if a.shape != b.shape:
            raise InvalidProblemError(f"p and q must have the same shape, got {a.shape} and {b.shape}")
        out = np.empty(a.shape[0], dtype=np.bool_)
        K.segments_free(self.blocked, a, b, out)
        return out

    # -- corners ------------------------------------------------------------------------------
    @cached_property
    def corners(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The convex obstacle corners: ``(nodes, lattice, quadrants)``.

        A lattice point is a convex corner when exactly one of its four cells is blocked (outside
        counts as blocked, so the map's border gives none): only there can a shortest path bend.

        Returns
        -------
        nodes : float64 (n, 2)
            The corner moved a hair (:data:`CORNER_OFFSETS`) diagonally away from its blocked cell.
        lattice : int64 (n, 2)
            The corner ``(x, y)``.
        quadrants : int64 (n, 2)
            ``(sx, sy)`` in {-1, +1}: the blocked cell lies toward ``(sx, sy)`` from the corner.
        """
        b = self.blocked
        h, w = b.shape
        pad = np.ones((h + 2, w + 2), dtype=bool)
        pad[1:-1, 1:-1] = b
        # lattice point (x, y) meets cells (x-1, y-1), (x, y-1), (x-1, y), (x, y) = pad[y:y+2, x:x+2]
        nw, ne = pad[0 : h + 1, 0 : w + 1], pad[0 : h + 1, 1 : w + 2]
        sw, se = pad[1 : h + 2, 0 : w + 1], pad[1 : h + 2, 1 : w + 2]
        count = nw.astype(np.int8) + ne + sw + se
        ys, xs = np.nonzero(count == 1)
        sx = np.where(nw[ys, xs] | sw[ys, xs], -1, 1)
        sy = np.where(nw[ys, xs] | ne[ys, xs], -1, 1)
        ex_pos, ex_neg, ey_pos, ey_neg = CORNER_OFFSETS
        nodes = np.stack(
            [xs + np.where(sx < 0, ex_pos, -ex_neg), ys + np.where(sy < 0, ey_pos, -ey_neg)], axis=1
        ).astype(np.float64)
        lattice = np.stack([xs, ys], axis=1).astype(np.int64)
        quadrants = np.stack([sx, sy], axis=1).astype(np.int64)
        for a in (nodes, lattice, quadrants):
            a.setflags(write=False)
        return np.ascontiguousarray(nodes), np.ascontiguousarray(lattice), np.ascontiguousarray(quadrants)

    def __repr__(self) -> str:
        return f"OccupancyWorld(map={self.name!r}, width={self.width}, height={self.height})"
