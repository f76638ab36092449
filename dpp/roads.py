"""Real road networks shipped with the package, their named problems ``road-NAME-K``, and the reader of
OpenStreetMap XML that made them.

The networks
------------
``oakland``
    West Oakland, California, USA (osmnx's test extract ``West-Oakland.osm.bz2``).
``aguascalientes``
    The centre of Aguascalientes, Mexico (osmnx's test extract ``aguascalientes.osm.bz2``).

Both are OpenStreetMap data, © OpenStreetMap contributors, under the Open Database License (ODbL 1.0);
the notice, the attribution and the sources travel with the files in ``dpp/data/roads/`` (``README.md``).
``dpp/data/roads/build.py`` regenerates the ``.npz`` files from the ``.osm.bz2`` extracts kept beside them.

How an OSM file becomes a network (:func:`read_osm`)
----------------------------------------------------
* **Drivable ways**: a way is a road when its ``highway`` tag is one of :data:`ROAD_HIGHWAYS` (the public
  road classes and their ``_link`` ramps: ``motorway`` .. ``tertiary``, ``unclassified``,
  ``residential``, ``living_street``, ``road``; not ``service`` ways such as car parks and driveways, not
  footways, paths, cycleways, steps or pedestrian streets), and none of ``access``, ``motor_vehicle``,
  ``motorcar`` is ``no`` or ``private``, and it is not ``area=yes``.
* **One-way streets**: ``oneway`` in ``yes / true / 1`` keeps only the way's own direction, ``-1 /
  reverse`` only the opposite one; ``junction=roundabout`` (or ``circular``) is one-way in the way's
  direction unless ``oneway=no``.  Every other road is two-way.
* **Edges** join consecutive nodes of a way; an edge's weight is the great-circle (haversine) distance
  between its two nodes on a sphere of radius :data:`EARTH_RADIUS_M` (6 371 008.8 m, the IUGG mean Earth
  radius), in metres.  A pair of nodes joined by two ways keeps the shorter edge.  A node missing from the
  extract (a way clipped at its border) ends the way there: no edge jumps over it.
* **No simplification**: every OSM node of a road stays a node (a walk may stop mid-block).
* **Largest strongly connected component**: only the nodes that every other kept node can reach and be
  reached from stay (so every goal is reachable from every start, one-way streets included); of equal
  components the one holding the smallest OSM id.
* **Nodes** are relabelled ``0 .. N - 1`` in increasing OSM id (the graph's node ids *are* these
  indices; :attr:`RoadNetwork.osm_ids` keeps the OSM ids).
* **Coordinates** are local metres, an equirectangular projection about the nodes' centroid
  ``(lat0, lon0)`` (the mean latitude and longitude): ``x = R cos(lat0) (lon - lon0)``,
  ``y = R (lat - lat0)``, angles in radians.  They are for drawing and features; costs are the
  haversine lengths.

The problems (:func:`road_problem_layout`)
------------------------------------------
``road-NAME-K`` (``K = 1 .. 3``) on network ``NAME`` with ``G`` candidate goals (:data:`ROAD_NETWORKS`):

1. **Start**: the node nearest (Euclidean, projected metres; ties: the lowest index) to the point
   ``p_K``: ``p_1`` the centre of the nodes' bounding box; for ``K >= 2``,
   ``p_K = centre + 0.5 (hx cos θ_K, hy sin θ_K)`` with ``hx, hy`` the box's half-width and half-height
   and ``θ_K = 2π (K - 2) / (P - 1)`` (``P`` the number of problems; 3 gives east, then west).
2. **Band**: with ``d(s, v)`` the shortest-path cost from the start ``s`` and ``e = max_v d(s, v)`` its
   eccentricity, the eligible goals are the nodes with ``r <= d(s, v) <= 1.15 r``, ``r = 0.5 e``: so every
   goal's optimal cost is within 15 % of every other's (``max C_g <= 1.15 min C_g``).
3. **One district**: with ``φ(v)`` the bearing of node ``v`` from the start (projected metres), the
   sector is the 90° wedge ``|φ(v) - θ*| <= 45°`` whose centre ``θ*`` (whole degrees ``0 .. 359``) holds the
   most eligible nodes (ties: the smallest ``θ*``); the goals are chosen inside it.  A deceptive route
   needs routes to the goals that share a corridor for a while (the benchmark maps of the grid place
   their goals so); goals all around the start make every honest route revealing from its first
   blocks.
4. **Goals far apart within the district**: farthest-point sampling among the sector's eligible nodes
   in projected metres: goal 0 is the node farthest from the start, each next goal the node farthest
   from the goals chosen so far (ties: the lowest index).  Goals are listed in the order chosen.
5. **True goal**: the goal nearest the goals' centroid (ties: the first), so that the other goals lie
   around it.

Steps 3's district was added after the first rule (steps 1, 2, 4, 5 without it: goals around the
whole ring) gave problems no planner could hide: the honest walk's P(G*) under AM's observer at half
the walk was 1.00 on all three Aguascalientes problems, and AM's walk was the honest one on five of
the six.  The rule was changed once, on that evidence alone, before any learner ran on roads.

The layouts are stored in :data:`ROAD_PROBLEMS`; ``tests/test_roads.py`` re-runs the rule on the shipped
networks (and checks its conditions with networkx's Dijkstra).  ``dpp.builtin_problem("road-oakland-1")``
(with ``/gK`` for another true goal) builds one; suite ``roads`` holds them all.

Your own network
----------------
:func:`dpp.graph_problem` takes any networkx graph, an osmnx ``MultiDiGraph`` included (edge attribute
``length`` in metres, node attributes ``x``, ``y``); :func:`from_osmnx` is the same with the largest
strongly connected component kept first (``docs/roads.md``).  :func:`read_osm` reads any OSM XML file
(``.osm`` or ``.osm.bz2``) by the rules above, without osmnx.
"""

