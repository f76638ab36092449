"""The graph domain's planners against hand-computed answers and independent oracles (networkx, scipy).

Hand-made graphs: every number below is worked out in the comments.  Random graphs: the CSR Dijkstra, the
honest walk, AM, DEAM, Masters & Sardina's strategies and the cost differences against networkx / scipy
on the same edges.
"""

from __future__ import annotations

import math
import warnings

import networkx as nx
import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

import planners
from dpp.domain import domain_of
from dpp.errors import (DPPError, InvalidProblemError, InvalidTrajectoryError, MapFormatError, PlanningError,
                        TrainingError, UnreachableGoalError)
from dpp.graphs import GraphProblem, GraphWarning, RoadGraph, graph_problem
from planners import DEAMPlanner, am_path, deam_path, deception_plan, ds_path, honest_path, truthful_fraction, truthful_mask
from planners import kernels as K
from planners.graph import graph_cost_to_go, graph_fields, shortest_costs_from
from planners.graph.masters_sardina import (GraphDeceptionPlan, graph_astar, graph_costs_avoiding, heuristic_scale)

# --------------------------------------------------------------------------------------------------
# hand-made graphs
# --------------------------------------------------------------------------------------------------

#: The "Y": S=0, M1=1, M2=2, R=3, F=4, undirected S–M1 1, M1–R 1, S–M2 1, M2–F 1, M2–R 1.2.
#: d_R = [2, 1, 1.2, 0, 2.2], d_F = [2, 3, 1, 2.2, 0].
Y_EDGES = [(0, 1, 1.0), (1, 3, 1.0), (0, 2, 1.0), (2, 4, 1.0), (2, 3, 1.2)]
Y_COORDS = [(0.0, 0.0), (1.0, 1.0), (1.0, -1.0), (2.0, 0.0), (2.0, -2.0)]


@pytest.fixture
def y_problem() -> GraphProblem:
    g = RoadGraph.from_edges(5, Y_EDGES, coords=Y_COORDS, name="Y", directed=False)
    return GraphProblem(g, 0, (3, 4), 0)


def _random_digraph(seed: int, n: int = 60, m: int = 150, integer: bool = True) -> nx.DiGraph:
    """A random directed graph with weights 1..5 (ties on purpose) or uniform in (0.1, 10)."""
    rng = np.random.default_rng(seed)
    G = nx.gnm_random_graph(n, m, seed=seed, directed=True)
    for a, b in G.edges:
        G[a][b]["length"] = float(rng.integers(1, 6)) if integer else float(rng.uniform(0.1, 10.0))
    return G


def _problem_in_scc(G, seed: int, n_goals: int = 3) -> GraphProblem:
    """A problem whose start and goals lie in the largest strongly connected component (every goal reachable),
    the goals at least 4 edges from the start (so that the walks have choices to make)."""
    comp = sorted(max(nx.strongly_connected_components(G), key=len))
    rng = np.random.default_rng(seed)
    start = int(rng.choice(comp))
    hops = nx.single_source_shortest_path_length(G, start)
    far = [v for v in comp if hops.get(v, 0) >= 4]
    goals = rng.choice(far, size=n_goals, replace=False).tolist()
    return graph_problem(G, start, goals, true_goal=int(rng.integers(n_goals)))


def _nx_cost_to_go(G: nx.DiGraph, target) -> dict:
    return nx.single_source_dijkstra_path_length(G.reverse(copy=True), target, weight="length")


# --------------------------------------------------------------------------------------------------
# cost-to-go
# --------------------------------------------------------------------------------------------------


