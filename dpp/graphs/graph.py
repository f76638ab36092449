"""A weighted directed graph in compressed sparse row (CSR) form: the map of the graph domain.

Nodes are numbered ``0 .. N - 1`` in the order of the networkx graph they came from; ``node_ids[i]`` is
node ``i``'s own id there.  Edges are stored row by row (the out-edges of node ``i`` are
``heads[indptr[i]:indptr[i + 1]]``, sorted by head, one per head) with positive, finite weights in the
graph's cost unit (metres for OpenStreetMap roads).  Coordinates, when the graph has them, are ``(x, y)``
per node (float64 (N, 2), in the graph's own units: metres for the shipped roads).
"""

from __future__ import annotations

import hashlib
import warnings
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, Hashable, Iterable

import numpy as np

from ..errors import InvalidProblemError, MapFormatError

__all__ = ["RoadGraph", "GraphWarning"]


class GraphWarning(UserWarning):
    """A graph was read with a repair the user should know of (a parallel edge dropped, a self-loop)."""


def _plain(node: Hashable) -> Any:
    """A node id as a JSON value: ints and strings as they are, anything else as its ``str``."""
    if isinstance(node, (bool, np.bool_)):
        return str(node)
    if isinstance(node, (int, np.integer)):
        return int(node)
    return node if isinstance(node, str) else str(node)


