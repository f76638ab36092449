"""The shipped OpenStreetMap road networks (dpp.roads): the converter's rules on a hand-written extract, the
shipped files against a rebuild and against independent formulas, the written rule of the problems
``road-NAME-K`` checked with networkx's Dijkstra, the CLI (plan JSON, maps, plot) and osmnx (optional)."""

from __future__ import annotations

import json
import math

import networkx as nx
import numpy as np
import pytest

import dpp
import planners  # noqa: F401  (registers the graph domain)
from dpp.cli import main
from dpp.domain import domain_of
from dpp.errors import DPPError, InvalidProblemError, MapFormatError
from dpp.graphs import GraphProblem
from dpp.roads import (BAND, SECTOR_HALF_ANGLE_DEG, EARTH_RADIUS_M, ROAD_NETWORKS, ROAD_PROBLEMS, list_road_graphs, read_osm, road_graph,
                       road_network, road_problem_layout, roads_dir)

SIZES = {"oakland": (78, 156), "aguascalientes": (1276, 2246)}


def _nx(graph) -> nx.DiGraph:
    """The network as a networkx DiGraph built from the CSR arrays here (not RoadGraph.to_networkx)."""
    G = nx.DiGraph()
    G.add_nodes_from(range(graph.n_nodes))
    for i in range(graph.n_nodes):
        for j, w in zip(*graph.out_edges(i)):
            G.add_edge(i, int(j), weight=float(w))
    return G


# -- the converter ---------------------------------------------------------------------------------
#: Nodes on the equator 0.001° of longitude apart (an edge between neighbours is exactly R · 0.001° in
#: radians long, by any great-circle formula), one node 0.001° north of node 2.
_OSM = """<?xml version='1.0' encoding='UTF-8'?>
<osm version="0.6">
  <node id="10" lat="0.0" lon="0.000"/>
  <node id="20" lat="0.0" lon="0.001"/>
  <node id="30" lat="0.0" lon="0.002"/>
  <node id="40" lat="0.001" lon="0.002"/>
  <node id="50" lat="0.0" lon="0.003"/>
  <node id="60" lat="0.0" lon="0.004"/>
  <node id="70" lat="0.002" lon="0.004"/>
  <way id="1"><nd ref="10"/><nd ref="20"/><nd ref="30"/><tag k="highway" v="residential"/></way>
  <way id="2"><nd ref="30"/><nd ref="40"/><tag k="highway" v="primary"/><tag k="oneway" v="yes"/></way>
  <way id="3"><nd ref="10"/><nd ref="40"/><tag k="highway" v="tertiary"/><tag k="oneway" v="-1"/></way>
  <way id="4"><nd ref="30"/><nd ref="50"/><tag k="highway" v="footway"/></way>
  <way id="5"><nd ref="30"/><nd ref="50"/><tag k="highway" v="residential"/><tag k="access" v="private"/></way>
  <way id="6"><nd ref="50"/><nd ref="60"/><tag k="highway" v="residential"/></way>
  <way id="7"><nd ref="60"/><nd ref="999"/><nd ref="70"/><tag k="highway" v="residential"/></way>
  <way id="8"><nd ref="20"/><nd ref="30"/><tag k="highway" v="service"/></way>
</osm>
"""