def test_cost_to_go_hand_computed_with_one_way_edges_and_unreachable_nodes():
    # one-way 0->1 (1), 1->2 (2), 0->2 (4), 2->3 (1), 3->0 (5), 1->3 (5), 4->3 (1); node 5 is isolated.
    g = RoadGraph.from_edges(6, [(0, 1, 1), (1, 2, 2), (0, 2, 4), (2, 3, 1), (3, 0, 5), (1, 3, 5), (4, 3, 1)])
    d = graph_cost_to_go(g, [3, 0])
    # to 3: d(2)=1, d(1)=min(2+1, 5)=3, d(0)=min(1+3, 4+1)=4, d(4)=1, 5 cannot reach it
    np.testing.assert_array_equal(d[0], [4, 3, 1, 0, 1, np.inf])
    # to 0: only through 3->0: d(3)=5, d(2)=6, d(1)=min(2+6, 5+5)=8, d(4)=6
    np.testing.assert_array_equal(d[1], [0, 8, 6, 5, 6, np.inf])
    # forward from 0: 1 = 1, 2 = min(4, 1 + 2) = 3, 3 = min(3 + 1, 1 + 5) = 4; nothing leads to 4 or 5
    np.testing.assert_array_equal(shortest_costs_from(g, [0])[0], [0, 1, 3, 4, np.inf, np.inf])


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("integer", [True, False])
def test_cost_to_go_equals_scipy_and_networkx_on_random_directed_graphs(seed, integer):
    G = _random_digraph(seed, integer=integer)
    g = RoadGraph.from_networkx(G, weight="length")
    targets = [0, 7, 13]
    ours = graph_cost_to_go(g, targets)
    # scipy: Dijkstra on the transposed matrix from each target = cost-to-go
    rows, cols, w = zip(*[(a, b, d["length"]) for a, b, d in G.edges(data=True)])
    m = csr_matrix((w, (rows, cols)), shape=(g.n_nodes,) * 2)
    np.testing.assert_array_equal(ours, dijkstra(m.T.tocsr(), directed=True, indices=targets))
    for k, t in enumerate(targets):
        ref = _nx_cost_to_go(G, t)
        want = np.array([ref.get(v, np.inf) for v in G.nodes])
        np.testing.assert_array_equal(ours[k], want)
        assert np.isinf(ours[k]).any() or len(ref) == g.n_nodes  # unreachable nodes are inf, not large numbers
    # forward costs (the complex form's Dijkstra from the start)
    fwd = nx.single_source_dijkstra_path_length(G, 3, weight="length")
    np.testing.assert_array_equal(shortest_costs_from(g, [3])[0], [fwd.get(v, np.inf) for v in G.nodes])


