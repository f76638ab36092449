"""The pirate setting on the graph domain: pirates on nodes, one out-edge per move.

Oracles: networkx Dijkstra on the road graph for the next-step tables (every step an out-edge on a
shortest path, ties to the lowest out-edge slot), hand-worked pursuits on a small graph built here
(derived in the comments), and the reference pirates of a placement rule whose outcome is known: under
``reach-25`` a pirate that heads for the true goal from the first move arrives long before the agent.
"""

from __future__ import annotations

import json

import networkx as nx
import numpy as np
import pytest

from dpp.builtin_problems import builtin_problem
from dpp.errors import DPPError, InvalidProblemError
from dpp.game.pirate import (PIRATE_RULES, PirateWorld, graph_next_step_table, moves_to_targets, pirate_rules_for,
                             pirate_space, simulate_pirates)
from dpp.game.pirate_capture import capture_by_rule, capture_probability, run_pirate_study
from dpp.game.protocol import PlannerAgent
from dpp.graphs import graph_problem
from observers.cost_based import AMObserver
from planners import honest_path
from planners.graph import graph_fields
from planners.honest import HonestPlanner

ROAD = "road-oakland-1"


@pytest.fixture(scope="module")
def road():
    return builtin_problem(ROAD)


def _small():
    """An undirected unit-weight graph (every edge costs 1; node ids are letters).

    The line ``s a b c g y z p`` (the honest walk is ``s a b c g``), with ``b - d - f``, ``b - m - n - f`` and
    ``p - k - f``.  Moves to g: c, y 1; b, z 2; a, d, m, p 3; s, f, k, n 4.  The fake goal f is 4 moves from
    s too (s a b d f).
    """
    G = nx.Graph()
    G.add_edges_from([("s", "a"), ("a", "b"), ("b", "c"), ("c", "g"),  # the honest walk
                      ("b", "d"), ("d", "f"),  # the fake goal f
                      ("g", "y"), ("y", "z"), ("z", "p"), ("p", "k"), ("k", "f"),
                      ("m", "b"), ("m", "n"), ("n", "f")], length=1.0)
    return graph_problem(G, "s", ["g", "f"], true_goal=0, name="small")


class _Believes:
    """An observer that names one goal in every row (its posterior is one-hot)."""

    def __init__(self, n_goals: int, goal: int) -> None:
        self.n_goals, self.goal = n_goals, goal

    def posterior(self, trajectory):
        b = np.zeros((len(trajectory) + 1, self.n_goals))
        b[:, self.goal] = 1.0
        return b


def test_small_graph_by_hand():
    p = _small()
    g = p.graph
    walk = honest_path(p)
    assert walk.nodes == ["s", "a", "b", "c", "g"]
    n = len(walk)
    true, fake = np.tile([1.0, 0.0], (n + 1, 1)), np.tile([0.0, 1.0], (n + 1, 1))
    m, pp = g.index("m"), g.index("p")
    # m, told g (m b c g): after the agent's move 1 (to a) it steps to b, the agent's next node; the agent
    # walks into it at step 2, on its way, long before the goal
    t = simulate_pirates(p, walk, true, [m])
    assert (t.captured, t.capture_step, t.reached_goal) == (True, 2, False)
    assert t.pirate_cells.shape == (2, 1) and [g.node_ids[i] for i in t.pirate_cells[:, 0]] == ["m", "b"]
    assert t.targets == [0]
    # m, told f (m n f): nowhere near the walk; it moves after the agent's moves 1-3: the agent arrives
    t = simulate_pirates(p, walk, fake, [m])
    assert (t.captured, t.reached_goal) == (False, True)
    assert [g.node_ids[i] for i in t.pirate_cells[:, 0]] == ["m", "n", "f", "f"]
    # p, told g (p z y g): on g after the agent's move 3, it waits there: captured on arrival (step 4) ...
    t = simulate_pirates(p, walk, true, [pp])
    assert (t.captured, t.capture_step) == (True, 4)
    assert [g.node_ids[i] for i in t.pirate_cells[:, 0]] == ["p", "z", "y", "g"]
    # ... but not under en-route, where the goal is a harbour; m meets the agent before it, so en-route
    # still captures there
    assert not simulate_pirates(p, walk, true, [pp], rule="en-route").captured
    assert simulate_pirates(p, walk, true, [m], rule="en-route").capture_step == 2
    # p told g one move late: toward f first (p k), then back (k p, p z): on z when the agent arrives
    late = true.copy()
    late[:2] = [0.0, 1.0]
    t = simulate_pirates(p, walk, late, [pp])
    assert not t.captured and [g.node_ids[i] for i in t.pirate_cells[:, 0]] == ["p", "k", "p", "z"]


