"""The learned agents on the graph domain (:mod:`learners.graph_agents`): the out-edge action space's
features, masks, rollouts and rewards against independent oracles (networkx Dijkstra, brute force),
imitation of AM, the frozen / naive / DeMP agents of both profiles through the registry and the RDPP
protocol, and their persistence."""

from __future__ import annotations

import networkx as nx
import numpy as np
import pytest
import torch

import dpp
from dpp.errors import DPPError, TrainingError
from dpp.game import registry
from dpp.game.protocol import run_rdpp
from learners import LearnerConfig, load_agent
from learners.actions import ACTION_SPACES, action_strategy
from learners.graph_agents import (GraphFeatures, OutEdges, graph_n_features, graph_rewards, graph_rollout,
                                   honest_hops)
from learners.imitation import kl_to_uniform
from learners.networks import NumpyPolicy
from learners.sac import SACLearner
from observers.cost_based import AMObserver
from planners import kernels as K
from planners.graph.fields import graph_fields
from planners.graph.walks import graph_optimal_walk

pytestmark = pytest.mark.usefixtures("one_torch_thread")

#: Tiny settings: the file runs in well under a minute on two busy cores.
TINY = dict(hidden=32, bc_starts=8, bc_start_copies=3, bc_steps=60, bc_batch=64, warm_episodes=2, warm_steps=10,
            critic_updates=2, batch_size=16)


def _graph(seed: int = 0) -> nx.Graph:
    """A 6 x 6 grid graph with random edge lengths in [0.5, 1.5] and the lattice positions."""
    rng = np.random.default_rng(seed)
    G = nx.grid_2d_graph(6, 6)
    for u, v in G.edges:
        G.edges[u, v]["length"] = float(rng.uniform(0.5, 1.5))
    for n in G.nodes:
        G.nodes[n]["pos"] = (float(n[0]), float(n[1]))
    return G


@pytest.fixture(scope="module")
def nxgraph():
    return _graph(0)


@pytest.fixture(scope="module")
def problem(nxgraph):
    return dpp.graph_problem(nxgraph, (0, 0), [(5, 3), (3, 5), (5, 0)], true_goal=0)


def _random_policy(n_features: int, n_actions: int, seed: int = 0) -> NumpyPolicy:
    learner = SACLearner(n_features, 32, seed, 3e-4, 3e-4, 0.1, 0.5, 0.99, 0.005, n_actions=n_actions)
    return NumpyPolicy(learner.theta)


def test_the_graph_domain_has_the_out_edge_action_space(problem):
    assert ACTION_SPACES["graph"]["headings"] is OutEdges
    space = action_strategy(problem, LearnerConfig())
    assert isinstance(space, OutEdges)
    assert space.mask_width == space.head.n_actions == 4  # a lattice node has at most 4 out-edges
    assert space.n_features == graph_n_features(3, 4) == 3 + 6 + 4 * 4
    with pytest.raises(DPPError, match="policy='gaussian'"):
        action_strategy(problem, LearnerConfig(policy="gaussian"))


def test_honest_hops_are_the_optimal_walks_edges(problem):
    f = graph_fields(problem)
    for g in range(problem.n_goals):
        slot, hops = honest_hops(f, g)
        for s in range(problem.graph.n_nodes):
            walk = graph_optimal_walk(problem, g, s)
            assert hops[s] == walk.size - 1
            if walk.size > 1:
                assert f.nbr[s, slot[s]] == walk[1]