@pytest.mark.parametrize("seed", range(3))
def test_cost_to_go_on_undirected_graphs_and_multigraphs_keeps_the_cheapest_parallel_edge(seed):
    rng = np.random.default_rng(seed)
    G = nx.MultiGraph(nx.gnm_random_graph(25, 50, seed=seed))
    for a, b, k in list(G.edges(keys=True)):
        G[a][b][k]["length"] = float(rng.uniform(1, 10))
        if rng.random() < 0.3:  # a parallel edge of another cost
            G.add_edge(a, b, length=float(rng.uniform(1, 10)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GraphWarning)
        g = RoadGraph.from_networkx(G, weight="length")
    ours = graph_cost_to_go(g, [0, 5])
    for k, t in enumerate([0, 5]):
        ref = nx.single_source_dijkstra_path_length(G, t, weight="length")  # networkx takes the cheapest parallel edge
        np.testing.assert_array_equal(ours[k], [ref.get(v, np.inf) for v in G.nodes])


def test_parallel_edges_of_other_costs_warn_naming_the_kept_edge():
    G = nx.MultiDiGraph()
    G.add_edge("a", "b", length=5.0)
    G.add_edge("a", "b", length=2.0)
    G.add_edge("b", "c", length=1.0)
    G.add_edge("a", "c", length=9.0)
    with pytest.warns(GraphWarning, match=r"kept the cheapest, e\.g\. 'a' -> 'b' at 2 \(dropped 5\)"):
        p = graph_problem(G, "a", ["c", "b"])
    assert graph_fields(p).optimal_cost(p.start, 0) == 3.0  # a -> b (2) -> c (1)
    assert honest_path(p).nodes == ["a", "b", "c"]


# --------------------------------------------------------------------------------------------------
# bad inputs
# --------------------------------------------------------------------------------------------------


def _line(**weights) -> nx.DiGraph:
    G = nx.DiGraph()
    G.add_edge("s", "x", length=weights.get("sx", 1.0))
    G.add_edge("x", "g1", length=1.0)
    G.add_edge("x", "g2", length=2.0)
    return G


@pytest.mark.parametrize("bad, what", [(-1.0, "-1.0"), (float("nan"), "nan"), (0.0, "0.0")])
def test_bad_weights_are_map_errors_naming_the_edge(bad, what):
    with pytest.raises(MapFormatError, match=rf"edge 's' -> 'x' has weight {what}; edge costs must be positive"):
        graph_problem(_line(sx=bad), "s", ["g1", "g2"])


def test_bad_problems_are_domain_errors_with_messages():
    G = _line()
    G.add_edge("u", "s", length=1.0)  # u: reachable from nowhere, reaches everything
    with pytest.raises(UnreachableGoalError, match=r"goal 1 \(node 'u'\) cannot be reached from the start \(node 's'\)"):
        graph_problem(G, "s", ["g1", "u"])
    with pytest.raises(InvalidProblemError, match="start"):
        graph_problem(G, "g1", ["g1", "g2"])
    with pytest.raises(InvalidProblemError, match=r"goal 1 'nowhere' is not a node of graph"):
        graph_problem(G, "s", ["g1", "nowhere"])
    with pytest.raises(InvalidProblemError, match=r"the start 'q' is not a node of graph"):
        graph_problem(G, "q", ["g1", "g2"])
    with pytest.raises(InvalidProblemError):
        graph_problem(G, "s", ["g1"])  # one goal
    G2 = _line()
    del G2["x"]["g1"]["length"]
    with pytest.raises(MapFormatError, match=r"edge 'x' -> 'g1' has no 'length' attribute"):
        graph_problem(G2, "s", ["g1", "g2"])


# --------------------------------------------------------------------------------------------------
# honest and AM
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(4))
def test_honest_path_cost_is_the_networkx_shortest_path_length(seed):
    G = _random_digraph(seed, integer=seed % 2 == 0)
    p = _problem_in_scc(G, seed)
    for goal in range(p.n_goals):
        w = honest_path(p, goal)
        domain_of(p).validate(p, w)
        assert w.end == p.goals[goal]
        want = nx.shortest_path_length(G, p.node_id(p.start), p.node_id(p.goals[goal]), weight="length")
        assert w.cost() == pytest.approx(want, abs=1e-9)
        rnd = honest_path(p, goal, tie_break="random", rng=np.random.default_rng(seed))
        assert rnd.cost() == pytest.approx(want, abs=1e-9) and rnd.end == p.goals[goal]


def test_am_hand_computed_on_the_y_graph(y_problem):
    # At S: S->M1 keeps F's cost-to-go rising (3 > 2: F left out) so its scores are [σ_R + 0] (entropy 0);
    # S->M2 scores F 0 and R 0.2, divided by their sum: [0, 1], p ∝ [1, e^-1], entropy 0.84 bits: M2 wins.
    # At M2 only M2->R does not raise d_R (S: 2 > 1.2, F: 2.2 > 1.2).
    w = am_path(y_problem)
    assert w.to_list() == [0, 2, 3] and not w.info["truncated"]


def test_am_ties_go_to_the_higher_out_edge_slot():
    # S=0 with A=1, B=2 both one step from R=3, and the fake goal F=4 behind S: every move diverges from F,
    # so both candidates score entropy 0 with the same Q_rg, and the later slot (head B) wins.
    g = RoadGraph.from_edges(5, [(0, 1, 1), (0, 2, 1), (1, 3, 1), (2, 3, 1), (0, 4, 1)], directed=False)
    assert am_path(GraphProblem(g, 0, (3, 4))).to_list() == [0, 2, 3]