def test_the_converter_follows_its_rules_on_a_hand_written_extract(tmp_path):
    import bz2

    path = tmp_path / "tiny.osm.bz2"
    path.write_bytes(bz2.compress(_OSM.encode()))
    net = read_osm(path, "tiny")
    g = net.graph
    # footway, private road and service way dropped; 50-60 is a separate component, 60-999-70 has a
    # node missing from the extract (no edge jumps over it): the largest strongly connected component is
    # 10, 20, 30, 40 (the one-way 30 -> 40 and 40 -> 10 close the loop), relabelled by OSM id
    assert net.osm_ids.tolist() == [10, 20, 30, 40] and g.node_ids == (0, 1, 2, 3)
    edges = {(a, int(b)) for a in range(4) for b in g.out_edges(a)[0]}
    assert edges == {(0, 1), (1, 0), (1, 2), (2, 1), (2, 3), (3, 0)}
    step = EARTH_RADIUS_M * math.radians(0.001)
    w = {(a, int(b)): float(c) for a in range(4) for b, c in zip(*g.out_edges(a))}
    assert w[(0, 1)] == pytest.approx(step, rel=1e-12) and w[(2, 3)] == pytest.approx(step, rel=1e-12)
    assert w[(3, 0)] == pytest.approx(step * math.sqrt(5), rel=1e-6)  # 0.002° east, 0.001° north, near the equator
    # coordinates: metres about the centroid (mean lat 0.00025°, mean lon 0.00125°)
    assert g.coords[:, 0] == pytest.approx(np.array([-1.25, -0.25, 0.75, 0.75]) * step * math.cos(math.radians(0.00025)))
    assert g.coords[:, 1] == pytest.approx(np.array([-0.25, -0.25, -0.25, 0.75]) * step)
    assert net.meta["nodes"] == 4 and net.meta["osm_nodes_on_roads"] == 6  # 10 .. 60; 70 only joins the missing node


def test_the_converter_refuses_what_is_not_a_road_extract(tmp_path):
    bad = tmp_path / "x.osm"
    bad.write_text("not xml at all")
    with pytest.raises(MapFormatError, match="not a readable OSM XML"):
        read_osm(bad)
    empty = tmp_path / "paths.osm"
    empty.write_text('<osm><node id="1" lat="0" lon="0"/><node id="2" lat="0" lon="1"/>'
                     '<way id="1"><nd ref="1"/><nd ref="2"/><tag k="highway" v="footway"/></way></osm>')
    with pytest.raises(MapFormatError, match="no drivable road"):
        read_osm(empty)


# -- the shipped networks --------------------------------------------------------------------------
@pytest.mark.parametrize("name", list(ROAD_NETWORKS))
def test_a_shipped_network_is_its_rebuilt_extract(name):
    from dpp.data.roads.build import build_network, same_network

    assert (roads_dir() / f"{name}.npz").stat().st_size < 1_000_000  # the package stays small
    assert same_network(build_network(name), road_network(name))


@pytest.mark.parametrize("name", list(ROAD_NETWORKS))
def test_a_shipped_network_is_strongly_connected_with_haversine_lengths(name):
    net = road_network(name)
    g = road_graph(name)
    assert (g.n_nodes, g.n_edges) == SIZES[name] and g.node_ids == tuple(range(g.n_nodes))
    assert np.all(np.diff(net.osm_ids) > 0) and net.latlon.shape == (g.n_nodes, 2)
    assert nx.is_strongly_connected(_nx(g))
    # the lengths again, by another great-circle formula (the spherical law of cosines in atan2 form)
    tails = np.repeat(np.arange(g.n_nodes), g.out_degree)
    (p1, l1), (p2, l2) = np.radians(net.latlon[tails]).T, np.radians(net.latlon[g.heads]).T
    dl = l2 - l1
    num = np.hypot(np.cos(p2) * np.sin(dl), np.cos(p1) * np.sin(p2) - np.sin(p1) * np.cos(p2) * np.cos(dl))
    den = np.sin(p1) * np.sin(p2) + np.cos(p1) * np.cos(p2) * np.cos(dl)
    assert g.weights == pytest.approx(EARTH_RADIUS_M * np.arctan2(num, den), rel=1e-9)
    # local metres: one metre of y is one metre north, the centroid at the origin
    assert g.coords.mean(axis=0) == pytest.approx([0.0, 0.0], abs=1e-6)
    k = int(np.argmax(net.latlon[:, 0]))
    assert g.coords[k, 1] == pytest.approx(EARTH_RADIUS_M * math.radians(net.latlon[k, 0] - net.latlon[:, 0].mean()))
    rec = next(r for r in list_road_graphs() if r["name"] == name)
    assert (rec["nodes"], rec["edges"]) == SIZES[name] and "OpenStreetMap contributors" in rec["source"]
    assert net.meta["license"].startswith("ODbL") and net.index_of_osm(int(net.osm_ids[5])) == 5
    with pytest.raises(InvalidProblemError, match="not in road network"):
        net.index_of_osm(1)