def test_features_and_masks_against_networkx(nxgraph, problem):
    """Every block of the state against an independent oracle: networkx Dijkstra for the cost-to-go,
    the edge list for the slots, brute force for the budget mask."""
    graph = problem.graph
    budget = 1.3
    table = GraphFeatures(problem, problem.start, 0, budget)
    order = [0, 1, 2]
    dist = np.array([[nx.dijkstra_path_length(nxgraph, v, graph.node_ids[problem.goals[g]], weight="length")
                      for v in graph.node_ids] for g in order])
    c_star = dist[0, problem.start]
    assert table.optimal_cost == pytest.approx(c_star, rel=1e-12)
    w_bar = np.mean([d["length"] for _, _, d in nxgraph.edges(data=True)])
    rng = np.random.default_rng(1)
    d_deg = 4
    for s in range(graph.n_nodes):
        walked = float(rng.uniform(0, 0.5 * c_star))
        steps = int(rng.integers(0, 5))
        div = rng.normal(size=3)
        legal = table.legal(s, walked, steps)
        x = table.state(s, walked, div, legal)
        assert x.shape == (graph_n_features(3, d_deg),) and x.dtype == np.float32
        node = graph.node_ids[s]
        np.testing.assert_allclose(x[:2], np.array(node) / 5.0, atol=1e-7)
        np.testing.assert_allclose(x[2:5], dist[:, s] / dist[:, problem.start], rtol=1e-6)
        heads = sorted(graph.index(v) for v in nxgraph.neighbors(node))  # slot k = k-th out-edge by head index
        qd = x[5:5 + d_deg * 3].reshape(d_deg, 3)
        mask = x[5 + d_deg * 3:5 + d_deg * 4]
        for k in range(d_deg):
            if k >= len(heads):
                assert not legal[k] and np.all(qd[k] == 0)
                continue
            h = heads[k]
            c = nxgraph.edges[node, graph.node_ids[h]]["length"]
            np.testing.assert_allclose(qd[k], (c + dist[:, h] - dist[:, s]) / w_bar, atol=2e-6)
            assert legal[k] == (walked + c + dist[0, h] <= budget * c_star)  # hops never bind within 5 steps here
        assert np.array_equal(mask.astype(bool), legal)
        assert x[-4] == pytest.approx(walked / c_star, rel=1e-6)
        np.testing.assert_allclose(x[-3:], div / c_star, rtol=1e-6)


def test_rollouts_reach_the_true_goal_within_budget_and_cap(problem):
    space = OutEdges(problem, LearnerConfig(budget=1.4))
    policy = _random_policy(space.n_features, space.mask_width)
    rng = np.random.default_rng(0)
    f = graph_fields(problem)
    finished = 0
    for g in range(problem.n_goals):
        table = space.table(problem.with_true_goal(g))
        seen = set()
        for _ in range(30):
            ep = graph_rollout(table, policy, rng)
            n = ep.n_steps
            assert ep.nodes[0] == problem.start and ep.nodes[-1] == problem.goals[g]
            assert np.array_equal(f.nbr[ep.nodes[:-1], ep.actions], ep.nodes[1:])
            traj = problem.walk(ep.nodes)
            assert traj.cost() == pytest.approx(ep.cost())
            assert ep.cost() <= 1.4 * table.optimal_cost + 1e-9
            assert n <= table.cap
            assert ep.states.shape == (n + 1, space.n_features) and ep.masks.shape == (n + 1, 4)
            assert ep.masks[np.arange(n), ep.actions].all()  # every action legal in its state
            # the honest finish is the optimal walk from where the budget bound
            k = ep.policy_steps
            if k < n:
                finished += 1
                assert np.array_equal(ep.nodes[k:], graph_optimal_walk(problem, g, int(ep.nodes[k])))
                assert table.binds(int(ep.nodes[k]), ep.masks[k])
            for t in range(k):
                assert not table.binds(int(ep.nodes[t]), ep.masks[t])
            seen.add(tuple(ep.nodes.tolist()))
        assert len(seen) > 3  # a random policy explores
    assert finished > 0  # a 1.4 budget binds for some walks


def test_rewards_are_the_grids(problem):
    space = OutEdges(problem, LearnerConfig())
    policy = _random_policy(space.n_features, space.mask_width, 3)
    ep = graph_rollout(space.table(problem), policy, np.random.default_rng(2))
    pred = np.array([0.5, 0.3, 0.2])
    r = graph_rewards(ep, pred, 0, lam=0.1, arrival=2.0)
    assert r.shape == (ep.n_steps,)
    c_star = ep.table.optimal_cost
    np.testing.assert_allclose(r[:-1], -problem.graph.edge_weights(ep.nodes[:-2], ep.nodes[1:-1]) / c_star)
    assert r.sum() == pytest.approx(-problem.walk(ep.nodes).cost() / c_star + 2.0 + 0.5 * 2.0 - 0.1 * kl_to_uniform(pred))