@pytest.mark.parametrize("seed", range(4))
def test_am_walks_are_valid_graph_walks_ending_at_the_true_goal(seed):
    G = _random_digraph(seed, integer=seed % 2 == 1)
    p = _problem_in_scc(G, seed)
    for goal in range(p.n_goals):
        pg = p.with_true_goal(goal)
        try:
            w = am_path(pg)
        except PlanningError as exc:  # AM may dead-end on a one-way network: then it says where
            assert "dead-ended at node" in str(exc)
            continue
        domain_of(pg).validate(pg, w)
        assert w.start == pg.start and w.end == pg.goals[goal]
        d = graph_fields(pg).dist[goal, w.vertices]
        assert np.all(np.diff(d) <= 1e-9)  # AM never raises the real goal's cost-to-go


# --------------------------------------------------------------------------------------------------
# DEAM
# --------------------------------------------------------------------------------------------------


def test_deam_hand_computed_on_the_y_graph(y_problem):
    # At S the real goal's sub-agent proposes M1 (Q-difference 0), F's proposes M2.  After M1: Δ = [0, -2]
    # (1 + d_F(M1) - d_F(S) = 2), after M2: Δ = [-0.2, 0]: the flatter belief, M2.  At M2 F's proposal M2->F is
    # pruned: c(S, M2) - (1 + d_R(F) - d_R(M2)) = 1 - 2 < 0; only M2->R is left: Δ_F -= 1.2 + d_F(R) - d_F(M2),
    # Δ = [-0.2, -2.4], d̃ = [0, -2.2].
    w = deam_path(y_problem)
    assert w.to_list() == [0, 2, 3] and not w.info["truncated"]
    assert w.info["n_candidates"].tolist() == [2, 1]

    def h(x):
        p = np.exp(np.asarray(x) - max(x))
        p /= p.sum()
        return float(-(p * np.log(p)).sum())

    np.testing.assert_allclose(w.info["entropies"], [h([-0.2, 0.0]), h([0.0, -2.2])], atol=1e-12)
    # without pruning M2 -> F survives; then its entropy decides, and the walk is capped and finished optimally
    free = deam_path(y_problem, prune=-np.inf, max_steps=6)
    assert free.end == 3 and free.info["deam_steps"] <= 6


@pytest.mark.parametrize("seed", range(3))
def test_deam_on_random_graphs_is_valid_and_scores_the_observer_entropy(seed):
    from observers.cost_based import DEAMObserver

    G = _random_digraph(seed, integer=True)
    p = _problem_in_scc(G, seed)
    for rng in (None, np.random.default_rng(seed)):
        w = deam_path(p, rng)
        domain_of(p).validate(p, w)
        assert w.start == p.start and w.end == p.real_goal
        if not w.info["truncated"]:
            # the planner's per-step scores (nats) are DEAM's observer entropies (bits) after each step
            bits = DEAMObserver(p).entropy(w)[1:]
            np.testing.assert_allclose(w.info["entropies"], bits * math.log(2), atol=1e-9)
    soft = deam_path(p, np.random.default_rng(1), mode="softmax", tau=0.5)
    assert soft.end == p.real_goal
    again = deam_path(p, np.random.default_rng(1), mode="softmax", tau=0.5)
    assert soft.to_list() == again.to_list()