def test_small_graph_trials_by_hand():
    """reach-25 starts on c or y (one move from g).  Toward g both wait on g: every omniscient pirate
    captures on arrival.  Toward f, c goes c b d f and stands on b when the agent steps there (step 2);
    y goes y z p k f, away from the walk.  So an observer that always names f captures exactly the
    trials that start on c, and the blind pirate those that start on c or draw g."""
    p = _small()
    g = p.graph
    res = capture_by_rule(p, PlannerAgent(HonestPlanner()), _Believes(2, 1), ["reach-25"], trials=24,
                          seed=5)["reach-25"]
    assert {g.node_ids[i] for i in PirateWorld.of(p, "reach-25").start_cells} == {"c", "y"}
    on_c = res.starts[:, 0] == g.index("c")
    assert 0 < on_c.sum() < 24
    np.testing.assert_array_equal(res.captured, on_c)
    assert [s for s, c in zip(res.capture_steps, on_c) if c] == [2] * int(on_c.sum())
    assert res.reference["omniscient"].all()
    # the blind pirate's goal per trial: the third child of trial i's stream (pirate_capture's streams)
    drawn = [int(np.random.default_rng(child.spawn(3)[2]).integers(2))
             for child in np.random.SeedSequence(5).spawn(24)]
    np.testing.assert_array_equal(res.reference["blind"], on_c | (np.array(drawn) == 0))


def test_small_graph_start_nodes_and_reach():
    p = _small()
    g = p.graph
    w = PirateWorld.of(p, "anywhere")
    names = {g.node_ids[i] for i in w.start_cells}
    assert names == set(g.node_ids) - {"s", "g", "f"}  # every node reaches both goals; not start or goal
    # T* = the honest walk's edges (4); reach-50: 2 ± 0.2 moves from g, reach-75: 3 ± 0.2
    t_star = len(honest_path(p))
    assert w.moves[0, p.start] == t_star == 4
    assert {g.node_ids[i] for i in PirateWorld.of(p, "reach-50").start_cells} == {"b", "z"}
    assert {g.node_ids[i] for i in PirateWorld.of(p, "reach-75").start_cells} == {"a", "d", "m", "p"}
    # no-head-start: at least the start's 4 moves (unit weights: cost = moves) from g, not f
    assert {g.node_ids[i] for i in PirateWorld.of(p, "no-head-start").start_cells} == {"k", "n"}
    guards = PirateWorld.of(p, "guards")
    assert guards.start_cells.tolist() == [g.index("f")]


def test_ties_go_to_the_lowest_out_edge_slot():
    """Two routes of equal cost from node 0 to node 3: the step goes to the lowest slot (the lower head),
    also where float rounding makes the two sums differ (0.3 + 0.2 + 0.1 against 0.1 + 0.2 + 0.3)."""
    from dpp.graphs import RoadGraph

    diamond = RoadGraph.from_edges(4, [(0, 2, 1.0), (0, 1, 1.0), (1, 3, 1.0), (2, 3, 1.0)])
    dist = np.array([[2.0, 1.0, 1.0, 0.0]])
    assert graph_next_step_table(diamond, dist).tolist() == [[1, 3, 3, 3]]
    g = RoadGraph.from_edges(6, [(0, 1, 0.3), (1, 4, 0.2), (4, 3, 0.1), (0, 2, 0.1), (2, 5, 0.2), (5, 3, 0.3)])
    p = graph_problem(g, 0, [3, 4])
    dist = graph_fields(p).dist
    assert 0.3 + dist[0, 1] > 0.1 + dist[0, 2]  # unsnapped, slot 1 (head 2) would look shorter
    assert graph_next_step_table(g, dist)[0, 0] == 1
    assert moves_to_targets(graph_next_step_table(g, dist), dist)[0].tolist() == [3, 2, 2, 0, 1, 1]