@dataclass(frozen=True, eq=False)
class RoadGraph:
    """A weighted directed graph (CSR).  Build one with :meth:`from_networkx` or :meth:`from_edges`.

    Attributes
    ----------
    indptr : ndarray of int64, shape (N + 1,)
        Row pointers: the out-edges of node ``i`` are the slots ``indptr[i]:indptr[i + 1]``.
    heads : ndarray of int64, shape (E,)
        The node each edge leads to, sorted within each row, no duplicates.
    weights : ndarray of float64, shape (E,)
        Each edge's cost (> 0, finite), in the graph's cost unit.
    node_ids : tuple, length N
        Each node's own id (the networkx node).
    coords : ndarray of float64, shape (N, 2), or None
        ``(x, y)`` of every node, or None when the graph has no coordinates.
    name : str
        The graph's name (in records and figures).
    """

    indptr: np.ndarray
    heads: np.ndarray
    weights: np.ndarray
    node_ids: tuple
    coords: np.ndarray | None = None
    name: str = "graph"
    notes: tuple[str, ...] = field(default=())

    def __post_init__(self) -> None:
        n = len(self.node_ids)
        ip, hd, w = self.indptr, self.heads, self.weights
        if ip.shape != (n + 1,) or ip[0] != 0 or ip[-1] != hd.size or hd.shape != w.shape or np.any(np.diff(ip) < 0):
            raise MapFormatError(f"graph {self.name!r}: inconsistent CSR arrays (indptr {ip.shape}, heads {hd.shape}, "
                                 f"weights {w.shape}, {n} nodes); build graphs with RoadGraph.from_edges")
        if n == 0:
            raise MapFormatError(f"graph {self.name!r} has no nodes; a problem needs at least a start and two goals")
        if hd.size and (hd.min() < 0 or hd.max() >= n):
            raise MapFormatError(f"graph {self.name!r}: an edge leads to a node outside 0..{n - 1}")
        bad = ~np.isfinite(w) | (w <= 0)
        if bad.any():
            e = int(np.flatnonzero(bad)[0])
            tail = int(np.searchsorted(ip, e, side="right") - 1)
            raise MapFormatError(
                f"graph {self.name!r}: edge {_plain(self.node_ids[tail])!r} -> {_plain(self.node_ids[hd[e]])!r} has "
                f"weight {float(w[e])!r}; edge costs must be positive and finite (fix or drop that edge)")
        if self.coords is not None and (self.coords.shape != (n, 2) or not np.all(np.isfinite(self.coords))):
            raise MapFormatError(f"graph {self.name!r}: coordinates must be finite (x, y) for each of the {n} nodes, "
                                 f"got shape {self.coords.shape}")

    # -- construction ----------------------------------------------------------------------------
    @classmethod
    def from_edges(cls, n_nodes: int, edges: Iterable[tuple[int, int, float]], coords=None, name: str = "graph",
                   node_ids: Iterable[Hashable] | None = None, directed: bool = True) -> "RoadGraph":
        """A graph of ``n_nodes`` nodes from ``(tail, head, weight)`` triples (node indices).

        ``directed=False`` adds every edge in both directions.  Of parallel edges (the same tail and head
        given twice) the cheapest is kept, with a :class:`GraphWarning` that names it; self-loops are
        dropped (a walk never needs one) with a warning.

        Raises
        ------
        MapFormatError
            A negative, zero, NaN or infinite weight; an index outside ``0 .. n_nodes - 1``.
        """
        ids = tuple(range(n_nodes)) if node_ids is None else tuple(node_ids)
        if len(ids) != n_nodes:
            raise MapFormatError(f"graph {name!r}: {len(ids)} node ids for {n_nodes} nodes")
        arr = [(int(a), int(b), float(c)) for a, b, c in edges]
        if not directed:
            arr = arr + [(b, a, c) for a, b, c in arr]
        tails = np.array([a for a, _, _ in arr], dtype=np.int64)
        heads = np.array([b for _, b, _ in arr], dtype=np.int64)
        w = np.array([c for _, _, c in arr], dtype=np.float64)
        if tails.size:
            out = (tails < 0) | (tails >= n_nodes) | (heads < 0) | (heads >= n_nodes)
            if out.any():
                e = int(np.flatnonzero(out)[0])
                raise MapFormatError(f"graph {name!r}: edge {tails[e]} -> {heads[e]} names a node outside 0..{n_nodes - 1}")
            bad = ~np.isfinite(w) | (w <= 0)
            if bad.any():
                e = int(np.flatnonzero(bad)[0])
                raise MapFormatError(
                    f"graph {name!r}: edge {_plain(ids[tails[e]])!r} -> {_plain(ids[heads[e]])!r} has weight {float(w[e])!r}; "
                    f"edge costs must be positive and finite (fix or drop that edge)")
        notes: list[str] = []
        loops = tails == heads
        if loops.any():
            notes.append(f"dropped {int(loops.sum())} self-loop(s), e.g. at node {_plain(ids[tails[loops][0]])!r}")
            tails, heads, w = tails[~loops], heads[~loops], w[~loops]
        order = np.lexsort((w, heads, tails))  # by tail, then head, the cheapest first
        tails, heads, w = tails[order], heads[order], w[order]
        first = np.ones(tails.size, dtype=bool)
        first[1:] = (tails[1:] != tails[:-1]) | (heads[1:] != heads[:-1])
        dup = ~first
        differing = dup & (w != np.concatenate([[np.nan], w[:-1]]))
        if differing.any():
            e = int(np.flatnonzero(differing)[0])
            kept = w[np.flatnonzero(first[: e + 1])[-1]]
            notes.append(f"{int(differing.sum())} parallel edge(s) of other costs: kept the cheapest, e.g. "
                         f"{_plain(ids[tails[e]])!r} -> {_plain(ids[heads[e]])!r} at {kept:g} (dropped {w[e]:g})")
        tails, heads, w = tails[first], heads[first], w[first]
        indptr = np.zeros(n_nodes + 1, dtype=np.int64)
        np.add.at(indptr, tails + 1, 1)
        np.cumsum(indptr, out=indptr)
        for note in notes:
            warnings.warn(f"graph {name!r}: {note}", GraphWarning, stacklevel=2)
        xy = None if coords is None else np.asarray(coords, dtype=np.float64)
        return cls(indptr, heads, w, ids, xy, name, tuple(notes))

    @classmethod
    def from_networkx(cls, G, weight: str = "length", pos: str | None = "pos", name: str | None = None) -> "RoadGraph":
        """The graph of a networkx ``Graph``, ``DiGraph``, ``MultiGraph`` or ``MultiDiGraph``.

        Parameters
        ----------
        G : networkx graph
            An undirected graph's edges go both ways.
        weight : str
            The edge attribute that holds each edge's cost (e.g. osmnx's ``"length"``, metres).  An edge
            without it costs 1 only when no edge has it (an unweighted graph); otherwise it is an error.
        pos : str or None
            The node attribute that holds ``(x, y)``; when no node has it, osmnx's ``"x"`` and ``"y"``
            attributes are used if every node has them; None: no coordinates.
        name : str, optional
            Default ``G.graph["name"]`` or ``"graph"``.

        Raises
        ------
        MapFormatError
            An edge without the weight attribute (when others have it), a negative, zero or NaN weight,
            coordinates on some nodes only.
        """
        name = str(name or G.graph.get("name") or "graph")
        ids = list(G.nodes)
        index = {v: i for i, v in enumerate(ids)}
        data = list(G.edges(data=True))
        has = [weight in d for _, _, d in data]
        if data and any(has) and not all(has):
            a, b, _ = data[has.index(False)]
            raise MapFormatError(f"graph {name!r}: edge {_plain(a)!r} -> {_plain(b)!r} has no {weight!r} attribute "
                                 f"while other edges have one; give every edge a {weight!r} or pass another weight=")
        edges = []
        for a, b, d in data:
            c = d.get(weight, 1.0) if any(has) else 1.0
            try:
                c = float(c)
            except (TypeError, ValueError):
                raise MapFormatError(f"graph {name!r}: edge {_plain(a)!r} -> {_plain(b)!r} has {weight}={c!r}, "
                                     f"not a number") from None
            edges.append((index[a], index[b], c))
        coords = None
        if pos is not None:
            nodes = G.nodes
            if any(pos in nodes[v] for v in ids):
                missing = [v for v in ids if pos not in nodes[v]]
                if missing:
                    raise MapFormatError(f"graph {name!r}: node {_plain(missing[0])!r} has no {pos!r} while others do; "
                                         f"give every node a position or pass pos=None")
                coords = np.array([tuple(nodes[v][pos])[:2] for v in ids], dtype=np.float64)
            elif ids and all("x" in nodes[v] and "y" in nodes[v] for v in ids):
                coords = np.array([(nodes[v]["x"], nodes[v]["y"]) for v in ids], dtype=np.float64)
        return cls.from_edges(len(ids), edges, coords, name, ids, directed=G.is_directed())

    # -- queries ---------------------------------------------------------------------------------
    @property
    def n_nodes(self) -> int:
        return len(self.node_ids)

    @property
    def n_edges(self) -> int:
        return int(self.heads.size)

    @property
    def has_coords(self) -> bool:
        return self.coords is not None

    @cached_property
    def out_degree(self) -> np.ndarray:
        """Out-degree of every node, int64 (N,)."""
        return np.diff(self.indptr)

    @cached_property
    def max_out_degree(self) -> int:
        return int(self.out_degree.max()) if self.n_nodes else 0

    @cached_property
    def index_of(self) -> dict:
        """Own node id -> node index."""
        return {v: i for i, v in enumerate(self.node_ids)}

    def index(self, node: Hashable, what: str = "node") -> int:
        """The index of the node whose own id is ``node``.

        Raises
        ------
        InvalidProblemError
            ``node`` is not in the graph.
        """
        try:
            return self.index_of[node]
        except (KeyError, TypeError):
            pass
        sample = ", ".join(repr(_plain(v)) for v in self.node_ids[:3])
        raise InvalidProblemError(f"{what} {node!r} is not a node of graph {self.name!r} ({self.n_nodes} nodes, e.g. "
                                  f"{sample}); pass the graph's own node ids")

    def plain_id(self, i: int) -> Any:
        """Node ``i``'s own id as a JSON value."""
        return _plain(self.node_ids[int(i)])

    def out_edges(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """``(heads, weights)`` of node ``i``'s out-edges, in the graph's order (by head)."""
        a, b = self.indptr[i], self.indptr[i + 1]
        return self.heads[a:b], self.weights[a:b]

    def edge_weights(self, tails: np.ndarray, heads: np.ndarray) -> np.ndarray:
        """The weight of each edge ``tails[k] -> heads[k]`` (float64), ``nan`` where there is no such edge."""
        tails = np.asarray(tails, dtype=np.int64)
        heads = np.asarray(heads, dtype=np.int64)
        out = np.full(tails.shape, np.nan)
        for k, (a, b) in enumerate(zip(tails.tolist(), heads.tolist())):
            lo, hi = self.indptr[a], self.indptr[a + 1]
            j = lo + int(np.searchsorted(self.heads[lo:hi], b))
            if j < hi and self.heads[j] == b:
                out[k] = self.weights[j]
        return out

    @cached_property
    def padded(self) -> tuple[np.ndarray, np.ndarray]:
        """The out-edges padded to the largest out-degree ``D``: ``(nbr, cost)``, ``nbr[i, k]`` the head of
        node ``i``'s ``k``-th out-edge or -1 (int64 (N, D)), ``cost[i, k]`` its weight or 0 (float64 (N, D)).
        The encoding of :mod:`planners.kernels` (a grid cell's 8 moves are its ``D = 8`` slots)."""
        n, d = self.n_nodes, max(1, self.max_out_degree)
        nbr = np.full((n, d), -1, dtype=np.int64)
        cost = np.zeros((n, d), dtype=np.float64)
        rows = np.repeat(np.arange(n), self.out_degree)
        slot = np.arange(self.n_edges) - self.indptr[rows]
        nbr[rows, slot] = self.heads
        cost[rows, slot] = self.weights
        nbr.setflags(write=False)
        cost.setflags(write=False)
        return nbr, cost

    @cached_property
    def reverse(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The CSR arrays ``(indptr, heads, weights)`` of the reversed graph (an edge ``a -> b`` as ``b -> a``):
        Dijkstra from a goal on it gives every node's cost-to-go to that goal."""
        tails = np.repeat(np.arange(self.n_nodes), self.out_degree)
        order = np.lexsort((tails, self.heads))
        indptr = np.zeros(self.n_nodes + 1, dtype=np.int64)
        np.add.at(indptr, self.heads + 1, 1)
        np.cumsum(indptr, out=indptr)
        return indptr, tails[order].astype(np.int64), self.weights[order].copy()

    @cached_property
    def sha1(self) -> str:
        """A digest of the edges and weights (16 hex digits), for fingerprints and cache keys."""
        h = hashlib.sha1()
        for a in (self.indptr, self.heads, self.weights):
            h.update(np.ascontiguousarray(a).tobytes())
        if self.coords is not None:
            h.update(np.ascontiguousarray(self.coords).tobytes())
        return h.hexdigest()[:16]

    @cached_property
    def extent(self) -> tuple[float, float, float, float]:
        """``(x_min, y_min, x_max, y_max)`` of the coordinates (``(0, 0, 1, 1)`` without coordinates)."""
        if self.coords is None:
            return 0.0, 0.0, 1.0, 1.0
        lo, hi = self.coords.min(axis=0), self.coords.max(axis=0)
        return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])

    @cached_property
    def scale(self) -> float:
        """A length that normalises the coordinates: the larger side of their bounding box (1 when flat)."""
        x0, y0, x1, y1 = self.extent
        return max(x1 - x0, y1 - y0) or 1.0

    def to_networkx(self):
        """The graph as a networkx ``DiGraph`` (nodes by their own ids, ``weight`` and ``pos`` attributes)."""
        import networkx as nx

        G = nx.DiGraph(name=self.name)
        for i, v in enumerate(self.node_ids):
            if self.coords is not None:
                G.add_node(v, pos=(float(self.coords[i, 0]), float(self.coords[i, 1])))
            else:
                G.add_node(v)
        tails = np.repeat(np.arange(self.n_nodes), self.out_degree)
        G.add_weighted_edges_from((self.node_ids[a], self.node_ids[b], float(c))
                                  for a, b, c in zip(tails.tolist(), self.heads.tolist(), self.weights.tolist()))
        return G

    def __repr__(self) -> str:
        return f"RoadGraph({self.name!r}, {self.n_nodes} nodes, {self.n_edges} edges{', coords' if self.has_coords else ''})"