def test_learned_deam_learns_the_exact_q_values_on_a_graph(y_problem):
    pl = DEAMPlanner(q_source="learned", prune=-20.0)
    log = pl.train(y_problem, 150, np.random.default_rng(0))
    assert pl.q_tables.shape == (2, 5, y_problem.graph.max_out_degree)
    assert log["reached"][-20:].all()
    # γ = 1, α = 1: every explored move's real-goal entry is goal_reward + Q_exact = 100 - c(s, a) - d_R(s')
    f = graph_fields(y_problem)
    nbr, cost = f.nbr, f.edge_costs
    q = pl.q_tables[0]
    for s in range(5):
        if s == 3:  # the walk ends at R: its moves are never observed
            continue
        for a in range(nbr.shape[1]):
            if nbr[s, a] >= 0:
                assert q[s, a] == pytest.approx(100.0 - cost[s, a] - f.dist[0, nbr[s, a]], abs=1e-9)
            else:
                assert q[s, a] == -np.inf
    assert (log["cost"] >= 2.0).all()  # the edge weights walked: at least the optimal 2
    w = pl.plan(y_problem, np.random.default_rng(1))
    assert w.end == 3
    with pytest.raises(TrainingError, match="no tables"):
        DEAMPlanner(q_source="learned").plan(y_problem)


def test_learned_deam_tables_belong_to_one_graph(y_problem):
    pl = DEAMPlanner(q_source="learned")
    pl.train(y_problem, 5, np.random.default_rng(0))
    other = GraphProblem(RoadGraph.from_edges(5, Y_EDGES, directed=False), 0, (3, 4))
    with pytest.raises(TrainingError, match="call train"):
        pl.plan(other)
    a = DEAMPlanner(q_source="learned").train(y_problem, 20, np.random.default_rng(3))
    b = DEAMPlanner(q_source="learned").train(y_problem, 20, np.random.default_rng(3))
    assert all(np.array_equal(a[k], b[k]) for k in a)


# --------------------------------------------------------------------------------------------------
# Masters & Sardina
# --------------------------------------------------------------------------------------------------


def test_masters_sardina_hand_computed_on_the_y_graph(y_problem):
    p = y_problem
    # costdif_R = [0, -1, -0.8, -2, 0.2], costdif_F = [0, 1, -1, 0.2, -2]: truthful where F's is larger (M1), and R
    assert truthful_mask(p).tolist() == [False, True, False, True, False]
    plan = deception_plan(p)
    # g* = F; rmp = (optc(F, R) + optc(S, R) - optc(S, F)) / 2 = (2.2 + 2 - 2) / 2 = 1.1; walking F -> M2 -> R
    # while below 2.2 - 1.1 reaches R (truthful), one step back is M2 (not truthful): t = M2
    assert plan.fake_goal == 1 and plan.rmp == pytest.approx(1.1) and plan.target == 2
    assert ds_path(p, 1).to_list() == [0, 2, 4, 2, 3]
    assert ds_path(p, 1).info["cost"] == pytest.approx(4.2)
    assert ds_path(p, 2).to_list() == [0, 2, 3]
    assert ds_path(p, 3).to_list() == [0, 2, 3]
    assert ds_path(p, 4).to_list() == [0, 2, 3]
    assert truthful_fraction(p, ds_path(p, 1)) == 0.25  # only the last step, into R
    assert domain_of(p).ds_strategies == (1, 2, 3, 4)


def test_line_graph_matches_the_grid_strategies():
    # the grid's doctest corridor "....." from x=2 to goals x=0 (real) and x=4 as a path graph
    from dpp import GridMap, Problem

    g = RoadGraph.from_edges(5, [(i, i + 1, 1.0) for i in range(4)], directed=False)
    gp = GraphProblem(g, 2, (0, 4))
    grid = Problem(GridMap.from_string("....."), (2, 0), [(0, 0), (4, 0)], 0, 1.414)
    assert truthful_mask(gp).tolist() == truthful_mask(grid)[0].tolist()
    for k in (1, 2, 4):
        assert ds_path(gp, k).to_list() == [x for x, _ in ds_path(grid, k).to_list()]


