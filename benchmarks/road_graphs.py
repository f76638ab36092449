"""Readers of the public road graphs the graph benchmarks use (``benchmarks/data/README.md``).

Not a package feature: the benchmarks need graphs of 10^5+ nodes, the package ships small ones.

* :func:`read_dimacs`: the 9th DIMACS Implementation Challenge format (``.gr`` arcs ``a U V W``,
  optional ``.co`` coordinates ``v ID X Y``; plain or gzip), e.g. ``USA-road-d.NY`` (264 346 nodes,
  733 846 arcs; TIGER/Line, public domain).
* :func:`read_suitesparse_roads`: a SuiteSparse Matrix Collection road graph in MATLAB form with
  coordinates (``Gleich/usroads-48``: 126 146 nodes, 161 950 roads), each road a pair of arcs whose
  cost is the great-circle length between its end points.
* :func:`load_benchmark_graph`: whichever of those is in ``benchmarks/data/``.
* :func:`local_subgraph`: the strongly connected core of a breadth-first ball, for small-graph timings.
"""

from __future__ import annotations

import gzip
import hashlib
from pathlib import Path

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import breadth_first_order, connected_components

from dpp.errors import MapFormatError
from dpp.graphs import RoadGraph

__all__ = ["DATA", "GRAPHS", "read_dimacs", "read_suitesparse_roads", "load_benchmark_graph", "sha256",
           "local_subgraph", "EARTH_RADIUS_M"]

DATA = Path(__file__).resolve().parent / "data"
#: Mean Earth radius (IUGG), metres: the great-circle lengths of :func:`read_suitesparse_roads`.
EARTH_RADIUS_M = 6371008.8

#: The graphs :func:`load_benchmark_graph` knows, in order of preference: name -> files in ``DATA``.
GRAPHS = {
    "NY": ("USA-road-d.NY.gr.gz", "USA-road-d.NY.co.gz"),
    "usroads-48": ("usroads-48.mat",),
}


def _open_text(path: Path):
    path = Path(path)
    return gzip.open(path, "rt", encoding="ascii") if path.suffix == ".gz" else open(path, encoding="ascii")


def _records(path: Path, tag: str, width: int) -> tuple[np.ndarray, tuple[int, ...]]:
    """The lines of ``path`` that start with ``tag`` as an int64 array (rows, width), and the 'p' line's numbers."""
    fields: list[str] = []
    header: tuple[int, ...] = ()
    with _open_text(path) as f:
        for line in f:
            if line.startswith(tag):
                fields.extend(line.split()[1:])
            elif line.startswith("p "):
                header = tuple(int(w) for w in line.split() if w.isdigit())
    try:
        arr = np.array(fields, dtype=np.int64)
    except ValueError:
        raise MapFormatError(f"{path}: a '{tag.strip()}' line has a field that is not an integer") from None
    if arr.size % width:
        raise MapFormatError(f"{path}: the '{tag.strip()}' lines must have {width} numbers each")
    return arr.reshape(-1, width), header


def read_dimacs(gr: str | Path, co: str | Path | None = None, name: str | None = None) -> RoadGraph:
    """A DIMACS shortest-path graph (``p sp N M`` and ``a U V W`` lines; ``.gz`` read directly).

    Parameters
    ----------
    gr : path
        The arcs.  Node ``k`` of the file (1-based) becomes node index ``k - 1`` with own id ``k``;
        weights are the file's integers (``USA-road-d``: distances in the file's unit), as float64.
    co : path, optional
        ``p aux sp co N`` and ``v ID X Y`` lines: coordinates, divided by 10^6 (the DIMACS road files
        store longitude and latitude in millionths of a degree).
    name : str, optional
        Default: the file name up to ``.gr``.

    Raises
    ------
    MapFormatError
        No ``p`` line, an arc count or node number that disagrees with it, a coordinate file for
        another node count or with a node missing, a field that is not an integer.
    """
    gr = Path(gr)
    name = name or gr.name.split(".gr")[0]
    arcs, header = _records(gr, "a ", 3)
    if len(header) != 2:
        raise MapFormatError(f"{gr}: no 'p sp N M' line; is this a DIMACS .gr file?")
    n, m = header
    if arcs.shape[0] != m:
        raise MapFormatError(f"{gr}: the 'p' line announces {m} arcs, the file has {arcs.shape[0]}")
    if arcs.size and (arcs[:, :2].min() < 1 or arcs[:, :2].max() > n):
        raise MapFormatError(f"{gr}: an arc names a node outside 1..{n}")
    coords = None
    if co is not None:
        co = Path(co)
        pts, chead = _records(co, "v ", 3)
        if chead != (n,):
            raise MapFormatError(f"{co}: coordinates for {chead} nodes, the graph {gr.name} has {n}")
        coords = np.full((n, 2), np.nan)
        if pts.size and (pts[:, 0].min() < 1 or pts[:, 0].max() > n):
            raise MapFormatError(f"{co}: a 'v' line names a node outside 1..{n}")
        coords[pts[:, 0] - 1] = pts[:, 1:] / 1e6
        if np.isnan(coords).any():
            raise MapFormatError(f"{co}: node {int(np.flatnonzero(np.isnan(coords[:, 0]))[0]) + 1} has no coordinates")
    edges = zip((arcs[:, 0] - 1).tolist(), (arcs[:, 1] - 1).tolist(), arcs[:, 2].astype(np.float64).tolist())
    return RoadGraph.from_edges(n, edges, coords, name, node_ids=range(1, n + 1))