from __future__ import annotations

import bz2
import hashlib
import json
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Hashable, Mapping, Sequence

import numpy as np

from .errors import DPPError, InvalidProblemError, MapFormatError
from .graphs import GraphProblem, RoadGraph, graph_problem

__all__ = [
    "EARTH_RADIUS_M",
    "ROAD_HIGHWAYS",
    "ROAD_NETWORKS",
    "ROAD_PROBLEMS",
    "RoadNetwork",
    "RoadNetworkSpec",
    "RoadProblemSpec",
    "BAND",
    "SECTOR_HALF_ANGLE_DEG",
    "is_road",
    "oneway_direction",
    "haversine_m",
    "project_local",
    "read_osm",
    "save_network",
    "load_network",
    "roads_dir",
    "road_network",
    "road_graph",
    "list_road_graphs",
    "road_problem_layout",
    "road_problem",
    "road_problem_names",
    "from_osmnx",
]

#: The Earth's radius of the haversine lengths and the projection, metres (IUGG mean radius R1).
EARTH_RADIUS_M = 6_371_008.8

#: ``highway=*`` values of the drivable public roads (see the module docstring for the whole rule).
ROAD_HIGHWAYS = frozenset({
    "motorway", "motorway_link", "trunk", "trunk_link", "primary", "primary_link", "secondary", "secondary_link",
    "tertiary", "tertiary_link", "unclassified", "residential", "living_street", "road",
})
_CLOSED = frozenset({"no", "private"})
_FORWARD = frozenset({"yes", "true", "1"})
_BACKWARD = frozenset({"-1", "reverse"})

#: Step 2 of the problem rule: the eligible goals' costs lie in ``[r, BAND r]``.
BAND = 1.15
#: Step 2: ``r`` is this fraction of the start's eccentricity.
_RADIUS_FRACTION = 0.5
#: Step 1: ``p_K`` lies this fraction of the half-extents from the centre.
_START_OFFSET = 0.5
#: Half-angle of the district the goals are chosen in, degrees (rule step 3).
SECTOR_HALF_ANGLE_DEG = 45