@pytest.fixture(scope="module")
def naive(problem):
    return registry.make_agent("naive", problem, 0, overrides={**TINY, "bc_steps": 300})


def test_behaviour_cloning_reproduces_am(naive, problem):
    rep = naive.pretrain_report
    assert rep["bc_walks"] > 10 and rep["bc_samples"] > 50
    assert rep["bc_agreement"] > 0.8
    assert rep["bc_agreement_held_out"] > 0.6
    assert np.isfinite(rep["warm_loss"])
    # the labels are AM's slots: the teacher-forced greedy policy on AM's own walk from the start
    f = graph_fields(problem)
    walk, status = K.am_walk(f.dist, f.goal_cells, 0, f.nbr, f.edge_costs, problem.start, problem.graph.n_nodes)
    assert status == 0
    acts = np.array([int(np.flatnonzero(f.nbr[a] == b)[0]) for a, b in zip(walk[:-1], walk[1:])])
    states, masks = naive.action.table(problem).along(walk, acts)
    pick = np.argmax(NumpyPolicy(naive.learner.theta).probs(states[:-1].astype(np.float64), masks[:-1]), axis=1)
    assert np.mean(pick == acts) >= 0.8
    assert naive.record_class == "GraphNaiveAgent"


def test_a_graph_without_coordinates_and_one_way_edges():
    """No positions: the coordinate block is zeros; a directed graph's slots are its out-edges only."""
    G = nx.DiGraph()
    edges = [(0, 1, 1.0), (1, 2, 1.0), (2, 3, 1.0), (0, 4, 1.5), (4, 3, 2.0), (1, 4, 0.5), (4, 5, 1.0), (5, 3, 0.5),
             (3, 0, 9.0)]
    G.add_weighted_edges_from(edges, weight="length")
    p = dpp.graph_problem(G, 0, [3, 5], pos=None)
    space = OutEdges(p, LearnerConfig(budget=2.0))
    assert space.mask_width == 2  # the largest out-degree (nodes 0, 1 and 4)
    table = space.table(p)
    assert list(table.legal(2, 0.0, 0)) == [True, False]  # node 2's one out-edge, then padding
    legal = table.legal(p.start, 0.0, 0)
    x = table.state(p.start, 0.0, np.zeros(2), legal)
    assert np.all(x[:2] == 0.0)
    ep = graph_rollout(table, _random_policy(space.n_features, space.mask_width), np.random.default_rng(0))
    assert ep.nodes[-1] == 3 and ep.cost() <= 2.0 * table.optimal_cost + 1e-9


@pytest.mark.parametrize("profile", ["paper", "adaptive"])
def test_frozen_naive_and_demp_play_the_protocol(problem, profile):
    """Through the registry and run_rdpp against a fixed AM observer: the learners' policies move,
    the frozen control's does not; every walk is valid and ends on the true goal."""
    thetas = {}
    for method in ("frozen", "naive", "demp", "demp-fo"):
        agent = registry.make_agent(method, problem, 0, overrides={**TINY, "profile": profile})
        theta0 = {k: v.clone() for k, v in agent.learner.theta.items()}
        records = run_rdpp(problem, agent, AMObserver(problem), episodes=4, seed=1)
        assert len(records) == 4
        for rec in records:
            assert rec.trajectory.vertices[-1] == problem.goals[0] and not rec.truncated
            assert rec.cost_ratio <= agent.config.budget + 1e-9
        moved = max(float((agent.learner.theta[k] - theta0[k]).abs().max()) for k in theta0)
        kl = records[-1].info["kl_init"]
        thetas[method] = theta0
        if method.startswith("demp"):
            assert len(agent.meta_log) == 4 // agent.config.meta_episodes  # one meta-update per block of M
        if method == "frozen":
            assert moved == 0.0 and kl == 0.0 and len(agent.buffer) == 0
        else:
            assert moved > 0.0 and kl > 0.0, (method, profile, moved, kl)
    # same seed, same cloning settings: every update rule starts from the same θ(0)
    for k in thetas["frozen"]:
        assert torch.equal(thetas["frozen"][k], thetas["naive"][k]) and torch.equal(thetas["naive"][k], thetas["demp"][k])


