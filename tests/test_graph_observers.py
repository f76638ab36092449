"""The observers on the graph domain: the learned observer's features (against hand-computed values and
networkx shortest paths) and pretraining walks, pretraining, the rational-observer check, updates and
files on a small road-like graph, and the cost-based observers against posteriors computed by hand."""

from __future__ import annotations

import json

import networkx as nx
import numpy as np
import pytest

import planners  # noqa: F401  (registers the shipped domains)
from dpp import graph_problem
from dpp.builtin_problems import builtin_problem
from dpp.domain import domain_of
from dpp.errors import InvalidProblemError, InvalidTrajectoryError, ObserverFileError, TrainingError
from dpp.graphs import GraphProblem, GraphTrajectory, RoadGraph
from observers import AMObserver, DEAMObserver, MastersSardinaObserver
from observers.lstm import LSTMObserver, LSTMObserverConfig, n_step_features, trajectory_features
from observers.pretrain import (DataConfig, TrainConfig, TrajectorySet, ends_on_a_route_to_another_goal,
                                generate_pretraining_data, heldout_from_info, pretrain)
from observers.rational import rational_check, trajectory_suite
from planners import am_path, honest_path

pytestmark = pytest.mark.usefixtures("one_torch_thread")

ALL = ("cell", "move", "offsets", "distance", "progress", "costs", "edges")

# -- a hand-made graph --------------------------------------------------------------------------------
#: Seven nodes with coordinates; edges both ways except the one-way 0 -> 5 and 4 -> 6 (6 is a sink).
XY = {0: (0.0, 0.0), 1: (1.0, 0.0), 2: (3.0, 0.0), 3: (1.0, 1.5), 4: (3.0, 1.0), 5: (0.0, 2.0), 6: (4.0, 1.0)}
BOTH = [(0, 1, 1.0), (1, 2, 2.0), (1, 3, 1.5), (2, 4, 1.0), (3, 4, 2.5), (3, 5, 1.0)]
ONE_WAY = [(0, 5, 4.0), (4, 6, 1.0)]


def hand_graph(with_pos: bool = True) -> nx.DiGraph:
    G = nx.DiGraph(name="hand")
    for v, xy in XY.items():
        G.add_node(v, **({"pos": xy} if with_pos else {}))
    for a, b, w in BOTH:
        G.add_edge(a, b, length=w)
        G.add_edge(b, a, length=w)
    for a, b, w in ONE_WAY:
        G.add_edge(a, b, length=w)
    return G


@pytest.fixture(scope="module")
def hand():
    return graph_problem(hand_graph(), 0, [4, 5, 6], weight="length", pos="pos")


def nx_cost_to_go(G: nx.DiGraph, goals) -> np.ndarray:
    """The oracle: d_g(v) by networkx Dijkstra on the reversed graph, (G, N), inf where unreachable."""
    out = np.full((len(goals), G.number_of_nodes()), np.inf)
    for k, g in enumerate(goals):
        for v, d in nx.single_source_dijkstra_path_length(G.reverse(), g, weight="length").items():
            out[k, v] = d
    return out


