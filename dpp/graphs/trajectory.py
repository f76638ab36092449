"""Walks on a graph: node sequences ``s_0, ..., s_T`` along out-edges."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import InvalidTrajectoryError
from .graph import RoadGraph

__all__ = ["GraphTrajectory"]


@dataclass(frozen=True, eq=False)
class GraphTrajectory:
    """A walk on a :class:`RoadGraph`.

    Attributes
    ----------
    vertices : ndarray of int64, shape (T + 1,)
        The node *indices* visited, start included (records store these under ``"nodes"``).
    graph : RoadGraph or None
        The graph walked on (None for a walk read back from a record without its problem: then
        :meth:`cost` and :attr:`nodes` need :meth:`on` first).
    info : dict
        Free-form facts from the producer (e.g. ``{"truncated": True}``).
    """

    vertices: np.ndarray
    graph: RoadGraph | None = None
    info: dict = field(default_factory=dict)

    #: The key of the vertices in records (``{"nodes": [i, ...]}``, node indices).
    RECORD_KEY = "nodes"
    #: Node indices are not map units.
    MAP_UNITS = False
    #: The dtype the vertices are stored in (observer files).
    STORE_DTYPE = np.int64

    def __post_init__(self) -> None:
        v = np.asarray(self.vertices)
        if v.ndim != 1 or v.size < 1 or v.dtype.kind not in "iu":
            raise InvalidTrajectoryError(f"a graph walk is a non-empty 1-d array of node indices, got {v.dtype} {v.shape}")
        object.__setattr__(self, "vertices", v.astype(np.int64, copy=False))

    @classmethod
    def from_vertices(cls, vertices, info: dict | None = None, graph: RoadGraph | None = None) -> "GraphTrajectory":
        """A walk from node indices (a record's ``"nodes"``)."""
        return cls(np.asarray(vertices, dtype=np.int64).reshape(-1), graph, dict(info or {}))

    @classmethod
    def from_nodes(cls, graph: RoadGraph, nodes, info: dict | None = None) -> "GraphTrajectory":
        """A walk from the graph's own node ids, checked edge by edge.

        Raises
        ------
        InvalidProblemError
            A node not in the graph.
        InvalidTrajectoryError
            Two consecutive nodes with no edge between them.
        """
        t = cls(np.array([graph.index(v) for v in nodes], dtype=np.int64), graph, dict(info or {}))
        t.validate()
        return t

    def on(self, graph: RoadGraph) -> "GraphTrajectory":
        """The same walk attached to ``graph``."""
        return GraphTrajectory(self.vertices, graph, self.info)

    # -- the interface every domain's walks share -------------------------------------------------
    @property
    def start(self) -> int:
        return int(self.vertices[0])

    @property
    def end(self) -> int:
        return int(self.vertices[-1])

    def __len__(self) -> int:
        return int(self.vertices.size - 1)

    def prefix(self, steps: int) -> "GraphTrajectory":
        """The first ``steps`` steps (``steps + 1`` nodes)."""
        return GraphTrajectory(self.vertices[: max(0, int(steps)) + 1], self.graph, dict(self.info))

    def with_info(self, info: dict | None = None) -> "GraphTrajectory":
        """The same walk (on the same graph) with ``info`` of its own (a copy of the dict)."""
        return GraphTrajectory(self.vertices, self.graph, dict(info or {}))

    def _graph(self, what: str) -> RoadGraph:
        if self.graph is None:
            raise InvalidTrajectoryError(f"this walk was read without its graph; {what} needs it: use walk.on(problem.graph)")
        return self.graph

    @property
    def nodes(self) -> list:
        """The graph's own node ids along the walk, in order."""
        g = self._graph("its node ids")
        return [g.node_ids[i] for i in self.vertices.tolist()]

    def step_costs(self) -> np.ndarray:
        """The weight of every step, float64 (T,).

        Raises
        ------
        InvalidTrajectoryError
            A step that does not follow an edge.
        """
        g = self._graph("its cost")
        w = g.edge_weights(self.vertices[:-1], self.vertices[1:])
        if np.isnan(w).any():
            t = int(np.flatnonzero(np.isnan(w))[0])
            a, b = self.vertices[t], self.vertices[t + 1]
            raise InvalidTrajectoryError(f"step {t} of the walk, {g.plain_id(a)!r} -> {g.plain_id(b)!r}, follows no edge "
                                         f"of graph {g.name!r}")
        return w

    def validate(self) -> None:
        """Raise :class:`InvalidTrajectoryError` unless every node is in the graph and every step an edge."""
        g = self._graph("checking it")
        if self.vertices.min() < 0 or self.vertices.max() >= g.n_nodes:
            raise InvalidTrajectoryError(f"the walk names a node index outside 0..{g.n_nodes - 1} of graph {g.name!r}")
        self.step_costs()

    def cost(self, diagonal_cost: float | None = None) -> float:
        """The sum of the walk's edge weights (the graph's cost unit; ``diagonal_cost`` is ignored)."""
        return float(self.step_costs().sum()) if len(self) else 0.0

    def to_list(self) -> list[int]:
        """The node indices, for records."""
        return self.vertices.tolist()

    def positions(self) -> np.ndarray:
        """The nodes' coordinates, float64 (T + 1, 2).

        Raises
        ------
        InvalidTrajectoryError
            The graph has no coordinates.
        """
        g = self._graph("drawing it")
        if g.coords is None:
            raise InvalidTrajectoryError(f"graph {g.name!r} has no node coordinates; a walk on it cannot be drawn")
        return g.coords[self.vertices]

    def arc_length(self) -> np.ndarray:
        """The cost walked after every prefix, float64 (T + 1,) (the graph's cost unit)."""
        return np.concatenate([[0.0], np.cumsum(self.step_costs())]) if len(self) else np.zeros(1)

    def visited_cells(self, width: int, height: int) -> np.ndarray:
        """The nodes on a ``width`` x ``height`` raster of the graph's bounding box, int64 (T + 1, 2) (visit heatmaps)."""
        g = self._graph("rasterising it")
        x0, y0, _, _ = g.extent
        s = g.scale
        xy = (self.positions() - [x0, y0]) / s * (max(width, height) - 1)
        return np.clip(np.rint(xy), 0, [width - 1, height - 1]).astype(np.int64)

    def __repr__(self) -> str:
        return f"GraphTrajectory({len(self)} steps, {self.start} -> {self.end})"
