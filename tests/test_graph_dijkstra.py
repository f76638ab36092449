"""``planners.kernels.csr_dijkstra`` against independent oracles: scipy's and networkx's Dijkstra, bit for bit,
on seeded random directed graphs (float weights, unreachable nodes, several sources, ties), and by hand; the
benchmarks' road-graph readers (``benchmarks/road_graphs.py``) on small files written here."""

from __future__ import annotations

import gzip
import importlib.util
from pathlib import Path

import networkx as nx
import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from dpp.errors import MapFormatError
from dpp.graphs import RoadGraph
from planners import kernels as K
from planners.graph import graph_cost_to_go

ROOT = Path(__file__).resolve().parents[1]


def _road_graphs():
    spec = importlib.util.spec_from_file_location("road_graphs", ROOT / "benchmarks" / "road_graphs.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def random_graph(seed: int, n: int, mean_degree: float, integer_weights: bool = False):
    """A seeded random directed graph as CSR arrays (sorted heads, no duplicates, no self-loops) and its scipy
    matrix.  Some nodes have no in-edges and some no out-edges, so that some pairs are unreachable."""
    rng = np.random.default_rng(seed)
    m = int(n * mean_degree)
    tails = rng.integers(0, n, m)
    heads = rng.integers(0, n, m)
    keep = tails != heads
    tails, heads = tails[keep], heads[keep]
    # Cut a band of nodes off: no edge into the last tenth (unreachable from the rest).
    cut = heads < n - n // 10
    tails, heads = tails[cut], heads[cut]
    key = np.unique(tails * n + heads)
    tails, heads = key // n, key % n
    w = rng.integers(1, 5, key.size).astype(np.float64) if integer_weights else rng.uniform(0.01, 10.0, key.size)
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.add.at(indptr, tails + 1, 1)
    np.cumsum(indptr, out=indptr)
    return indptr, heads.astype(np.int64), w, csr_matrix((w, heads, indptr), shape=(n, n))


def run(indptr, heads, w, sources):
    out = np.empty((len(sources), indptr.size - 1))
    return K.csr_dijkstra(indptr, heads, w, np.asarray(sources, dtype=np.int64), out)


@pytest.mark.parametrize("seed", range(6))
def test_equal_to_scipy_bit_for_bit_on_random_graphs(seed):
    rng = np.random.default_rng(100 + seed)
    n = int(rng.integers(50, 600))
    indptr, heads, w, mat = random_graph(seed, n, mean_degree=float(rng.uniform(1.0, 6.0)))
    sources = rng.choice(n, 5, replace=False)
    ours = run(indptr, heads, w, sources)
    ref = dijkstra(mat, directed=True, indices=sources)
    assert np.isinf(ours).any() and np.isfinite(ours).sum() > len(sources), "the case must have both kinds"
    assert np.array_equal(ours, ref)


@pytest.mark.parametrize("seed", range(3))
def test_equal_to_networkx_bit_for_bit(seed):
    indptr, heads, w, mat = random_graph(10 + seed, 300, mean_degree=3.0)
    G = nx.DiGraph()
    G.add_nodes_from(range(300))
    coo = mat.tocoo()
    G.add_weighted_edges_from(zip(coo.row.tolist(), coo.col.tolist(), coo.data.tolist()))
    sources = [0, 7, 299, 150]
    ours = run(indptr, heads, w, sources)
    for k, s in enumerate(sources):
        lengths = nx.single_source_dijkstra_path_length(G, s)
        assert set(np.flatnonzero(np.isfinite(ours[k])).tolist()) == set(lengths)
        assert all(ours[k, v] == d for v, d in lengths.items())


def test_ties_dense_graphs_and_repeated_sources():
    """Integer weights (many equal keys), a dense graph (many pushes per node: the lazy heap's worst case)
    and a source listed twice."""
    indptr, heads, w, mat = random_graph(3, 200, mean_degree=40.0, integer_weights=True)
    sources = [5, 5, 17]
    ours = run(indptr, heads, w, sources)
    assert np.array_equal(ours, dijkstra(mat, directed=True, indices=sources))
    assert np.array_equal(ours[0], ours[1])


@pytest.mark.parametrize("seed", range(4))
def test_every_code_path_gives_the_same_result(seed):
    """The plain loop (int32 heads) and the breadth-first-renumbered copy (graphs of ``CSR_RENUMBER_MIN_NODES``
    nodes and more, two or more sources; int64 or int32 heads) all equal scipy bit for bit."""
    rng = np.random.default_rng(200 + seed)
    n = int(rng.integers(100, 800))
    indptr, heads, w, mat = random_graph(20 + seed, n, mean_degree=float(rng.uniform(1.0, 4.0)))
    src = rng.choice(n, 4, replace=False).astype(np.int64)
    ref = dijkstra(mat, directed=True, indices=src)
    for fn, hd in [(K._csr_dijkstra_plain, heads.astype(np.int32)), (K._csr_dijkstra_renumbered, heads),
                   (K._csr_dijkstra_renumbered, heads.astype(np.int32))]:
        got = fn(indptr, hd, w, src, np.empty((src.size, n)))
        assert got.dtype == np.float64 and np.array_equal(got, ref), fn.__name__


def test_a_graph_above_the_renumbering_threshold():
    n = K.CSR_RENUMBER_MIN_NODES + 5000
    indptr, heads, w, mat = random_graph(7, n, mean_degree=2.5)
    src = [0, 1, n // 2]
    assert np.array_equal(run(indptr, heads, w, src), dijkstra(mat, directed=True, indices=src))
    assert np.array_equal(run(indptr, heads, w, [n - 1]), dijkstra(mat, directed=True, indices=[n - 1]))


def test_by_hand():
    # 0 -> 1 (2), 1 -> 2 (0.5), 0 -> 2 (3), 2 -> 3 (1), 4 isolated; 3 has no out-edge.
    g = RoadGraph.from_edges(5, [(0, 1, 2.0), (1, 2, 0.5), (0, 2, 3.0), (2, 3, 1.0)])
    out = run(g.indptr, g.heads, g.weights, [0, 3])
    assert out.tolist() == [[0.0, 2.0, 2.5, 3.5, np.inf], [np.inf, np.inf, np.inf, 0.0, np.inf]]
    # Cost-to-go runs on the reversed graph: every node's cost to goal 3.
    assert graph_cost_to_go(g, [3]).tolist() == [[3.5, 1.5, 1.0, 0.0, np.inf]]


def test_graph_cost_to_go_is_scipy_on_the_transposed_matrix():
    indptr, heads, w, mat = random_graph(5, 500, mean_degree=2.5)
    tails = np.repeat(np.arange(500), np.diff(indptr))
    g = RoadGraph.from_edges(500, zip(tails.tolist(), heads.tolist(), w.tolist()))
    goals = [3, 44, 250]
    assert np.array_equal(graph_cost_to_go(g, goals), dijkstra(mat.T.tocsr(), directed=True, indices=goals))


GR = """c a tiny DIMACS graph
p sp 4 5
a 1 2 803
a 2 1 803
a 2 3 158
a 3 4 1000
a 1 4 2000
"""
CO = """c its coordinates
p aux sp co 4
v 1 -73530767 41085396
v 2 -73530538 41086098
v 3 -73519366 41048796
v 4 -73518000 41040000
"""


def test_dimacs_reader(tmp_path):
    R = _road_graphs()
    (tmp_path / "t.gr").write_text(GR)
    with gzip.open(tmp_path / "t.co.gz", "wt") as f:
        f.write(CO)
    g = R.read_dimacs(tmp_path / "t.gr", tmp_path / "t.co.gz")
    assert g.name == "t" and g.n_nodes == 4 and g.n_edges == 5 and g.node_ids == (1, 2, 3, 4)
    assert g.edge_weights(np.array([0, 1, 2, 0]), np.array([1, 2, 3, 3])).tolist() == [803.0, 158.0, 1000.0, 2000.0]
    assert g.coords[0].tolist() == [-73.530767, 41.085396]
    assert graph_cost_to_go(g, [3]).tolist() == [[1961.0, 1158.0, 1000.0, 0.0]]
    (tmp_path / "bad.gr").write_text(GR.replace("p sp 4 5", "p sp 4 6"))
    with pytest.raises(MapFormatError, match="announces 6 arcs"):
        R.read_dimacs(tmp_path / "bad.gr")
    (tmp_path / "bad.co").write_text(CO.replace("v 4 -73518000 41040000\n", ""))
    with pytest.raises(MapFormatError, match="node 4 has no coordinates"):
        R.read_dimacs(tmp_path / "t.gr", tmp_path / "bad.co")


def test_suitesparse_reader_and_local_subgraph(tmp_path):
    from scipy.io import savemat

    R = _road_graphs()
    # A 3x3 grid of roads 0.01 degrees apart at the equator (1112 m), one pair of nodes at one position.
    xy = np.array([(i % 3 * 0.01, i // 3 * 0.01) for i in range(9)] + [(0.02, 0.02)])
    edges = [(i, i + 1) for i in range(9) if i % 3 < 2] + [(i, i + 3) for i in range(6)] + [(8, 9)]
    a = np.zeros((10, 10))
    for i, j in edges:
        a[i, j] = a[j, i] = 1.0
    prob = {"name": np.array(["Test/roads"]), "A": csr_matrix(a),
            "aux": {"coord": xy}}
    savemat(tmp_path / "roads.mat", {"Problem": prob})
    g = R.read_suitesparse_roads(tmp_path / "roads.mat")
    assert g.name == "roads" and g.n_nodes == 10 and g.n_edges == 2 * len(edges)
    step = R.EARTH_RADIUS_M * np.radians(0.01)  # along the equator the great circle is the equator
    assert g.edge_weights(np.array([0, 8]), np.array([1, 9])).tolist() == pytest.approx([step, 1.0], rel=1e-12)
    sub = R.local_subgraph(g, 0, 4)
    # Breadth-first from 0: 0, then 1 and 3, then 2; the roads among them: 0-1, 1-2, 0-3.
    assert sub.node_ids == (0, 1, 2, 3) and sub.n_edges == 6
    assert np.array_equal(sub.coords, xy[:4])
    assert np.isfinite(graph_cost_to_go(sub, [0])).all()