# -- a road-like graph --------------------------------------------------------------------------------
def road_graph(seed: int = 3, n: int = 14, scale: float = 1.0) -> nx.Graph:
    """A jittered n x n street lattice (100 m blocks) with some streets missing and lengths a little above
    the straight line, as roads are; connected."""
    rng = np.random.default_rng(seed)
    G = nx.grid_2d_graph(n, n)
    pos = {v: (100.0 * v[0] + rng.normal(0, 12), 100.0 * v[1] + rng.normal(0, 12)) for v in G.nodes}
    edges = list(G.edges)
    for k in rng.permutation(len(edges))[: len(edges) // 8]:
        a, b = edges[k]
        G.remove_edge(a, b)
        if not nx.is_connected(G):
            G.add_edge(a, b)
    nx.set_node_attributes(G, pos, "pos")
    for a, b in G.edges:
        G.edges[a, b]["length"] = scale * float(np.hypot(*np.subtract(pos[a], pos[b])) * rng.uniform(1.0, 1.25))
    G.graph["name"] = "test-roads"
    return G


ROAD_START, ROAD_GOALS = (7, 0), [(0, 13), (13, 12), (6, 13)]


@pytest.fixture(scope="module")
def road():
    return graph_problem(road_graph(), ROAD_START, ROAD_GOALS, weight="length", pos="pos", name="test-roads")


CFG = LSTMObserverConfig(hidden=32, head_hidden=16, seed=5)
DATA = DataConfig(n_honest=10, n_noisy=10, n_varied=30, seed=5)
TRAIN = TrainConfig(epochs=25, lr=5e-3, patience=5, seed=5, threads=1)


@pytest.fixture(scope="module")
def data(road):
    return generate_pretraining_data(road, DATA)


@pytest.fixture(scope="module")
def learned(road, data):
    return pretrain(road, CFG, train_config=TRAIN, data=data)


# -- features ---------------------------------------------------------------------------------------
def test_features_measure_the_graph(hand):
    """Every group against values computed here from the coordinates and networkx's shortest paths."""
    d = nx_cost_to_go(hand_graph(), [4, 5, 6])
    assert d[0, 0] == 4.0 and d[1, 0] == 3.5 and d[2, 0] == 5.0 and np.isinf(d[:2, 6]).all()  # by hand
    walk = hand.walk([0, 1, 3, 4, 6])
    tables = domain_of(hand).observer_tables(hand, False)
    step, goal = trajectory_features(hand, walk, ALL, tables)
    assert step.shape == (5, n_step_features(ALL, 3, hand)) == (5, 2 + 2 + 6 + 3 + 3 + 3 + 3 * 4)
    xy = np.array([XY[v] for v in walk.vertices])
    gxy = np.array([XY[g] for g in (4, 5, 6)])
    S = 4.0  # the bounding box is 4 x 2
    np.testing.assert_allclose(step[:, 0:2], 2 * xy / S - 1, atol=1e-6)  # cell
    med = np.median([np.hypot(*np.subtract(XY[a], XY[b])) for a, b, _ in BOTH + BOTH + ONE_WAY])  # 14 edges
    np.testing.assert_allclose(step[1:, 2:4], np.diff(xy, axis=0) / med, atol=1e-6)  # move
    assert not step[0, 2:4].any()
    off = (gxy[None] - xy[:, None]) / S
    np.testing.assert_allclose(step[:, 4:10], off.reshape(5, 6), atol=1e-6)  # offsets
    np.testing.assert_allclose(step[:, 10:13], np.hypot(off[..., 0], off[..., 1]), atol=1e-6)  # distance
    ctg = d[:, walk.vertices].T
    cost = np.array([1.0, 1.5, 2.5, 1.0])
    with np.errstate(invalid="ignore"):
        prog = np.clip((ctg[:-1] - ctg[1:]) / cost[:, None], -1, 1)
    prog[3, :2] = -1.0  # 4 -> 6 leaves the region from which goals 4 and 5 are reached
    np.testing.assert_allclose(step[1:, 13:16], prog, atol=1e-6)  # progress
    assert not step[0, 13:16].any()
    top = d[np.isfinite(d)].max()
    np.testing.assert_allclose(step[:, 16:19], np.where(np.isfinite(ctg), ctg / top, 1.5), atol=1e-6)  # costs
    # edges at node 1: out-edges by head 0, 2, 3; Q-difference / edge cost for goals 4, 5, 6, then the mask
    edges = step[1, 19:].reshape(-1)
    want = []
    for head, c in ((0, 1.0), (2, 2.0), (3, 1.5)):
        want += list(np.clip((c + d[:, head] - d[:, 1]) / c, 0, 2))
    np.testing.assert_allclose(edges[:9], want, atol=1e-6)
    np.testing.assert_allclose(edges[9:], [1, 1, 1])
    assert edges[3] == 0.0  # slot 1 (1 -> 2) is optimal towards goal 4
    at0 = step[0, 19:]
    np.testing.assert_allclose(at0[9:], [1, 1, 0])  # node 0 has two out-edges: the third slot is padding
    assert not at0[6:9].any()
    at4 = step[3, 19:]  # node 4: heads 2, 3, 6; stepping to the sink 6 strands goals 4 and 5 (capped at 2)
    np.testing.assert_allclose(at4[6:9], [2.0, 2.0, 0.0], atol=1e-6)
    # the head: the goals' normalised coordinates, the offsets, the distances
    np.testing.assert_allclose(goal[:, :, 0:2], np.broadcast_to(2 * gxy / S - 1, (5, 3, 2)), atol=1e-6)
    np.testing.assert_allclose(goal[:, :, 2:4], off, atol=1e-6)
    np.testing.assert_allclose(goal[:, :, 4], step[:, 10:13], atol=1e-6)


def test_features_are_causal(road):
    d = domain_of(road)
    tables = d.observer_tables(road, True)
    rng = np.random.default_rng(0)
    a = honest_path(road, 0, beta=1.0 / 100, rng=rng)
    step, goal = d.observer_features(road, a, ALL, tables)
    assert step.shape == (len(a) + 1, d.observer_width(road, ALL, tables)) and step.dtype == np.float32
    assert np.isfinite(step).all() and np.isfinite(goal).all()
    for k in (0, 1, len(a) // 2, len(a) - 1):
        s2, g2 = d.observer_features(road, a.prefix(k), ALL, tables)
        np.testing.assert_array_equal(s2, step[: k + 1])
        np.testing.assert_array_equal(g2, goal[: k + 1])
    # a walk that shares the first k + 1 nodes and then goes elsewhere: the same first k + 1 rows
    k = len(a) // 2
    b = road.walk(np.concatenate([a.vertices[: k + 1], honest_path(road, 2, start=int(a.vertices[k])).vertices[1:]]))
    assert b.vertices[k + 1] != a.vertices[k + 1]
    s3, g3 = d.observer_features(road, b, ALL, tables)
    assert not np.array_equal(s3[k + 1], step[k + 1])
    np.testing.assert_array_equal(s3[: k + 1], step[: k + 1])
    np.testing.assert_array_equal(g3[: k + 1], goal[: k + 1])


def test_bad_walks_and_groups_are_refused(hand):
    d = domain_of(hand)
    tables = d.observer_tables(hand, False)
    with pytest.raises(InvalidTrajectoryError, match="follows no edge"):
        d.observer_features(hand, hand.walk([0, 2]), ALL, tables)
    with pytest.raises(InvalidTrajectoryError, match="outside 0..6"):
        d.observer_features(hand, GraphTrajectory.from_vertices([0, 9]), ALL, tables)
    with pytest.raises(TrainingError, match="largest out-degree"):
        d.observer_step_width(ALL, 3)
    assert d.observer_step_width(ALL[:-1], 3) == 2 + 2 + 6 + 3 + 3 + 3
    # the grid and the plane do not offer the out-edge group, and say so
    for name in ("drl-13", "drl-13-c"):
        p = builtin_problem(name)
        with pytest.raises(TrainingError, match=r"\['edges'\] are not offered in the (grid|continuous) domain"):
            LSTMObserver(p, LSTMObserverConfig(hidden=4, head_hidden=4, features=("cell", "move", "edges")))
        with pytest.raises(TrainingError, match="not offered"):
            trajectory_features(p, honest_path(p), ("cell", "move", "edges"))


def test_a_graph_without_coordinates(hand):
    p = graph_problem(hand_graph(with_pos=False), 0, [4, 5, 6], weight="length", pos=None)
    assert p.graph.coords is None
    walk = p.walk([0, 1, 3, 4])
    with pytest.raises(TrainingError, match="no node coordinates.*'offsets', 'distance'"):
        trajectory_features(p, walk, ("cell", "move", "offsets", "distance"))
    feats = ("cell", "move", "progress", "costs", "edges")
    step, goal = trajectory_features(p, walk, feats)
    with_xy, goal_xy = trajectory_features(hand, walk, feats)
    assert not step[:, :4].any() and not goal[..., :4].any()  # no geometry: zeros
    np.testing.assert_array_equal(step[:, 4:], with_xy[:, 4:])  # the cost-based groups are the same
    np.testing.assert_allclose(goal[..., 4], step[:, 7:10])  # the head's distance is the normalised cost-to-go
    obs = LSTMObserver(p, LSTMObserverConfig(hidden=4, head_hidden=4, features=feats))
    assert obs.posterior(walk).shape == (4, 3)


# -- the domain's scales ------------------------------------------------------------------------------
def test_size_and_step_scales(hand, road):
    d = domain_of(hand)
    ctg = nx_cost_to_go(hand_graph(), [4, 5, 6])
    assert d.size_scale(hand) == pytest.approx(ctg[np.isfinite(ctg)].max()) == 5.0  # d_6(0): 0 -> 1 -> 2 -> 4 -> 6
    assert d.step_scale(hand) == pytest.approx(np.median([w for *_, w in BOTH + BOTH + ONE_WAY])) == 1.25
    assert d.step_scale(road) == pytest.approx(np.median(road.graph.weights)) and d.step_scale(road) > 50
    # the grid's and the plane's: as before (max(width, height), one unit)
    for name in ("drl-13", "drl-13-c"):
        p = builtin_problem(name)
        assert domain_of(p).size_scale(p) == 49.0 and domain_of(p).step_scale(p) == 1.0


# -- pretraining walks ----------------------------------------------------------------------------------
def test_pretraining_walks(road):
    d = domain_of(road)
    c = DataConfig(n_honest=3, n_noisy=4, n_varied=6, seed=2)
    min_cost = 0.4 * d.size_scale(road)
    walks, labels, kinds = d.pretraining_walks(road, c, np.random.default_rng(2), min_cost)
    assert len(walks) == len(labels) == len(kinds) == 3 * 13
    assert kinds[:13] == ["honest"] * 3 + ["noisy"] * 4 + ["varied-honest", "varied-noisy"] * 3
    dist = domain_of(road).cost_to_go_along
    for w, g, k in zip(walks, labels, kinds):
        d.validate(road, w)
        assert w.end == road.goals[g]
        d0 = dist(road, w.prefix(0))[0, g]
        if k.startswith("varied"):
            assert d0 >= min_cost and w.start not in road.goals
        else:
            assert w.start == road.start
        if k.endswith("honest"):
            assert w.cost() == pytest.approx(d0)  # optimal
    noisy = [(w, g) for w, g, k in zip(walks, labels, kinds) if k == "noisy"]
    assert any(w.cost() > d.optimal_cost(road, g) * 1.01 for w, g in noisy)  # real noise at beta per typical step
    # beta is per typical step: the same graph in other units (weights x 1000) gives the very same walks
    big = graph_problem(road_graph(scale=1000.0), ROAD_START, ROAD_GOALS, weight="length", pos="pos")
    again, _, _ = domain_of(big).pretraining_walks(big, c, np.random.default_rng(2), 0.4 * d.size_scale(big))
    assert [w.to_list() for w in again] == [w.to_list() for w in walks]
    with pytest.raises(InvalidProblemError, match="lower DataConfig.min_start_cost"):
        d.pretraining_walks(road, c, np.random.default_rng(2), 2.0 * d.size_scale(road))


def test_pretraining_data_split(road, data):
    train, held = data
    assert set(train.kinds) | set(held.kinds) == {"honest", "noisy", "varied-honest", "varied-noisy"}
    seen = {(t.vertices.tobytes(), int(lab)) for t, lab in zip(train.trajectories, train.labels)}
    assert not any((t.vertices.tobytes(), int(lab)) in seen for t, lab in zip(held.trajectories, held.labels))


def test_ends_on_a_route_to_another_goal_against_networkx(hand):
    # goal 4 lies on the optimal route from 0 to goal 6 (exactly), goal 5 on no other goal's route
    walks = [honest_path(hand, g) for g in range(3)]
    assert ends_on_a_route_to_another_goal(hand, walks, [0, 1, 2]).tolist() == [True, False, False]
    ctg = nx_cost_to_go(hand_graph(), [4, 5, 6])
    assert ctg[0, 0] + ctg[2, 4] == ctg[2, 0]


# -- the learned observer -------------------------------------------------------------------------------
def test_the_learned_observer_passes_the_check_and_the_shuffled_control_fails(road, learned, data):
    obs, report = learned
    assert report.accuracy[0.7]["learned"] >= 0.8, report.table()
    suite, skipped = trajectory_suite(road, seed=0)
    assert {k for k, _, _ in suite} == {"honest", "noisy", "am", "deam", "ds1", "ds2", "ds3", "ds4"} and not skipped
    rep = rational_check(obs, road, suite=suite)
    assert rep.passed, rep.summary()
    assert rep.argmax_agreement >= 0.8 and not rep.beta_at_bound
    # the suite's noisy walks are noisy at beta = 2 per typical step (a beta of 2 per metre would be optimal)
    noisy = [(t, g) for k, t, g in suite if k == "noisy"]
    assert len(noisy) == 2 * road.n_goals
    assert any(t.cost() > 1.001 * domain_of(road).optimal_cost(road, g) for t, g in noisy)
    rng = np.random.default_rng(0)
    train, held = data
    bad = (TrajectorySet(train.trajectories, rng.permutation(train.labels), train.kinds),
           TrajectorySet(held.trajectories, rng.permutation(held.labels), held.kinds))
    shuffled = pretrain(road, CFG, train_config=TRAIN, data=bad)[0]
    assert not rational_check(shuffled, road, suite=suite, heldout=held).passed


def test_predict_update_save_and_load(road, learned, tmp_path):
    obs, _ = learned
    t = am_path(road)
    post = obs.posterior(t)
    assert post.shape == (len(t) + 1, 3) and np.allclose(post.sum(axis=1), 1.0)
    for k in (0, 3, len(t) // 2):
        assert np.allclose(obs.predict(t.prefix(k)), post[k], atol=1e-6)
    path = tmp_path / "obs.pt"
    obs.save(path)
    back = LSTMObserver.load(path, road)
    np.testing.assert_allclose(back.posterior(t), post, atol=1e-7)
    trajs, labels = back.rehearsal_trajectories()
    assert isinstance(trajs[0], GraphTrajectory) and len(trajs) == obs.n_rehearsal
    assert [w.to_list() for w in trajs] == [w.to_list() for w in obs.rehearsal_trajectories()[0]]
    assert back.pretraining_data_sha256() == obs.pretraining_data_sha256()
    held = heldout_from_info(back)
    assert [w.to_list() for w in held.trajectories] == [w.to_list() for w in heldout_from_info(obs).trajectories]
    import torch

    rec = torch.load(path, weights_only=True)["problem"]
    assert rec["kind"] == "graph" and rec["nodes"] == road.graph.n_nodes and rec["goals"] == list(road.goals)
    # another graph of the same size, another domain, other goals: refused, by name
    other = graph_problem(road_graph(seed=4), ROAD_START, ROAD_GOALS, weight="length", pos="pos")
    with pytest.raises(ObserverFileError, match="edges, weights or coordinates differ"):
        LSTMObserver.load(path, other)
    with pytest.raises(ObserverFileError, match="trained on map 'test-roads'"):
        LSTMObserver.load(path, builtin_problem("drl-13"))
    with pytest.raises(ObserverFileError, match="goals"):
        LSTMObserver.load(path, graph_problem(road_graph(), ROAD_START, ROAD_GOALS[::-1], weight="length", pos="pos"))
    # the update operator learns on a graph walk (with rehearsal), the original is untouched
    clone = obs.with_config(rehearsal_ratio=2.0, update_steps=3)
    loss = clone.update(t, road.true_goal)
    assert np.isfinite(loss) and clone.n_updates == 1 and not np.allclose(clone.posterior(t), post)
    assert np.allclose(obs.posterior(t), post)
    with pytest.raises(InvalidTrajectoryError):
        obs.update(road.walk([road.start, road.goals[0]]), 0)


def test_the_observer_cache_on_a_graph(road, tmp_path):
    from observers.cache import observer_cache_key, observer_configs, pretrained_observer

    configs = observer_configs(0, quick=True)
    key = observer_cache_key(road, *configs, 0)
    other = graph_problem(road_graph(seed=4), ROAD_START, ROAD_GOALS, weight="length", pos="pos")
    assert observer_cache_key(other, *configs, 0) != key
    lines: list[str] = []
    obs, k1 = pretrained_observer(road, quick=True, cache_dir=tmp_path, log=lines.append)
    again, k2 = pretrained_observer(road, quick=True, cache_dir=tmp_path, log=lines.append)
    assert k1 == k2 == key and (tmp_path / "observers" / f"{key}.pt").is_file()
    assert "pretrained the LSTM observer on test-roads" in lines[0] and lines[1].startswith("loaded")
    assert again.weights_sha256() == obs.weights_sha256()


def test_observer_train_and_check_on_the_command_line(road, learned, tmp_path, monkeypatch, capsys):
    import dpp.cli.common as common
    from dpp.cli import main

    real = common.builtin_problem
    monkeypatch.setattr(common, "builtin_problem", lambda name, *a: road if name == "test-roads" else real(name, *a))
    path = tmp_path / "obs.pt"
    learned[0].save(path)
    assert main(["observer", "check", "--observer", str(path), "--problem", "test-roads", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["passed"] and {"honest", "noisy", "am"} <= set(rep["argmax_agreement_by_kind"])
    out = tmp_path / "small.pt"
    assert main(["observer", "train", "--problem", "test-roads", "--out", str(out), "--trajectories", "8",
                 "--epochs", "2", "--hidden", "8", "--quiet", "--json"]) == 0
    train = json.loads(capsys.readouterr().out)
    assert train["n_train"] + train["n_heldout"] > 0 and "ends_on_route" in train["end_ambiguity"]
    assert LSTMObserver.load(out, road).config.hidden == 8


# -- the cost-based observers against posteriors computed by hand ---------------------------------------
def test_cost_based_observers_against_hand_posteriors(hand):
    walk = hand.walk([0, 1, 3, 4, 6])
    d = nx_cost_to_go(hand_graph(), [4, 5, 6])[:, walk.vertices].T  # (5, 3)
    walked = np.array([0.0, 1.0, 2.5, 5.0, 6.0])
    with np.errstate(invalid="ignore"):
        delta = -(walked[:, None] + d - d[:1])  # AM's divergence: minus the summed Q-differences
    delta[4, :2] = -np.inf  # the sink: goals 4 and 5 can no longer be reached
    # the observers' rationality is per typical step, the median edge weight: beta per step = beta * unit
    unit = float(np.median(hand.graph.weights))
    assert domain_of(hand).step_scale(hand) == unit
    for beta in (1.0, 0.3):
        z = np.exp(beta * np.where(np.isfinite(delta), delta, -np.inf))
        np.testing.assert_allclose(AMObserver(hand, beta=beta * unit).posterior(walk), z / z.sum(1, keepdims=True), atol=1e-12)
    # so a change of the weights' unit (metres to millimetres) leaves every cost-based posterior as it was
    g = hand.graph
    milli = GraphProblem(RoadGraph(g.indptr, g.heads, g.weights * 1000.0, g.node_ids, g.coords, "milli"),
                         hand.start, hand.goals, hand.true_goal)
    for make in (AMObserver, DEAMObserver, lambda p: MastersSardinaObserver(p, "simple")):
        np.testing.assert_allclose(make(milli).posterior(milli.walk(walk.vertices)), make(hand).posterior(walk), atol=1e-12)
    np.testing.assert_allclose(DEAMObserver(hand).posterior(walk), AMObserver(hand).posterior(walk), atol=1e-12)
    # after 0 -> 1 -> 3 (cost 2.5): goal 5 is on course (Δ = 0), goal 4 is 1 off (2.5 + 2.5 - 4), goal 6 too
    assert delta[2].tolist() == [-1.0, 0.0, -1.0]
    post = AMObserver(hand, beta=unit).posterior(walk)[2]
    assert post == pytest.approx(np.array([np.e ** -1, 1.0, np.e ** -1]) / (1 + 2 * np.e ** -1))
    # Masters & Sardina: simple Δ = walked + d_g(n) - d_g(s0), minimal Δ = d_g(n) - d_g(s0); likelihood
    # e^{-βΔ} / (1 + e^{-βΔ}) at β = 0.1, 0 where g is unreachable
    for form, cd in (("simple", walked[:, None] + d - d[:1]), ("minimal", d - d[:1])):
        with np.errstate(over="ignore", invalid="ignore"):
            like = np.where(np.isfinite(cd), 1.0 / (1.0 + np.exp(0.1 * cd)), 0.0)
        want = like / like.sum(1, keepdims=True)
        np.testing.assert_allclose(MastersSardinaObserver(hand, form, beta=0.1 * unit).posterior(walk), want, atol=1e-12)
    assert MastersSardinaObserver(hand, "simple").posterior(walk)[4].tolist() == [0.0, 0.0, 1.0]
    # complex: Δ = optc(s0, O, g) - optc(s0, ¬O, g), the second the cheapest walk avoiding the last node n
    G = hand_graph()
    avoid = np.zeros((5, 3))
    for i, n in enumerate(walk.vertices[1:].tolist(), start=1):
        H = G.copy()
        H.remove_node(n)
        for k, g in enumerate((4, 5, 6)):
            avoid[i, k] = nx.shortest_path_length(H, 0, g, weight="length") if g in H and nx.has_path(H, 0, g) else np.inf
    with np.errstate(invalid="ignore"):
        cd = walked[:, None] + d - avoid
    cd[0] = 0.0  # nothing observed yet
    assert np.isinf(cd[4]).all() and cd[4, 2] < 0 < cd[4, 0]  # at the sink: goal 6 reached, 4 and 5 lost
    with np.errstate(over="ignore"):
        like = 1.0 / (1.0 + np.exp(0.1 * cd))
    np.testing.assert_allclose(MastersSardinaObserver(hand, "complex", beta=0.1 * unit).posterior(walk),
                               like / like.sum(1, keepdims=True), atol=1e-12)