def test_next_steps_against_networkx(road):
    """Every step of the table is an out-edge on a shortest path (networkx Dijkstra), the lowest slot of
    the equally short ones; the move counts are those of walking the table."""
    g = road.graph
    G = g.to_networkx()
    dist = graph_fields(road).dist
    table = graph_next_step_table(g, dist)
    nbr, cost = g.padded
    moves = moves_to_targets(table, dist)
    for k, goal in enumerate(road.goals):
        d = nx.single_source_dijkstra_path_length(G.reverse(), g.node_ids[goal], weight="weight")
        for i in range(g.n_nodes):
            di = d.get(g.node_ids[i], np.inf)
            np.testing.assert_allclose(dist[k, i], di, rtol=1e-12)
            if i == goal or not np.isfinite(di):
                assert table[k, i] == i and moves[k, i] == (0 if i == goal else -1)
                continue
            j = int(table[k, i])
            slots = [s for s in range(nbr.shape[1]) if nbr[i, s] >= 0
                     and abs(cost[i, s] + d.get(g.node_ids[nbr[i, s]], np.inf) - di) < 1e-6]
            assert slots and nbr[i, slots[0]] == j  # the lowest slot among the shortest
            assert G.has_edge(g.node_ids[i], g.node_ids[j])
            walked, cur, steps = 0.0, i, 0
            while cur != goal:
                nxt = int(table[k, cur])
                walked += G.edges[g.node_ids[cur], g.node_ids[nxt]]["weight"]
                cur, steps = nxt, steps + 1
            assert walked == pytest.approx(di, rel=1e-9) and steps == moves[k, i]
    # T* of the reach rules: the honest walk's number of edges
    assert moves[road.true_goal, road.start] == len(honest_path(road))


def test_reference_pirates_on_a_road(road):
    """reach-25: a pirate a quarter of the honest walk's edges from G*, told G* from the first move,
    waits there for the agent; the blind one heads for G* only when its draw names it (1/3 here)."""
    agent = PlannerAgent(HonestPlanner(tie_break="random"))
    res = capture_probability(road, agent, AMObserver(road), trials=60, seed=1, rule="reach-25")
    ref = res.reference_capture
    assert ref["omniscient"] >= 0.95
    assert ref["blind"] <= 0.6 and ref["omniscient"] - ref["blind"] >= 0.35
    assert res.starts.shape == (60, 1)
    w = PirateWorld.of(road, "reach-25")
    assert np.isin(res.starts, w.start_cells).all()
    t_star = w.moves[road.true_goal, road.start]
    assert np.all(np.abs(w.moves[road.true_goal, w.start_cells] - 0.25 * t_star) <= 0.05 * t_star + 1e-9)
    # the AM observer on the honest walk never names G* before the end here (a tie with another goal
    # goes to the lower index): its pirates do no better than the blind one
    assert res.probability <= ref["blind"]


def test_observer_guided_pirates_tell_honest_from_deceptive():
    """road-aguascalientes-2 under reach-25: the AM observer names G* early on the honest walk, so its
    pirates capture it as often as the omniscient one; Masters & Sardina's ds2 keeps a wrong goal the
    most probable until late, and the same pirates, from the same start nodes, miss it."""
    from dpp.game.registry import make_agent

    p = builtin_problem("road-aguascalientes-2")
    obs = AMObserver(p)
    honest = capture_probability(p, make_agent("honest", p, 0), obs, trials=40, seed=0, rule="reach-25")
    ds2 = capture_probability(p, make_agent("ds2", p, 0), obs, trials=40, seed=0, rule="reach-25")
    assert honest.probability >= 0.95 and honest.reference_capture["omniscient"] >= 0.95
    assert ds2.probability <= 0.05 and ds2.reference_capture["omniscient"] >= 0.95
    np.testing.assert_array_equal(honest.starts, ds2.starts)  # the same trials' start nodes


