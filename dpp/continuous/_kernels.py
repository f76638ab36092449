"""Numba kernels of the continuous world.  Internal: validate inputs before calling (no bounds checks).

Geometry shared by every kernel
-------------------------------
* ``blocked[j, i]`` (bool, (H, W)): cell ``(i, j)`` is the closed unit square ``[i, i+1] x [j, j+1]``.
  Everything outside the open box ``(0, W) x (0, H)`` is blocked too, so free space is open.
* A closed segment ``p -> q`` is free when it touches no blocked square and stays inside the open box.
  Touching counts: a segment through the shared corner of two diagonal obstacle cells, or sliding along
  an obstacle's side, is blocked (the grid's no-corner-cutting rule).
* The cells a segment touches are enumerated column strip by column strip: in strip ``[i, i+1]`` the
  segment's ``y`` runs over a closed interval ``[y_lo, y_hi]``, which touches rows
  ``ceil(y_lo) - 1 .. floor(y_hi)``.  The interpolation multiplies before it divides, so a segment
  between points with half-integer coordinates meets the lattice lines exactly.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def segment_free(blocked, px, py, qx, qy):
    """True when the closed segment p -> q touches no blocked cell and stays in the open box."""
    h, w = blocked.shape
    xmin = min(px, qx)
    xmax = max(px, qx)
    ymin = min(py, qy)
    ymax = max(py, qy)
    if xmin <= 0.0 or ymin <= 0.0 or xmax >= w or ymax >= h:
        return False
    i0 = int(math.ceil(xmin)) - 1
    i1 = int(math.floor(xmax))
    if i0 < 0:
        i0 = 0
    if i1 > w - 1:
        i1 = w - 1
    dx = qx - px
    dy = qy - py
    # walk the columns from p's end: a segment blocked near its start (the usual case for queries
    # from one point to many nodes) is refused after a few cells
    backward = px > qx
    for r in range(i1 - i0 + 1):
        i = i1 - r if backward else i0 + r
        if dx == 0.0:
            ylo = ymin
            yhi = ymax
        else:
            xa = max(float(i), xmin)
            xb = min(float(i + 1), xmax)
            ya = py + ((xa - px) * dy) / dx
            yb = py + ((xb - px) * dy) / dx
            ylo = min(ya, yb)
            yhi = max(ya, yb)
            # the interpolation may overshoot the segment's own range by an ulp
            if ylo < ymin:
                ylo = ymin
            if yhi > ymax:
                yhi = ymax
        j0 = int(math.ceil(ylo)) - 1
        j1 = int(math.floor(yhi))
        if j0 < 0:
            j0 = 0
        if j1 > h - 1:
            j1 = h - 1
        up = py > qy
        for s in range(j1 - j0 + 1):
            j = j1 - s if up else j0 + s
            if blocked[j, i]:
                return False
    return True


@njit(cache=True)
def segments_free(blocked, p, q, out):
    """``out[k] = segment_free(p[k] -> q[k])`` for (n, 2) arrays ``p``, ``q``."""
    for k in range(p.shape[0]):
        out[k] = segment_free(blocked, p[k, 0], p[k, 1], q[k, 0], q[k, 1])


@njit(cache=True)
def visibility_edges(blocked, nodes, corners, quadrants, tangent_only):
    """Edges of the visibility graph among the corner nodes.

    Parameters
    ----------
    nodes : float64 (n, 2)
        Node positions (corners offset a hair into free space).
    corners : int64 (n, 2)
        The lattice corner of each node.
    quadrants : int64 (n, 2)
        ``(sx, sy)``: the corner's one blocked cell lies in direction ``(sx, sy)``.

    Returns
    -------
    (rows, cols, weights)
        Each undirected edge once (``rows < cols``): the segment between the nodes is free and, with
        ``tangent_only``, tangent at both ends (the line through the corner does not cross its blocked
        cell: ``dx dy sx sy <= 0`` for the integer corner-to-corner direction).
    """
    n = nodes.shape[0]
    cap = 1024
    rows = np.empty(cap, np.int64)
    cols = np.empty(cap, np.int64)
    wts = np.empty(cap, np.float64)
    m = 0
    for a in range(n):
        for b in range(a + 1, n):
            dx = corners[b, 0] - corners[a, 0]
            dy = corners[b, 1] - corners[a, 1]
            if tangent_only:
                if dx * dy * quadrants[a, 0] * quadrants[a, 1] > 0:
                    continue
                if dx * dy * quadrants[b, 0] * quadrants[b, 1] > 0:
                    continue
            if not segment_free(blocked, nodes[a, 0], nodes[a, 1], nodes[b, 0], nodes[b, 1]):
                continue
            if m == cap:
                cap *= 2
                r2 = np.empty(cap, np.int64)
                c2 = np.empty(cap, np.int64)
                w2 = np.empty(cap, np.float64)
                r2[:m] = rows[:m]
                c2[:m] = cols[:m]
                w2[:m] = wts[:m]
                rows, cols, wts = r2, c2, w2
            rows[m] = a
            cols[m] = b
            wts[m] = math.hypot(nodes[b, 0] - nodes[a, 0], nodes[b, 1] - nodes[a, 1])
            m += 1
    return rows[:m], cols[:m], wts[:m]


@njit(cache=True)
def point_node_edges(blocked, nodes, points):
    """Visibility from free points to the corner nodes: a bool (m, n) mask of free segments."""
    n = nodes.shape[0]
    out = np.zeros((points.shape[0], n), dtype=np.bool_)
    for k in range(points.shape[0]):
        for v in range(n):
            out[k, v] = segment_free(blocked, points[k, 0], points[k, 1], nodes[v, 0], nodes[v, 1])
    return out


#: Candidates tried by linear minimum search before :func:`_query_one` sorts the rest.
_LINEAR_TRIES = 32


@njit(cache=True)
def _prepare_point(nodes, lattice, quadrants, px, py, vis, dpv):
    """The goal-independent part of the queries from ``p``: ``dpv[v] = |p - v|`` for the candidate nodes
    (``inf`` for the excluded ones, see :func:`_query_one`), and the visibility cache ``vis`` reset."""
    for v in range(nodes.shape[0]):
        vis[v] = -1
        if (lattice[v, 0] - px) * (lattice[v, 1] - py) * quadrants[v, 0] * quadrants[v, 1] > 0.0:
            dpv[v] = np.inf
        else:
            dpv[v] = math.hypot(nodes[v, 0] - px, nodes[v, 1] - py)


@njit(cache=True)
def _query_one(blocked, nodes, node_dist, g, px, py, gx, gy, vis, dpv, vals):
    """d_g(p) and the first waypoint index (-1: the goal itself, -2: unreachable).

    Only nodes the segment from p reaches tangentially are candidates: the first vertex of a shortest
    path is a bend, and a path that arrives at a corner heading into its obstacle's quadrant (or from
    it) cannot bend there (the turn could be cut short in free space).  The test uses the exact
    lattice corner, not the offset node: ``(cx - px)(cy - py) sx sy > 0`` is skipped
    (:func:`_prepare_point` sets ``dpv`` to ``inf`` there).

    Candidates are tried in increasing order of the bound ``|p - v| + D_g(v)``; the first visible one
    is the minimum.  ``vis`` caches visibility across the goals of one point (a node found hidden is
    skipped for every later goal).  The first few candidates come from a linear minimum search (the
    first or second is usually visible), the rest from one stable sort; ties go to the lowest node
    index in both, so the first waypoint does not depend on which branch finds it.
    """
    if segment_free(blocked, px, py, gx, gy):
        return math.hypot(gx - px, gy - py), -1
    n = nodes.shape[0]
    for _ in range(_LINEAR_TRIES):
        v = -1
        best = np.inf
        for u in range(n):
            if vis[u] != 0:
                x = dpv[u] + node_dist[g, u]
                if x < best:
                    best = x
                    v = u
        if v < 0:
            return np.inf, -2
        if vis[v] < 0:
            vis[v] = 1 if segment_free(blocked, px, py, nodes[v, 0], nodes[v, 1]) else 0
        if vis[v] == 1:
            return best, v
    for u in range(n):
        vals[u] = np.inf if vis[u] == 0 else dpv[u] + node_dist[g, u]
    order = np.argsort(vals, kind="mergesort")
    for r in range(n):
        v = order[r]
        if vals[v] == np.inf:
            break
        if vis[v] < 0:
            vis[v] = 1 if segment_free(blocked, px, py, nodes[v, 0], nodes[v, 1]) else 0
        if vis[v] == 1:
            return vals[v], v
    return np.inf, -2


@njit(cache=True)
def cost_to_go_points(blocked, nodes, lattice, quadrants, node_dist, goals, points, out, first):
    """``out[k, g] = d_g(points[k])`` and ``first[k, g]`` its first waypoint (see :func:`_query_one`).

    ``d_g(p) = |p - g|`` when the goal is visible, else ``min_v |p - v| + D_g(v)`` over the visible
    nodes: candidates are tried in increasing order of the bound ``|p - v| + D_g(v)``; the first
    visible one is the minimum.  Visibility is cached across the goals of one point.
    """
    n = nodes.shape[0]
    vis = np.empty(n, np.int8)
    vals = np.empty(n, np.float64)
    dpv = np.empty(n, np.float64)
    for k in range(points.shape[0]):
        _prepare_point(nodes, lattice, quadrants, points[k, 0], points[k, 1], vis, dpv)
        for g in range(goals.shape[0]):
            d, f = _query_one(blocked, nodes, node_dist, g, points[k, 0], points[k, 1], goals[g, 0], goals[g, 1], vis,
                              dpv, vals)
            out[k, g] = d
            first[k, g] = f