def test_ds3_inflates_the_heuristic_on_the_real_goals_side():
    # S=(-2, 0) to t=(2, 0) over A=(0, 1) or B=(0, -1), every edge its straight-line length (κ = 1); rg above,
    # g* below.  Plain A* ties f = g + h exactly and pops A first (lower index), as ds2's walk (lowest slot) goes;
    # ds3 multiplies h(A) = √5 by 1.5 (A is nearer rg than g*), so B's f (2√5) is popped first and t is reached via B.
    xy = [(-2, 0), (0, 1), (0, -1), (2, 0), (0, 10), (0, -10)]
    edges = [(a, b, float(np.hypot(*np.subtract(xy[a], xy[b])))) for a, b in [(0, 1), (1, 3), (0, 2), (2, 3), (3, 4), (3, 5)]]
    p = GraphProblem(RoadGraph.from_edges(6, edges, coords=xy, directed=False), 0, (4, 5))
    plan = GraphDeceptionPlan(1, 0.0, 3, np.zeros(6, dtype=bool))
    assert heuristic_scale(p.graph) == pytest.approx(1.0)
    assert graph_astar(p.graph, 0, 3, np.hypot(*(np.asarray(xy, float) - xy[3]).T))[0].tolist() == [0, 1, 3]
    assert ds_path(p, 2, plan).to_list() == [0, 1, 3, 4]
    assert ds_path(p, 3, plan).to_list() == [0, 2, 3, 4]


def test_ds3_needs_coordinates_and_ds4_refuses_when_every_route_is_truthful(y_problem):
    bare = GraphProblem(RoadGraph.from_edges(5, Y_EDGES, directed=False), 0, (3, 4))
    with pytest.raises(PlanningError, match="no node coordinates; use ds1, ds2 or ds4"):
        ds_path(bare, 3)
    blocked = GraphDeceptionPlan(1, 1.1, 4, np.array([False, True, True, True, False]))
    with pytest.raises(PlanningError, match="every route from the start to the target node 4 crosses a truthful node"):
        ds_path(y_problem, 4, blocked)
    with pytest.raises(InvalidProblemError, match="needs a GraphDeceptionPlan"):
        ds_path(y_problem, 2, deception_plan)
    with pytest.raises(InvalidProblemError, match="1, 2, 3 or 4"):
        ds_path(y_problem, 5)
    # a fake goal with no way on to the real goal (one-way edges) cannot be g*
    one_way = GraphProblem(RoadGraph.from_edges(3, [(0, 1, 1), (0, 2, 1)]), 0, (1, 2))
    with pytest.raises(InvalidProblemError, match="no fake goal can reach the real goal"):
        ds_path(one_way, 1)


def _undirected_problem(seed: int, n_goals: int = 3, coords: bool = True) -> tuple[nx.Graph, GraphProblem]:
    rng = np.random.default_rng(seed)
    G = nx.random_geometric_graph(80, 0.2, seed=seed)
    G = G.subgraph(max(nx.connected_components(G), key=len)).copy()
    for a, b in G.edges:
        xy = np.subtract(G.nodes[a]["pos"], G.nodes[b]["pos"])
        G[a][b]["length"] = float(np.hypot(*xy) * rng.uniform(1.0, 1.5))  # roads are longer than the crow flies
    start = min(G.nodes, key=lambda v: sum(G.nodes[v]["pos"]))  # near the corner (0, 0); the goals far from it
    far = sorted(v for v in G.nodes if np.hypot(*np.subtract(G.nodes[v]["pos"], G.nodes[start]["pos"])) > 0.6)
    goals = rng.choice(far, size=n_goals, replace=False).tolist()
    return G, graph_problem(G, start, goals, true_goal=int(rng.integers(n_goals)), pos="pos" if coords else None)