def is_road(tags: Mapping[str, str]) -> bool:
    """Whether a way with these OSM tags is a drivable road (the rule of the module docstring).

    Examples
    --------
    >>> is_road({"highway": "residential"}), is_road({"highway": "footway"})
    (True, False)
    >>> is_road({"highway": "residential", "access": "private"})
    False
    """
    if tags.get("highway") not in ROAD_HIGHWAYS or tags.get("area") == "yes":
        return False
    return not any(tags.get(k) in _CLOSED for k in ("access", "motor_vehicle", "motorcar"))


def oneway_direction(tags: Mapping[str, str]) -> int:
    """``1``: only the way's own direction; ``-1``: only the opposite; ``0``: both.

    Examples
    --------
    >>> oneway_direction({"oneway": "yes"}), oneway_direction({"oneway": "-1"}), oneway_direction({})
    (1, -1, 0)
    >>> oneway_direction({"junction": "roundabout"}), oneway_direction({"junction": "roundabout", "oneway": "no"})
    (1, 0)
    """
    v = tags.get("oneway")
    if v in _FORWARD:
        return 1
    if v in _BACKWARD:
        return -1
    if v is None and tags.get("junction") in ("roundabout", "circular"):
        return 1
    return 0


def haversine_m(lat1, lon1, lat2, lon2, radius: float = EARTH_RADIUS_M) -> np.ndarray:
    """Great-circle distance in metres between points given in degrees (arrays broadcast).

    Examples
    --------
    >>> round(float(haversine_m(0.0, 0.0, 0.0, 1.0)), 1)  # one degree of the equator
    111195.1
    """
    p1, p2 = np.radians(lat1), np.radians(lat2)
    dphi, dlam = p2 - p1, np.radians(np.asarray(lon2) - np.asarray(lon1))
    a = np.sin(dphi / 2) ** 2 + np.cos(p1) * np.cos(p2) * np.sin(dlam / 2) ** 2
    return 2.0 * radius * np.arcsin(np.sqrt(np.clip(a, 0.0, 1.0)))


def project_local(lat: np.ndarray, lon: np.ndarray, radius: float = EARTH_RADIUS_M) -> np.ndarray:
    """Equirectangular projection about the points' centroid (mean latitude and longitude): ``(x, y)`` in
    metres, float64 (N, 2), ``x`` east and ``y`` north."""
    lat, lon = np.asarray(lat, dtype=np.float64), np.asarray(lon, dtype=np.float64)
    lat0, lon0 = float(lat.mean()), float(lon.mean())
    x = radius * math.cos(math.radians(lat0)) * np.radians(lon - lon0)
    y = radius * np.radians(lat - lat0)
    return np.column_stack([x, y])


@dataclass(frozen=True, eq=False)
class RoadNetwork:
    """A road network: its graph (node ids ``0 .. N - 1``, weights in metres, coordinates in local metres)
    and the OSM facts behind it.

    Attributes
    ----------
    graph : RoadGraph
    osm_ids : ndarray of int64, shape (N,)
        Node ``i``'s OpenStreetMap id.
    latlon : ndarray of float64, shape (N, 2)
        Node ``i``'s latitude and longitude, degrees (WGS 84).
    meta : dict
        Source, license, counts and the rule's parameters (plain JSON values).
    """

    graph: RoadGraph
    osm_ids: np.ndarray
    latlon: np.ndarray
    meta: dict

    @property
    def name(self) -> str:
        return self.graph.name

    def index_of_osm(self, osm_id: int) -> int:
        """The node index of an OSM node id.

        Raises
        ------
        InvalidProblemError
            The OSM node is not in this network (not a road node, or outside the largest component).
        """
        i = int(np.searchsorted(self.osm_ids, int(osm_id)))
        if i < self.osm_ids.size and self.osm_ids[i] == int(osm_id):
            return i
        raise InvalidProblemError(f"OSM node {osm_id} is not in road network {self.name!r} (not on a drivable road, "
                                  f"or outside its largest strongly connected component)")