def test_naive_adaptation_changes_the_walks_distribution(naive, problem):
    """A few adaptive naive episodes move π at the start state (the adapter learns); the frozen control
    of the same θ(0) stays put."""
    agent = naive.clone()
    adaptive = registry.make_agent("naive", problem, 0, overrides={**TINY, "bc_steps": 300, "profile": "adaptive"})
    frozen = registry.make_agent("frozen", problem, 0, overrides={**TINY, "bc_steps": 300})
    x0 = agent.action.table(problem)
    legal = x0.legal(problem.start, 0.0, 0)
    s0 = x0.state(problem.start, 0.0, np.zeros(3), legal).astype(np.float64)
    before = NumpyPolicy(adaptive.learner.theta).probs(s0, legal)
    assert np.allclose(before, NumpyPolicy(frozen.learner.theta).probs(s0, legal))
    run_rdpp(problem, adaptive, AMObserver(problem), episodes=6, seed=3)
    run_rdpp(problem, frozen, AMObserver(problem), episodes=6, seed=3)
    after = NumpyPolicy(adaptive.learner.theta).probs(s0, legal)
    assert np.abs(after - before).max() > 1e-3
    assert np.array_equal(NumpyPolicy(frozen.learner.theta).probs(s0, legal), before)


def test_save_and_load_on_a_graph(naive, problem, tmp_path, nxgraph):
    agent = naive.clone()
    run_rdpp(problem, agent, AMObserver(problem), episodes=2, seed=5)
    path = tmp_path / "agent.pt"
    agent.save(path)
    back = load_agent(path, problem)
    assert type(back).__name__ == "NaiveAgent" and back.record_class == "GraphNaiveAgent"
    assert back.episodes == 2
    for k, v in agent.learner.theta.items():
        assert torch.equal(v, back.learner.theta[k])
    a = agent.plan(problem, np.random.default_rng(9))
    b = back.plan(problem, np.random.default_rng(9))
    assert np.array_equal(a.vertices, b.vertices)
    key = agent.action.problem_key(problem)
    assert key["kind"] == "graph" and key["graph_sha1"] == problem.graph.sha1
    other = dpp.graph_problem(nxgraph, (0, 0), [(5, 3), (3, 5), (0, 5)])
    with pytest.raises(TrainingError, match="another problem"):
        load_agent(path, other)
    with pytest.raises(DPPError, match="cannot plan"):
        agent.action.check_problem(other)


# -- the anticipating agent on a graph ---------------------------------------------------------------
def test_the_graph_route_library(problem):
    from learners.graph_routes import GraphRouteLibrary, waypoint_nodes
    from planners.graph.walks import graph_am_path

    lib = GraphRouteLibrary.build(problem, budget=1.6)
    opt = graph_fields(problem).optimal_cost(problem.start, 0)
    goal = problem.goals[0]
    assert lib.names[0] == "honest" and lib.cost_ratios[0] == pytest.approx(1.0)
    am = graph_am_path(problem)
    assert lib.am_cost_ratio == pytest.approx(am.cost() / opt)
    assert np.array_equal(lib.routes[lib.names.index("am")].vertices, am.vertices)
    assert any(n.startswith("via/g1@") for n in lib.names) and any(n.startswith("via/(") for n in lib.names)
    keys = set()
    for r, ratio in zip(lib.routes, lib.cost_ratios):
        r.validate()  # every step an edge
        assert r.start == problem.start and r.end == goal and list(r.vertices).count(goal) == 1
        assert ratio == pytest.approx(r.cost() / opt) and ratio <= 1.6 + 1e-9
        keys.add(r.vertices.tobytes())
    assert len(keys) == len(lib)
    # a segment route is the optimal walk toward the decoy, then the optimal walk to the true goal
    seg = lib.routes[lib.names.index("via/g1@0.5")]
    to_decoy = graph_optimal_walk(problem, 1, problem.start)
    k = int(round(0.5 * (to_decoy.size - 1)))
    assert np.array_equal(seg.vertices[: k + 1], to_decoy[: k + 1])
    assert np.array_equal(seg.vertices[k:], graph_optimal_walk(problem, 0, int(to_decoy[k])))
    # against the AM observer the best route is at least as deceptive as the honest and the AM walks
    best = lib.best_route(AMObserver(problem))
    assert best["p_true"] <= min(best["honest_p_true"], best["am_p_true"]) and best["p_true"] < 0.3
    assert len(waypoint_nodes(problem)) > 20 and waypoint_nodes(problem, -1) == []