def test_unknown_network_names_the_shipped_ones():
    with pytest.raises(DPPError, match="oakland, aguascalientes"):
        road_graph("atlantis")


# -- the problems and their rule --------------------------------------------------------------------
@pytest.mark.parametrize("name", list(ROAD_PROBLEMS))
def test_a_road_problem_follows_the_written_rule(name):
    spec = ROAD_PROBLEMS[name]
    net_spec = ROAD_NETWORKS[spec.network]
    g = road_graph(spec.network)
    assert road_problem_layout(g, spec.k, net_spec.n_problems, net_spec.n_goals) == (spec.start, spec.goals, spec.true_goal)
    # the rule's conditions, with networkx's Dijkstra as the oracle
    d = nx.single_source_dijkstra_path_length(_nx(g), spec.start)
    assert len(d) == g.n_nodes
    r = 0.5 * max(d.values())
    costs = np.array([d[x] for x in spec.goals])
    assert len(set(spec.goals)) == net_spec.n_goals and spec.start not in spec.goals
    assert np.all(costs >= r * (1 - 1e-12)) and np.all(costs <= BAND * r * (1 + 1e-12))
    assert costs.max() <= 1.15 * costs.min() * (1 + 1e-12)  # each within 15 % of every other
    # start: the node nearest p_K
    xy = g.coords
    x0, y0, x1, y1 = g.extent
    theta = 0.0 if spec.k == 1 else 2 * math.pi * (spec.k - 2) / (net_spec.n_problems - 1)
    half = 0.0 if spec.k == 1 else 0.5
    p = np.array([(x0 + x1) / 2 + half * (x1 - x0) / 2 * math.cos(theta), (y0 + y1) / 2 + half * (y1 - y0) / 2 * math.sin(theta)])
    gap = np.hypot(*(xy - p).T)
    assert gap[spec.start] == gap.min()
    # one district: the fullest 90° wedge of bearings from the start (whole degrees, the smallest of equal ones)
    eligible = [v for v, c in d.items() if r * (1 - 1e-12) <= c <= BAND * r * (1 + 1e-12)]

    def in_wedge(v, t):
        phi = math.degrees(math.atan2(xy[v][1] - xy[spec.start][1], xy[v][0] - xy[spec.start][0]))
        return abs((phi - t + 180.0) % 360.0 - 180.0) <= SECTOR_HALF_ANGLE_DEG

    counts = [sum(in_wedge(v, t) for v in eligible) for t in range(360)]
    best = counts.index(max(counts))
    assert all(in_wedge(x, best) for x in spec.goals)
    eligible = [v for v in eligible if in_wedge(v, best)]
    # goals far apart: each the district's node farthest from the start (goal 0) or from the goals before it
    for j, goal in enumerate(spec.goals):
        ref = [spec.start] if j == 0 else list(spec.goals[:j])
        far = {v: min(math.dist(xy[v], xy[u]) for u in ref) for v in eligible}
        assert far[goal] == pytest.approx(max(far.values()), abs=1e-9)
    # the true goal is the one nearest the goals' centroid
    c = xy[list(spec.goals)].mean(axis=0)
    assert spec.true_goal == int(np.argmin([math.dist(xy[x], c) for x in spec.goals]))
    # C*: stored (mm), the domain's and networkx's agree
    problem = dpp.builtin_problem(name)
    c_star = nx.dijkstra_path_length(_nx(g), spec.start, spec.goals[spec.true_goal])
    assert domain_of(problem).optimal_cost(problem, problem.true_goal) == pytest.approx(c_star, rel=1e-12)
    assert spec.optimal_cost_m == pytest.approx(c_star, abs=5e-4)


