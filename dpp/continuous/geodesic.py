"""Exact geodesic cost-to-go in the continuous world: a visibility graph and one Dijkstra per goal.

In a plane with polygonal obstacles a shortest path is a polyline that bends only at convex obstacle
corners (Lozano-Pérez & Wesley, 1979).  So

* the nodes are the convex corners of the obstacle squares (:attr:`OccupancyWorld.corners`), each
  offset a hair into free space;
* an edge joins two nodes when the segment between them is free (the full visibility graph: the
  reduced one, tangent edges only, holds every shortest path's bends but not every node's distance);
* the goals join the graph by their free segments to the nodes, and one Dijkstra per goal
  (``scipy.sparse.csgraph.dijkstra``) gives ``D_g(v)`` at every node;
* a point query is ``d_g(p) = |p - g|`` when the goal is visible from ``p``, else
  ``min over visible nodes v of |p - v| + D_g(v)``.

The cost-to-go is the length of the shortest free path through the offset nodes, which exceeds the
infimum over open free space by at most ~2e-6 per bend (:data:`~dpp.continuous.world.CORNER_OFFSETS`).
It is exact otherwise: not a raster approximation (fast marching overestimates by 0.1–0.6 % on
these maps).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..errors import InvalidProblemError
from . import _kernels as K
from .world import OccupancyWorld, _as_points

__all__ = ["VisibilityGraph", "GeodesicCostToGo", "visibility_graph"]


@dataclass(frozen=True, eq=False)
class VisibilityGraph:
    """The reduced visibility graph of a world's convex corners.

    Attributes
    ----------
    world : OccupancyWorld
    nodes : ndarray of float64, shape (n, 2)
        Offset corner positions.
    edges : ndarray of int64, shape (m, 2)
        Each undirected edge once.
    weights : ndarray of float64, shape (m,)
        Euclidean edge lengths.
    """

    world: OccupancyWorld
    nodes: np.ndarray
    edges: np.ndarray
    weights: np.ndarray

    @classmethod
    def build(cls, world: OccupancyWorld, tangent_only: bool = False) -> "VisibilityGraph":
        """Test every pair of nodes (``tangent_only``: only the pairs tangent at both corners, the
        reduced graph; its distances are exact only at nodes where shortest paths bend, so the
        default is the full graph, which makes ``D_g`` exact at every node for a few ms more)."""
        nodes, lattice, quadrants = world.corners
        rows, cols, wts = K.visibility_edges(world.blocked, nodes, lattice, quadrants, bool(tangent_only))
        edges = np.stack([rows, cols], axis=1)
        for a in (edges, wts):
            a.setflags(write=False)
        return cls(world, nodes, edges, wts)

    @property
    def n_nodes(self) -> int:
        return int(self.nodes.shape[0])

    def cost_to_go(self, goals) -> "GeodesicCostToGo":
        """The exact cost-to-go to each of ``goals`` (free points, (G, 2)).

        Raises
        ------
        InvalidProblemError
            A goal that is not a free point.
        """
        g = _as_points(goals, "goals")
        free = self.world.points_free(g)
        if not free.all():
            i = int(np.flatnonzero(~free)[0])
            raise InvalidProblemError(
                f"goal {i} {tuple(float(v) for v in g[i])} is not in free space of map {self.world.name!r} "
                f"(on or inside an obstacle square, or on the border); move it into a free cell"
            )
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import dijkstra

        n, G = self.n_nodes, g.shape[0]
        goal_edges = K.point_node_edges(self.world.blocked, self.nodes, g)  # (G, n)
        node_dist = np.empty((G, n))
        nxt = np.empty((G, n), dtype=np.int64)
        for k in range(G):  # one Dijkstra per goal, on the corners and that goal alone
            vi = np.flatnonzero(goal_edges[k])
            rows = np.concatenate([self.edges[:, 0], np.full(vi.size, n)])
            cols = np.concatenate([self.edges[:, 1], vi])
            wts = np.concatenate([self.weights, np.hypot(*(self.nodes[vi] - g[k]).T)])
            graph = coo_matrix((wts, (rows, cols)), shape=(n + 1, n + 1)).tocsr()
            dist, pred = dijkstra(graph, directed=False, indices=n, return_predecessors=True)
            node_dist[k] = dist[:n]
            # pred[v] is the node before v on the path from the goal: the next waypoint from v toward
            # it (index n: the goal itself, written -1; unreachable: -2)
            nxt[k] = np.where(pred[:n] == n, -1, pred[:n])
            nxt[k, ~np.isfinite(dist[:n])] = -2
        for a in (node_dist, nxt):
            a.setflags(write=False)
        return GeodesicCostToGo(self, g.copy(), node_dist, nxt)


@dataclass(frozen=True, eq=False)
class GeodesicCostToGo:
    """Exact shortest-path distance from any free point to each of a set of goals.

    Attributes
    ----------
    graph : VisibilityGraph
    goals : ndarray of float64, shape (G, 2)
    node_dist : ndarray of float64, shape (G, n)
        ``D_g(v)``: geodesic distance from node ``v`` to goal ``g`` (``inf`` if unreachable).
    next_node : ndarray of int64, shape (G, n)
        The next waypoint from node ``v`` toward goal ``g``: a node index, -1 for the goal itself,
        -2 if unreachable.

    Examples
    --------
    >>> from dpp import GridMap
    >>> from dpp.continuous import OccupancyWorld, visibility_graph
    >>> w = OccupancyWorld(GridMap.from_string(".....\\n..T..\\n....."))
    >>> f = visibility_graph(w).cost_to_go([(4.5, 1.5)])
    >>> round(float(f.distance([(0.5, 1.5)])[0, 0]), 4)  # over the block: 2 * sqrt(1.5**2 + 0.5**2) + 1
    4.1623
    """

    graph: VisibilityGraph
    goals: np.ndarray
    node_dist: np.ndarray
    next_node: np.ndarray

    @property
    def world(self) -> OccupancyWorld:
        return self.graph.world

    @property
    def n_goals(self) -> int:
        return int(self.goals.shape[0])

    def _query(self, points, check: bool = True, goals=None) -> tuple[np.ndarray, np.ndarray]:
        """``(d, first)`` for ``points`` and the goal indices ``goals`` (default all): (n, G') each."""
        p = _as_points(points)
        free = self.world.points_free(p) if check else None
        if check and not free.all():
            i = int(np.flatnonzero(~free)[0])
            raise InvalidProblemError(
                f"point {i} {tuple(float(v) for v in p[i])} is not in free space of map {self.world.name!r}; "
                f"the cost-to-go is defined on free points only"
            )
        node_dist, goal_pts = self.node_dist, self.goals
        if goals is not None:
            sel = np.asarray(goals, dtype=np.int64).reshape(-1)
            node_dist, goal_pts = np.ascontiguousarray(node_dist[sel]), np.ascontiguousarray(goal_pts[sel])
        out = np.empty((p.shape[0], goal_pts.shape[0]))
        first = np.empty((p.shape[0], goal_pts.shape[0]), dtype=np.int64)
        _, lattice, quadrants = self.world.corners
        K.cost_to_go_points(self.world.blocked, self.graph.nodes, lattice, quadrants, node_dist, goal_pts, p, out, first)
        return out, first

    def distance(self, points, goals=None) -> np.ndarray:
        """``d_g(p)`` for every point and goal, shape (n, G), float64 (``inf``: unreachable); with
        ``goals`` (indices) only those goals' columns, in that order.

        Raises
        ------
        InvalidProblemError
            A point that is not free.
        """
        if goals is not None:
            sel = np.asarray(goals).reshape(-1)
            if sel.size and (sel.min() < 0 or sel.max() >= self.n_goals):
                raise InvalidProblemError(f"goal indices must be in [0, {self.n_goals - 1}], got {goals!r}")
        return self._query(points, goals=goals)[0]

    def __call__(self, points) -> np.ndarray:
        return self.distance(points)

    def shortest_path(self, point, goal: int) -> np.ndarray:
        """The shortest polyline from ``point`` to goal ``goal``: its vertices, (k, 2), both ends included.

        Raises
        ------
        InvalidProblemError
            ``point`` not free, a bad goal index, or the goal unreachable from ``point``.
        """
        g = int(goal)
        if not 0 <= g < self.n_goals:
            raise InvalidProblemError(f"goal index {goal} out of range [0, {self.n_goals - 1}]")
        p = _as_points(point, "point")
        d, first = self._query(p)
        if not np.isfinite(d[0, g]):
            raise InvalidProblemError(f"goal {g} {tuple(self.goals[g])} cannot be reached from {tuple(p[0])}")
        out = [p[0]]
        v = int(first[0, g])
        while v >= 0:
            out.append(self.graph.nodes[v])
            v = int(self.next_node[g, v])
        out.append(self.goals[g])
        path = np.array(out)
        keep = np.concatenate([[True], np.hypot(*np.diff(path, axis=0).T) > 1e-12])
        keep[-1] = True
        return path[keep] if keep.sum() >= 2 else path[[0, -1]]

    def waypoints(self, point) -> np.ndarray:
        """The first vertex after ``point`` on its shortest path to every goal, (G, 2), one query.

        As :meth:`first_waypoint` for all goals at once (``nan`` rows for unreachable goals).
        """
        p = _as_points(point, "point")
        _, first = self._query(p)
        out = np.full((self.n_goals, 2), np.nan)
        for g in range(self.n_goals):
            v = int(first[0, g])
            while v >= 0 and np.hypot(*(self.graph.nodes[v] - p[0])) <= 1e-9:
                v = int(self.next_node[g, v])
            if v == -1:
                out[g] = self.goals[g]
            elif v >= 0:
                out[g] = self.graph.nodes[v]
        return out

    def first_waypoint(self, points, goal: int) -> np.ndarray:
        """The first vertex after each point on its shortest path to goal ``goal``, (n, 2).

        A point within 1e-9 of its first node (it stands on the corner) gets the node after it.
        """
        p = _as_points(points)
        d, first = self._query(p)
        g = int(goal)
        out = np.empty_like(p)
        for k in range(p.shape[0]):
            v = int(first[k, g])
            if v == -2:
                raise InvalidProblemError(f"goal {g} cannot be reached from {tuple(p[k])}")
            while v >= 0 and np.hypot(*(self.graph.nodes[v] - p[k])) <= 1e-9:
                v = int(self.next_node[g, v])
            out[k] = self.goals[g] if v == -1 else self.graph.nodes[v]
        return out


def visibility_graph(world: OccupancyWorld) -> VisibilityGraph:
    """The world's visibility graph, built once per world and cached on it."""
    cache = world.__dict__
    vg = cache.get("_visibility_graph")
    if vg is None:
        vg = VisibilityGraph.build(world)
        cache["_visibility_graph"] = vg
    return vg