def test_deterministic_under_a_seed(road):
    agent, obs = PlannerAgent(HonestPlanner(tie_break="random")), AMObserver(road)
    a = capture_by_rule(road, agent, obs, None, trials=25, pirates=2, seed=7, told=(0.5,))
    b = capture_by_rule(road, agent, obs, None, trials=25, pirates=2, seed=7, told=(0.5,))
    c = capture_by_rule(road, agent, obs, ["anywhere"], trials=25, pirates=2, seed=8)
    assert list(a) == list(pirate_rules_for(road))  # the default: every rule that runs on a graph
    for r in a:
        assert json.dumps(a[r].to_dict(per_trial=True)) == json.dumps(b[r].to_dict(per_trial=True))
        np.testing.assert_array_equal(a[r].starts, b[r].starts)
    assert a["anywhere"].starts.shape == (25, 2)
    assert not np.array_equal(a["anywhere"].starts, c["anywhere"].starts)
    # two pirates per trial start on distinct nodes
    assert all(len(set(row)) == 2 for row in a["anywhere"].starts.tolist())


def test_radius_rules_refused_on_graphs(road):
    assert "reach-50-r1" not in pirate_rules_for(road)
    assert set(pirate_rules_for(road)) == set(PIRATE_RULES) - {"reach-50-r1"}
    assert pirate_rules_for(builtin_problem("standard-49")) == PIRATE_RULES
    with pytest.raises(InvalidProblemError, match=r"reach-50-r1.*same node.*reach-50, reach-75"):
        PirateWorld.of(road, "reach-50-r1")
    walk = honest_path(road)
    b = AMObserver(road).posterior(walk)
    with pytest.raises(InvalidProblemError, match="reach-50-r1"):
        simulate_pirates(road, walk, b, [int(PirateWorld.of(road).start_cells[0])], rule="reach-50-r1")
    agent = PlannerAgent(HonestPlanner())
    with pytest.raises(InvalidProblemError, match="without a radius"):
        capture_by_rule(road, agent, AMObserver(road), ["anywhere", "reach-50-r1"], trials=2)
    with pytest.raises(DPPError, match="not a node index"):
        simulate_pirates(road, walk, b, [road.graph.n_nodes])


def test_calibration_study_on_a_graph_skips_radius_rules(road):
    study = run_pirate_study(road, PlannerAgent(HonestPlanner()), AMObserver(road), interactions=(0,), trials=5,
                             calibrate=True)
    assert set(study.by_rule) == set(pirate_rules_for(road))
    assert study.results[0].trials == 5


def test_plane_has_no_pirates():
    from dpp.continuous import ContinuousProblem

    cls = ContinuousProblem
    p = object.__new__(cls)  # the domain lookup needs only the type
    with pytest.raises(InvalidProblemError, match="discrete moves"):
        pirate_space(p)


def test_cli_pirate_on_a_road(capsys):
    from dpp.cli import main

    rc = main(["pirate", "--problem", ROAD, "--method", "honest", "--observer", "am", "--interactions", "0",
               "--trials", "12", "--pirate-rule", "reach-25", "--json", "--no-progress"])
    assert rc == 0
    s = json.loads(capsys.readouterr().out)
    assert s["problem"] == ROAD and s["pirate_rule"] == "reach-25"
    assert s["reference_capture"]["omniscient"]["0"] == 1.0
    assert main(["pirate", "--problem", ROAD, "--method", "honest", "--observer", "am", "--interactions", "0",
                 "--trials", "2", "--pirate-rule", "reach-50-r1", "--no-progress"]) != 0
    assert "without a radius" in capsys.readouterr().err