def _read_elements(path: Path) -> tuple[dict[int, tuple[float, float]], list[tuple[list[int], dict]], str | None]:
    """The nodes (id -> (lat, lon)), the ways (node refs, tags) and the latest timestamp of an OSM XML file."""
    opener = bz2.open if path.name.endswith(".bz2") else open
    nodes: dict[int, tuple[float, float]] = {}
    ways: list[tuple[list[int], dict]] = []
    latest = None
    try:
        with opener(path, "rb") as fh:
            for _, el in ET.iterparse(fh, events=("end",)):
                if el.tag == "node":
                    nodes[int(el.get("id"))] = (float(el.get("lat")), float(el.get("lon")))
                elif el.tag == "way":
                    refs = [int(nd.get("ref")) for nd in el.iter("nd")]
                    tags = {t.get("k"): t.get("v") for t in el.iter("tag")}
                    ways.append((refs, tags))
                else:
                    continue
                ts = el.get("timestamp")
                if ts and (latest is None or ts > latest):
                    latest = ts
                el.clear()  # the file is read once: keep memory flat
    except (ET.ParseError, OSError, EOFError, TypeError, ValueError) as exc:
        raise MapFormatError(f"{path}: not a readable OSM XML file ({exc}); give an .osm or .osm.bz2 file") from None
    return nodes, ways, latest


def read_osm(path: str | Path, name: str | None = None, meta: dict | None = None) -> RoadNetwork:
    """The drivable road network of an OSM XML file (``.osm`` or ``.osm.bz2``) by the rules of the module
    docstring: the largest strongly connected component, nodes ``0 .. N - 1`` by OSM id, haversine
    weights (metres), local coordinates (metres).

    Parameters
    ----------
    path : path of the file
    name : str, optional
        The network's name (default the file name without its suffixes).
    meta : dict, optional
        Extra facts stored with the network (source, license); the counts and the rule's parameters are
        added.

    Raises
    ------
    MapFormatError
        A file that is not OSM XML, or one with no drivable road of two nodes.
    """
    path = Path(path)
    name = name or path.name.split(".")[0]
    nodes, ways, latest = _read_elements(path)
    pairs: dict[tuple[int, int], float] = {}
    for refs, tags in ways:
        if not is_road(tags):
            continue
        direction = oneway_direction(tags)
        for a, b in zip(refs[:-1], refs[1:]):
            if a == b or a not in nodes or b not in nodes:
                continue  # a repeated node; or a node clipped off the extract (no edge jumps over it)
            (la, oa), (lb, ob) = nodes[a], nodes[b]
            w = float(haversine_m(la, oa, lb, ob))
            for edge in ([(a, b)] if direction >= 0 else []) + ([(b, a)] if direction <= 0 else []):
                if w < pairs.get(edge, math.inf):
                    pairs[edge] = w
    if not pairs:
        raise MapFormatError(f"{path}: no drivable road (highway in {sorted(ROAD_HIGHWAYS)}) joins two nodes of the "
                             f"file; give an extract that holds roads")
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components

    ids = np.array(sorted({v for e in pairs for v in e}), dtype=np.int64)
    tails = np.searchsorted(ids, np.array([a for a, _ in pairs], dtype=np.int64))
    heads = np.searchsorted(ids, np.array([b for _, b in pairs], dtype=np.int64))
    m = csr_matrix((np.ones(tails.size), (tails, heads)), shape=(ids.size, ids.size))
    _, labels = connected_components(m, directed=True, connection="strong")
    sizes = np.bincount(labels)
    # the largest; of equal ones the component of the smallest OSM id (ids are sorted: its first index)
    big = np.flatnonzero(sizes == sizes.max())
    first = [int(np.flatnonzero(labels == c)[0]) for c in big]
    keep = labels == big[int(np.argmin(first))]
    new = np.full(ids.size, -1, dtype=np.int64)
    new[keep] = np.arange(int(keep.sum()))
    both = keep[tails] & keep[heads]
    weights = np.array(list(pairs.values()), dtype=np.float64)[both]
    kept_ids = ids[keep]
    latlon = np.array([nodes[int(v)] for v in kept_ids], dtype=np.float64)
    coords = project_local(latlon[:, 0], latlon[:, 1])
    edges = zip(new[tails[both]].tolist(), new[heads[both]].tolist(), weights.tolist())
    graph = RoadGraph.from_edges(kept_ids.size, edges, coords, name)
    info = dict(meta or {})
    info.update({
        "name": name, "source_file": path.name, "source_sha256": hashlib.sha256(path.read_bytes()).hexdigest(),
        "latest_timestamp": latest, "nodes": graph.n_nodes, "edges": graph.n_edges,
        "osm_nodes_on_roads": int(ids.size), "length_m": round(float(graph.weights.sum()), 3),
        "earth_radius_m": EARTH_RADIUS_M, "road_highways": sorted(ROAD_HIGHWAYS),
        "centroid_latlon": [float(latlon[:, 0].mean()), float(latlon[:, 1].mean())],
    })
    return RoadNetwork(graph, kept_ids, latlon, info)