@pytest.mark.parametrize("seed", range(4))
def test_masters_sardina_on_random_graphs_against_networkx(seed):
    G, p = _undirected_problem(seed)
    ids = p.graph.node_ids
    rg, s = p.node_id(p.real_goal), p.node_id(p.start)
    dist = {v: nx.single_source_dijkstra_path_length(G, v, weight="length") for v in [s] + [p.node_id(x) for x in p.goals]}
    fakes = [i for i in range(p.n_goals) if i != p.true_goal]
    gstar = min(fakes, key=lambda i: (dist[p.node_id(p.goals[i])][rg], i))
    plan = deception_plan(p)
    assert plan.fake_goal == gstar
    gs = p.node_id(p.goals[gstar])
    assert plan.rmp == pytest.approx((dist[gs][rg] + dist[s][rg] - dist[s][gs]) / 2, abs=1e-9)
    # truthful: rounded costdif of every fake goal above the real goal's (undirected: optc(n, g) = optc(g, n))
    cd = {i: {v: round((dist[p.node_id(x)][v] - dist[p.node_id(x)][s]) * 1000) for v in ids} for i, x in enumerate(p.goals)}
    want = [v == rg or (v not in {p.node_id(p.goals[i]) for i in fakes}
                        and all(cd[i][v] > cd[p.true_goal][v] for i in fakes)) for v in ids]
    assert truthful_mask(p).tolist() == want
    assert not plan.truthful[plan.target] and plan.truthful[p.real_goal]
    for k in (1, 2, 3, 4):
        w = ds_path(p, k, plan)
        domain_of(p).validate(p, w)
        assert w.start == p.start and w.end == p.real_goal and w.info["strategy"] == f"ds{k}"
        way = w.info["waypoint"]
        i = int(np.flatnonzero(w.vertices == way)[0])
        leg1, leg2 = w.prefix(i), w.vertices[i:]
        assert w.cost() == pytest.approx(w.info["cost"])
        assert p.walk(leg2).cost() == pytest.approx(dist[rg][ids[way]], abs=1e-9)  # t -> rg optimal
        if k in (1, 2):
            assert leg1.cost() == pytest.approx(dist[s][ids[way]], abs=1e-9)
        if k == 1:
            assert way == p.goals[gstar]
        if k == 4:  # the cheapest route to t that never enters a truthful node
            H = G.subgraph([v for j, v in enumerate(ids) if not plan.truthful[j]])
            assert not plan.truthful[leg1.vertices].any()
            assert leg1.cost() == pytest.approx(nx.shortest_path_length(H, s, ids[way], weight="length"), abs=1e-9)
        if k == 3:
            assert leg1.cost() >= dist[s][ids[way]] - 1e-9


@pytest.mark.parametrize("seed", range(3))
def test_the_straight_line_heuristic_is_consistent_and_astar_with_it_is_optimal(seed):
    G, p = _undirected_problem(seed)
    g = p.graph
    kappa = heuristic_scale(g)
    assert kappa >= 1.0  # lengths were drawn at 1 to 1.5 times the straight line
    t = p.goals[0]
    h = kappa * np.hypot(*(g.coords - g.coords[t]).T)
    tails = np.repeat(np.arange(g.n_nodes), g.out_degree)
    assert np.all(h[tails] <= g.weights + h[g.heads] + 1e-9)
    path, cost = graph_astar(g, p.start, t, h)
    assert cost == pytest.approx(graph_fields(p).dist[0, p.start], abs=1e-9) and path[-1] == t
    with pytest.raises(PlanningError, match="no node coordinates"):
        heuristic_scale(RoadGraph.from_edges(2, [(0, 1, 1.0)]))


# --------------------------------------------------------------------------------------------------
# cost differences
# --------------------------------------------------------------------------------------------------