def read_suitesparse_roads(path: str | Path, name: str | None = None, min_length: float = 1.0) -> RoadGraph:
    """A road graph of the SuiteSparse Matrix Collection stored with coordinates (``Problem.aux.coord``,
    longitude and latitude in degrees), e.g. ``Gleich/usroads-48``.

    Every nonzero ``A[i, j]`` becomes an arc ``i -> j`` whose cost is the great-circle distance between
    the two nodes in metres (radius :data:`EARTH_RADIUS_M`), at least ``min_length``: the file's
    coordinates have three decimals, so a few neighbours share a position, and a road graph's costs must
    be positive.  Node ``i`` keeps the matrix's row number as its own id; coordinates are
    ``(longitude, latitude)``.

    Raises
    ------
    MapFormatError
        The file has no ``Problem`` with a square matrix ``A`` and an ``aux.coord`` (N, 2).
    """
    from scipy.io import loadmat

    path = Path(path)
    try:
        prob = loadmat(path)["Problem"]
        A = csr_matrix(prob["A"][0, 0])
        xy = np.asarray(prob["aux"][0, 0]["coord"][0, 0], dtype=np.float64)
        title = str(prob["name"][0, 0][0])
    except (KeyError, ValueError, IndexError, TypeError) as exc:
        raise MapFormatError(f"{path}: not a SuiteSparse problem with coordinates ({exc!r}); expected "
                             f"Problem.A and Problem.aux.coord") from None
    n = A.shape[0]
    if A.shape != (n, n) or xy.shape != (n, 2):
        raise MapFormatError(f"{path}: matrix {A.shape} and coordinates {xy.shape} do not describe one graph")
    A.sort_indices()
    rows = np.repeat(np.arange(n), np.diff(A.indptr))
    cols = A.indices.astype(np.int64)
    lon, lat = np.radians(xy[:, 0]), np.radians(xy[:, 1])
    h = (np.sin((lat[cols] - lat[rows]) / 2) ** 2
         + np.cos(lat[rows]) * np.cos(lat[cols]) * np.sin((lon[cols] - lon[rows]) / 2) ** 2)
    length = np.maximum(2 * EARTH_RADIUS_M * np.arcsin(np.sqrt(h)), min_length)
    edges = zip(rows.tolist(), cols.tolist(), length.tolist())
    return RoadGraph.from_edges(n, edges, xy, name or title.split("/")[-1])


def sha256(path: str | Path) -> str:
    """The SHA-256 of a file, hex."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def load_benchmark_graph(which: str | None = None) -> tuple[RoadGraph, list[Path]] | None:
    """The first graph of :data:`GRAPHS` (or the one named ``which``) whose files are all in
    :data:`DATA`, with those files; None when none is there (``benchmarks/data/get_road_graph.py``
    fetches them)."""
    for key, files in GRAPHS.items():
        if which not in (None, key):
            continue
        paths = [DATA / f for f in files]
        if all(p.is_file() for p in paths):
            if key == "NY":
                return read_dimacs(paths[0], paths[1], name="USA-road-d.NY"), paths
            return read_suitesparse_roads(paths[0]), paths
    return None


def local_subgraph(graph: RoadGraph, centre: int, n_nodes: int) -> RoadGraph:
    """The subgraph induced by the first ``n_nodes`` nodes of a breadth-first search from ``centre`` on
    the undirected version of ``graph``, cut to its largest strongly connected component (so that every
    node reaches every goal).  Node ids are the big graph's own ids; coordinates are kept."""
    n = graph.n_nodes
    tails = np.repeat(np.arange(n), graph.out_degree)
    und = csr_matrix((np.ones(2 * graph.n_edges), (np.r_[tails, graph.heads], np.r_[graph.heads, tails])), shape=(n, n))
    order = breadth_first_order(und, centre, directed=False, return_predecessors=False)[:n_nodes]
    sub = np.zeros(n, dtype=bool)
    sub[order] = True
    keep = sub[tails] & sub[graph.heads]
    a, b, w = tails[keep], graph.heads[keep], graph.weights[keep]
    index = np.full(n, -1, dtype=np.int64)
    nodes = np.sort(order)
    index[nodes] = np.arange(nodes.size)
    m = csr_matrix((w, (index[a], index[b])), shape=(nodes.size, nodes.size))
    _, labels = connected_components(m, directed=True, connection="strong")
    core = labels == np.bincount(labels).argmax()
    nodes = nodes[core]
    index[:] = -1
    index[nodes] = np.arange(nodes.size)
    keep = keep & (index[tails] >= 0) & (index[graph.heads] >= 0)
    edges = zip(index[tails[keep]].tolist(), index[graph.heads[keep]].tolist(), graph.weights[keep].tolist())
    coords = None if graph.coords is None else graph.coords[nodes]
    return RoadGraph.from_edges(nodes.size, edges, coords, f"{graph.name}-local{nodes.size}",
                                node_ids=[graph.node_ids[i] for i in nodes.tolist()])