def save_network(net: RoadNetwork, path: str | Path) -> None:
    """Write a network as a compressed ``.npz`` (CSR arrays, OSM ids, lat/lon, coordinates, ``meta`` JSON)."""
    g = net.graph
    np.savez_compressed(
        Path(path), indptr=g.indptr.astype(np.int32), heads=g.heads.astype(np.int32), weights=g.weights,
        osm_ids=net.osm_ids, latlon=net.latlon, coords=g.coords, meta=np.array(json.dumps(net.meta, sort_keys=True)))


def load_network(path: str | Path, name: str | None = None) -> RoadNetwork:
    """Read a network written by :func:`save_network`.

    Raises
    ------
    MapFormatError
        The file is not such a network.
    """
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in ("indptr", "heads", "weights", "osm_ids", "latlon", "coords", "meta")}
    except (OSError, KeyError, ValueError) as exc:
        raise MapFormatError(f"{path}: not a road network file ({exc}); regenerate it with dpp/data/roads/build.py") from None
    meta = json.loads(str(arrays["meta"]))
    name = name or meta.get("name") or path.stem
    n = arrays["osm_ids"].size
    graph = RoadGraph(arrays["indptr"].astype(np.int64), arrays["heads"].astype(np.int64),
                      arrays["weights"].astype(np.float64), tuple(range(n)), arrays["coords"].astype(np.float64), name)
    return RoadNetwork(graph, arrays["osm_ids"].astype(np.int64), arrays["latlon"], meta)


def roads_dir() -> Path:
    """The folder of the shipped road networks (``dpp/data/roads``)."""
    return Path(__file__).resolve().parent / "data" / "roads"


@dataclass(frozen=True)
class RoadNetworkSpec:
    """A shipped network: its title, the OSM extract it is built from, and the goals of its problems."""

    title: str
    source_file: str
    n_goals: int
    n_problems: int = 3


#: The shipped networks: name -> spec (``dpp/data/roads/NAME.npz``).
ROAD_NETWORKS: dict[str, RoadNetworkSpec] = {
    "oakland": RoadNetworkSpec("West Oakland, California, USA", "West-Oakland.osm.bz2", n_goals=3),
    "aguascalientes": RoadNetworkSpec("Aguascalientes (centre), Mexico", "aguascalientes.osm.bz2", n_goals=5),
}


def _unknown_network(name: str) -> DPPError:
    return DPPError(f"unknown road network {name!r}; shipped: {', '.join(ROAD_NETWORKS)} ('python -m dpp maps' lists "
                    f"them; for your own, use dpp.graph_problem or dpp.roads.read_osm)")


@lru_cache(maxsize=None)
def road_network(name: str) -> RoadNetwork:
    """A shipped road network by name (see :data:`ROAD_NETWORKS`).

    Raises
    ------
    DPPError
        Unknown name (the message lists the shipped ones).
    """
    if name not in ROAD_NETWORKS:
        raise _unknown_network(name)
    return load_network(roads_dir() / f"{name}.npz", name)


def road_graph(name: str) -> RoadGraph:
    """The :class:`RoadGraph` of a shipped road network (nodes ``0 .. N - 1``, metres).

    Examples
    --------
    >>> g = road_graph("oakland")
    >>> g.n_nodes > 50 and g.has_coords
    True
    """
    return road_network(name).graph