def test_cost_differences_hand_computed_on_the_y_graph(y_problem):
    p, d = y_problem, domain_of(y_problem)
    w = p.walk([0, 2, 3])
    np.testing.assert_allclose(d.cost_differences(p, w, "minimal"), [[0, 0], [-0.8, -1], [-2, 0.2]], atol=1e-12)
    np.testing.assert_allclose(d.cost_differences(p, w, "simple"), [[0, 0], [0.2, 0], [0.2, 2.4]], atol=1e-12)
    # complex: without M2, R costs 2 (via M1) and F is cut off (inf); without R, R is gone (inf), F costs 2
    # through M2: R 1 + 1.2, F 1 + 1; through R: R 2.2, F 2.2 + 2.2
    np.testing.assert_allclose(d.cost_differences(p, w, "complex"), [[0, 0], [0.2, -np.inf], [-np.inf, 2.4]], atol=1e-12)
    np.testing.assert_array_equal(graph_costs_avoiding(p, [2, 3, 0]), [[2, np.inf], [np.inf, 2], [np.inf, np.inf]])
    with pytest.raises(InvalidTrajectoryError, match="starts at node 2"):
        d.cost_differences(p, p.walk([2, 3]), "complex")
    with pytest.raises(InvalidTrajectoryError, match="follows no edge"):
        d.cost_differences(p, p.walk([0, 3]), "simple")
    assert d.cost_differences(p, None, "complex").shape == (0, 2)


@pytest.mark.parametrize("seed", range(3))
def test_complex_cost_differences_equal_networkx_without_the_observed_node(seed):
    from observers import MastersSardinaObserver

    G = _random_digraph(seed, integer=seed != 1)
    p = _problem_in_scc(G, seed)
    walk = deam_path(p, np.random.default_rng(seed))
    got = domain_of(p).cost_differences(p, walk, "complex")
    s0 = p.node_id(p.start)
    goals = [p.node_id(x) for x in p.goals]
    walked = walk.arc_length()
    for i, n in enumerate(walk.nodes):
        here = _nx_cost_to_go_all(G, goals, n)
        through = walked[i] + here
        if i == 0:
            np.testing.assert_array_equal(got[0], np.where(np.isinf(through), np.inf, 0.0))
            continue
        if n == s0:
            avoid = np.full(len(goals), np.inf)
        else:
            H = G.copy()
            H.remove_node(n)
            reach = nx.single_source_dijkstra_path_length(H, s0, weight="length")
            avoid = np.array([reach.get(x, np.inf) for x in goals])
        with np.errstate(invalid="ignore"):
            want = np.where(np.isinf(through), np.inf, through - avoid)
        np.testing.assert_allclose(got[i], want, atol=1e-9)
    post = MastersSardinaObserver(p, "complex").posterior(walk)
    assert post.shape == (len(walk) + 1, p.n_goals) and np.allclose(post.sum(axis=1), 1.0)


def _nx_cost_to_go_all(G, goals, n) -> np.ndarray:
    out = []
    for x in goals:
        try:
            out.append(nx.shortest_path_length(G, n, x, weight="length"))
        except nx.NetworkXNoPath:
            out.append(np.inf)
    return np.array(out, dtype=float)


def test_q_values_kernel_has_one_column_per_out_edge_slot():
    # a hub of out-degree 10 (> the grid's 8): K.q_values returns (N, D) and reads each node's own edge costs
    g = RoadGraph.from_edges(12, [(0, i, float(i)) for i in range(1, 11)] + [(i, 11, 1.0) for i in range(1, 11)])
    d = graph_cost_to_go(g, [11])[0]
    nbr, cost = g.padded
    q = K.q_values(d, nbr, cost)
    assert q.shape == (12, 10)
    np.testing.assert_array_equal(q[0], -(np.arange(1, 11) + 1.0))
    assert np.isneginf(q[1, 1:]).all() and q[1, 0] == -1.0


def test_every_graph_planner_error_is_a_domain_error(y_problem):
    for call in (lambda: ds_path(GraphProblem(RoadGraph.from_edges(5, Y_EDGES, directed=False), 0, (3, 4)), 3),
                 lambda: DEAMPlanner(q_source="learned").plan(y_problem),
                 lambda: deam_path(y_problem, mode="softmax")):
        with pytest.raises(DPPError):
            call()
    assert planners.ds_path is ds_path