@pytest.mark.slow
def test_the_anticipating_agent_plays_on_a_graph(problem):
    """The anticipating agent (its surrogate a quick LSTM observer of the graph) against the protocol's
    learned observer; skipped while the learned observer's graph features are not there."""
    from dpp.errors import PlanningError
    from dpp.game.observers import make_observer
    from observers.lstm import LSTMObserver

    try:
        LSTMObserver(problem)
    except PlanningError as exc:
        if "not implemented on graphs yet" not in str(exc):
            raise
        pytest.skip(f"the learned observer on graphs: {exc}")
    observer = make_observer("lstm-quick", problem, 11)
    agent = registry.make_agent("anticipate-h2:surrogate=quick", problem, 0)
    records = run_rdpp(problem, agent, observer, episodes=3, seed=0)
    lib, _ = agent.library(problem)
    for rec in records:
        assert rec.trajectory.vertices[-1] == problem.goals[0]
        assert rec.trajectory.info["route"] in lib.names
        assert np.isfinite(rec.trajectory.info["surrogate_p_true"])
    assert len(agent.choices) == 3
    # the hook for sampled candidates (a learned policy's walks): noisy-rational walks of the graph here
    from learners.anticipate import AnticipateConfig, AnticipatingAgent
    from planners.graph.walks import graph_honest_path

    source = lambda prob, rng: graph_honest_path(prob, beta=2.0, rng=rng)  # noqa: E731
    sampler = AnticipatingAgent(AnticipateConfig(horizon=0, budget=2.0, surrogate=agent.config.surrogate), 0,
                                surrogate=agent.surrogate, route_sources=[source], samples_per_source=6)
    walk = sampler.plan(problem, np.random.default_rng(0))
    walk.on(problem.graph).validate()
    assert walk.info["library_size"] > len(sampler.library(problem)[0])


def _expected_p_true(agent, problem, theta, n: int = 100, seed: int = 0) -> float:
    """E[P(G*)] of walks sampled from ``theta``, under the AM observer, over the protocol's α ~ U[0.4, 0.6]."""
    from dpp.metrics import prefix_index

    rng = np.random.default_rng(seed)
    policy, observer, out = NumpyPolicy(theta), AMObserver(problem), []
    for _ in range(n):
        walk = problem.walk(graph_rollout(agent.action.table(problem), policy, rng).nodes)
        post = observer.posterior(walk)[:, problem.true_goal]
        out.append(np.mean([post[prefix_index(len(walk), a)] for a in np.linspace(0.4, 0.6, 9)]))
    return float(np.mean(out))


@pytest.mark.slow
def test_the_adaptive_naive_agent_learns_to_deceive_the_am_observer(problem):
    """60 episodes against a fixed AM observer: the adaptive naive adapter's policy reveals the true goal
    far less than its θ(0) (measured on this graph, seeds 0 and 1: E[P(G*)] 0.44 -> 0.20 and 0.45 -> 0.07;
    its expected P(G*) after 10, 20, ... episodes is not monotone: the drop comes after 30-50 episodes)."""
    over = {"hidden": 64, "bc_steps": 400, "bc_starts": 20, "profile": "adaptive"}
    naive = registry.make_agent("naive", problem, 0, overrides=over)
    records = run_rdpp(problem, naive, AMObserver(problem), episodes=60, seed=0)
    assert all(r.cost_ratio <= 2.0 + 1e-9 for r in records)
    before = _expected_p_true(naive, problem, naive.theta_init)
    after = _expected_p_true(naive, problem, naive.learner.theta)
    assert after < before - 0.15, (before, after)