def test_road_problems_by_name_and_the_roads_suite():
    p = dpp.builtin_problem("road-oakland-1")
    assert isinstance(p, GraphProblem) and p.name == "road-oakland-1" and p.graph is road_graph("oakland")
    q = dpp.builtin_problem("road-aguascalientes-2/g1")
    assert q.true_goal == 1 and q.goals == ROAD_PROBLEMS["road-aguascalientes-2"].goals and q.name.endswith("/g1")
    with pytest.raises(DPPError, match="no g3"):
        dpp.builtin_problem("road-oakland-1/g3")
    with pytest.raises(DPPError, match="road-NAME-K"):
        dpp.builtin_problem("road-oakland-9")
    assert dpp.suite_problems("roads") == tuple(ROAD_PROBLEMS) and len(ROAD_PROBLEMS) == 6
    assert dpp.suite_problems("goals:road-oakland-2") == tuple(f"road-oakland-2/g{k}" for k in range(3))
    rows = {r["name"]: r for r in dpp.list_builtins()}
    assert set(ROAD_PROBLEMS) <= set(rows) and rows["road-oakland-1"]["domain"] == "graph"
    with pytest.raises(InvalidProblemError, match="K runs from 1 to 3"):
        road_problem_layout(road_graph("oakland"), 4, 3, 3)


# -- the command line ------------------------------------------------------------------------------
@pytest.mark.parametrize("method", ["honest", "am"])
def test_plan_json_on_a_road_problem(capsys, method):
    assert main(["plan", "--problem", "road-aguascalientes-1", "--method", method, "--json"]) == 0
    rec = json.loads(capsys.readouterr().out)
    spec = ROAD_PROBLEMS["road-aguascalientes-1"]
    g = road_graph("aguascalientes")
    path = rec["path"]
    assert rec["domain"] == "graph" and rec["problem"] == "road-aguascalientes-1"
    assert path[0] == spec.start == rec["start"] and path[-1] == spec.goals[spec.true_goal]
    assert all(isinstance(v, int) and 0 <= v < g.n_nodes for v in path)
    steps = g.edge_weights(np.array(path[:-1]), np.array(path[1:]))
    assert not np.isnan(steps).any() and rec["cost"] == pytest.approx(steps.sum())
    assert rec["optimal_cost"] == pytest.approx(spec.optimal_cost_m, abs=5e-4)
    assert len(rec["p_true"]) == len(path) and rec["p_true"][-1] == pytest.approx(1.0)
    if method == "honest":
        assert rec["cost_ratio"] == pytest.approx(1.0)


def test_maps_lists_the_road_networks_and_problems(capsys):
    assert main(["maps", "--json"]) == 0
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    nets = {r["name"]: (r["nodes"], r["edges"]) for r in rows if r["kind"] == "road-network"}
    assert nets == SIZES
    assert [r["name"] for r in rows if r["kind"] == "road"] == list(ROAD_PROBLEMS)
    assert "roads" in {r["name"] for r in rows if r["kind"] == "suite"}
    assert {"standard-49"} <= {r["name"] for r in rows if r["kind"] == "generated"}
    assert main(["maps"]) == 0
    text = capsys.readouterr().out
    assert "aguascalientes   1276 nodes  2246 edges" in text and "road-oakland-3" in text and "C*  1027.3 m" in text


def test_plot_draws_the_streets_and_the_path(tmp_path, capsys):
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    from dpp.plotting import graph_paths_figure, problem_paths_figure
    from planners import am_path

    png = tmp_path / "road.png"
    assert main(["plan", "--problem", "road-oakland-1", "--method", "am", "--plot", str(png)]) == 0
    assert png.read_bytes()[:4] == b"\x89PNG" and png.stat().st_size > 10_000
    p = dpp.builtin_problem("road-oakland-2")
    walk = am_path(p)
    fig = problem_paths_figure(p, {"am": walk}, {"am": np.linspace(0.3, 1, len(walk) + 1)}, title="t")
    try:
        ax = fig.axes[0]
        lines = [c for c in ax.collections if isinstance(c, LineCollection)]
        streets, path = lines[0], lines[1]
        assert len(streets.get_segments()) == p.graph.n_edges  # every edge, grey
        assert np.allclose(path.get_segments()[0], p.graph.coords[walk.vertices[:2]])  # the walk through node coordinates
        labels = [t.get_text() for t in fig.legends[0].get_texts()]
        assert {"start", "true goal G*", "other candidate goals"} <= set(labels)
        assert fig.axes[-1].get_xlabel().endswith("on reaching the node")
    finally:
        plt.close(fig)
    # two walks side by side, and a walk read back from a record (no graph attached) is drawn too
    fig = graph_paths_figure(p, {"am": walk, "honest": type(walk).from_vertices(walk.vertices[:2])})
    plt.close(fig)