def list_road_graphs() -> list[dict]:
    """One record per shipped network: ``name``, ``title``, ``nodes``, ``edges``, ``length_km`` (the sum of
    the directed edges' lengths), ``problems`` (their names) and ``source``."""
    out = []
    for name, spec in ROAD_NETWORKS.items():
        g = road_graph(name)
        out.append({"name": name, "title": spec.title, "nodes": g.n_nodes, "edges": g.n_edges,
                    "length_km": round(float(g.weights.sum()) / 1e3, 3),
                    "problems": [p for p in ROAD_PROBLEMS if ROAD_PROBLEMS[p].network == name],
                    "source": f"{spec.source_file} (osmnx test data), © OpenStreetMap contributors, ODbL 1.0"})
    return out


# -- the problems ------------------------------------------------------------------------------------
def _dijkstra_from(graph: RoadGraph, source: int) -> np.ndarray:
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import dijkstra

    m = csr_matrix((graph.weights, graph.heads, graph.indptr), shape=(graph.n_nodes,) * 2)
    return dijkstra(m, directed=True, indices=int(source))


def road_problem_layout(graph: RoadGraph, k: int, n_problems: int, n_goals: int) -> tuple[int, tuple[int, ...], int]:
    """Problem ``k`` (1-based) of a network by the rule of the module docstring: ``(start, goals, true_goal)``
    as node indices (the true goal an index into ``goals``).

    Raises
    ------
    InvalidProblemError
        ``k`` outside ``1 .. n_problems``, a graph without coordinates, or fewer eligible nodes than goals.
    """
    if not 1 <= k <= n_problems:
        raise InvalidProblemError(f"problem {k} of graph {graph.name!r}: K runs from 1 to {n_problems}")
    if graph.coords is None:
        raise InvalidProblemError(f"graph {graph.name!r} has no coordinates; the road problem rule places starts by them")
    xy = graph.coords
    x0, y0, x1, y1 = graph.extent
    centre = np.array([(x0 + x1) / 2, (y0 + y1) / 2])
    if k == 1:
        point = centre
    else:
        theta = 2 * math.pi * (k - 2) / (n_problems - 1)
        point = centre + _START_OFFSET * np.array([(x1 - x0) / 2 * math.cos(theta), (y1 - y0) / 2 * math.sin(theta)])
    start = int(np.argmin(np.hypot(*(xy - point).T)))  # argmin: the lowest index of equal ones
    d = _dijkstra_from(graph, start)
    r = _RADIUS_FRACTION * float(d[np.isfinite(d)].max())
    eligible = np.flatnonzero((d >= r) & (d <= BAND * r))
    if eligible.size < n_goals:
        raise InvalidProblemError(f"graph {graph.name!r}, problem {k}: only {eligible.size} nodes cost between "
                                  f"{r:.0f} and {BAND * r:.0f} m from the start, fewer than {n_goals} goals")
    bearing = np.degrees(np.arctan2(xy[eligible, 1] - xy[start, 1], xy[eligible, 0] - xy[start, 0]))

    def off(theta: float) -> np.ndarray:  # angular distance of every eligible node's bearing from theta, degrees
        return np.abs((bearing - theta + 180.0) % 360.0 - 180.0)

    counts = [int((off(t) <= SECTOR_HALF_ANGLE_DEG).sum()) for t in range(360)]
    theta = int(np.argmax(counts))  # argmax: the smallest of equal counts
    eligible = eligible[off(theta) <= SECTOR_HALF_ANGLE_DEG]
    if eligible.size < n_goals:
        raise InvalidProblemError(f"graph {graph.name!r}, problem {k}: only {eligible.size} eligible nodes in the "
                                  f"fullest {2 * SECTOR_HALF_ANGLE_DEG}° district, fewer than {n_goals} goals")
    pts = xy[eligible]
    near = np.hypot(*(pts - xy[start]).T)  # distance to the nearest chosen point: the start, for goal 0
    goals: list[int] = []
    for _ in range(n_goals):
        j = int(np.argmax(near))  # argmax: the lowest index of equal ones
        goals.append(int(eligible[j]))
        gap = np.hypot(*(pts - pts[j]).T)
        near = gap if len(goals) == 1 else np.minimum(near, gap)  # from goal 1 on: far from the goals, not the start
        near[j] = -np.inf  # never twice, even where two OSM nodes share a position
    gxy = xy[goals]
    true_goal = int(np.argmin(np.hypot(*(gxy - gxy.mean(axis=0)).T)))
    return start, tuple(goals), true_goal