# -- osmnx (the optional extra) ----------------------------------------------------------------------
def test_osmnx_reads_the_same_network_and_its_graphs_are_problems():
    ox = pytest.importorskip("osmnx")

    extra = ["motor_vehicle", "motorcar"]
    saved = list(ox.settings.useful_tags_way)
    ox.settings.useful_tags_way = saved + extra
    try:
        M = ox.graph_from_xml(roads_dir() / "West-Oakland.osm.bz2", simplify=False, retain_all=True)
    finally:
        ox.settings.useful_tags_way = saved
    net = road_network("oakland")
    # osmnx's edges of the drivable ways (its one-way handling, its lengths), the shortest of parallel ones
    D = nx.DiGraph()
    for a, b, d in M.edges(data=True):
        if dpp.roads.is_road({k: d[k] for k in ("highway", "access", "area", *extra) if k in d}):
            if not D.has_edge(a, b) or d["length"] < D[a][b]["length"]:
                D.add_edge(a, b, length=d["length"])
    D = D.subgraph(max(nx.strongly_connected_components(D), key=len))
    assert sorted(D.nodes) == net.osm_ids.tolist()
    g = net.graph
    ours = {(int(net.osm_ids[a]), int(net.osm_ids[b])): float(w)
            for a in range(g.n_nodes) for b, w in zip(*g.out_edges(a))}
    assert set(D.edges) == set(ours)
    assert all(D[a][b]["length"] == pytest.approx(w, rel=1e-6) for (a, b), w in ours.items())  # R: 6371009 vs 6371008.8
    # an osmnx graph as it is: dpp.graph_problem and dpp.roads.from_osmnx
    road = dpp.builtin_problem("road-oakland-1")
    start, goals = int(net.osm_ids[road.start]), [int(net.osm_ids[x]) for x in road.goals]
    p = dpp.roads.from_osmnx(M, start, goals, road.true_goal)
    assert p.graph.has_coords and p.node_id(p.start) == start
    c_star = nx.dijkstra_path_length(M, start, goals[road.true_goal], weight="length")
    assert domain_of(p).optimal_cost(p, p.true_goal) == pytest.approx(c_star)
    q = dpp.graph_problem(M, start, goals, road.true_goal)  # a MultiDiGraph: of parallel edges the shortest
    assert domain_of(q).optimal_cost(q, q.true_goal) == pytest.approx(c_star)
    with pytest.raises(InvalidProblemError, match="not a node"):
        dpp.roads.from_osmnx(M, 1, goals)


def test_the_build_script_checks_and_writes(tmp_path, capsys):
    from dpp.data.roads import build
    from dpp.roads import load_network

    assert build.main(["--check"]) == 0
    assert build.main(["--out", str(tmp_path)]) == 0
    assert build.same_network(load_network(tmp_path / "oakland.npz"), road_network("oakland"))
    assert build.main(["--check", "--out", str(tmp_path / "none")]) == 1  # no files there: different
    capsys.readouterr()
    assert build.main(["--layouts"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == len(ROAD_PROBLEMS) and all(f"_spec({s.network!r}, {s.k}, {s.start}, " in line
                                                    for line, s in zip(lines, ROAD_PROBLEMS.values()))


def test_the_data_readme_states_the_shipped_numbers():
    text = (roads_dir() / "README.md").read_text()
    for name, (n, e) in SIZES.items():
        assert f"| `{name}` | `{name}.npz` |" in text and f"| {n} | {e} |" in text
    for name, s in ROAD_PROBLEMS.items():
        row = (f"| `{name}` | {s.start} | {', '.join(map(str, s.goals))} | G{s.true_goal} ({s.goals[s.true_goal]}) | "
               f"{s.optimal_cost_m:.3f} |")
        assert row in text, row
    assert "© OpenStreetMap contributors" in text and "ODbL" in (roads_dir() / "LICENSE.md").read_text()