@dataclass(frozen=True)
class RoadProblemSpec:
    """A road problem's layout (node indices of network ``network``), as :func:`road_problem_layout` gives it."""

    network: str
    k: int
    start: int
    goals: tuple[int, ...]
    true_goal: int
    optimal_cost_m: float

    @property
    def n_goals(self) -> int:
        return len(self.goals)


def _spec(network: str, k: int, start: int, goals: tuple[int, ...], true_goal: int, cost: float) -> tuple[str, RoadProblemSpec]:
    return f"road-{network}-{k}", RoadProblemSpec(network, k, start, goals, true_goal, cost)


#: The road problems: name -> layout, written once by :func:`road_problem_layout` (the test re-runs it);
#: ``optimal_cost_m`` is C*, the shortest-path cost from the start to the true goal, metres (rounded to mm).
ROAD_PROBLEMS: dict[str, RoadProblemSpec] = dict([
    _spec("oakland", 1, 39, (12, 25, 24), 2, 1027.339),
    _spec("oakland", 2, 27, (48, 13, 14), 2, 913.240),
    _spec("oakland", 3, 46, (38, 25, 44), 2, 1001.385),
    _spec("aguascalientes", 1, 590, (16, 421, 71, 1129, 51), 2, 1486.054),
    _spec("aguascalientes", 2, 587, (908, 537, 807, 959, 157), 0, 1758.456),
    _spec("aguascalientes", 3, 1014, (956, 577, 599, 642, 643), 3, 1687.537),
])


def road_problem_names() -> tuple[str, ...]:
    """The names of the road problems, network by network (``road-oakland-1`` ..)."""
    return tuple(ROAD_PROBLEMS)


def road_problem(name: str) -> GraphProblem:
    """A road problem by name (``road-NAME-K``; no ``/gK`` suffix here, :func:`dpp.builtin_problem` takes one).

    Raises
    ------
    DPPError
        Unknown name (the message lists the road problems).
    """
    spec = ROAD_PROBLEMS.get(name)
    if spec is None:
        raise DPPError(f"unknown road problem {name!r}; known: {', '.join(ROAD_PROBLEMS)}")
    return GraphProblem(road_graph(spec.network), spec.start, spec.goals, spec.true_goal, name)


def from_osmnx(G, start: Hashable, goals: Sequence[Hashable], true_goal: int = 0, name: str | None = None,
               largest_component: bool = True) -> GraphProblem:
    """A problem on an osmnx graph (a networkx ``MultiDiGraph``, edge attribute ``length`` in metres, node
    attributes ``x``, ``y``): :func:`dpp.graph_problem` with ``weight="length"``, after keeping the
    largest strongly connected component (osmnx keeps the largest *weakly* connected one, where a
    one-way street can make a goal unreachable).

    Parameters
    ----------
    G : networkx.MultiDiGraph
        E.g. ``osmnx.graph_from_place("Piedmont, California, USA", network_type="drive")`` (a download),
        or ``osmnx.graph_from_xml(path)``.  Project it first (``osmnx.project_graph``) for coordinates in
        metres; unprojected, ``x``, ``y`` are longitude and latitude in degrees (costs are metres either way).
    start, goals, true_goal, name
        As :func:`dpp.graph_problem` (osmnx node ids, i.e. OSM ids).
    largest_component : bool
        Keep only the largest strongly connected component first (default).

    Raises
    ------
    InvalidProblemError
        The start or a goal outside the kept component (the message names it), and as :func:`dpp.graph_problem`.
    """
    if largest_component:
        import networkx as nx

        keep = max(nx.strongly_connected_components(G), key=len)
        G = G.subgraph(keep)
    return graph_problem(G, start, goals, true_goal, weight="length", name=name)
