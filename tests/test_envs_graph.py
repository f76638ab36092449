"""dpp/DPP-v0 and dpp/RDPP-v0 on a graph problem (issue 28, item 6): actions are out-edge slots, the mask
and the features against networkx, the episode against the protocol, Gymnasium's checker.

Oracles: networkx (``single_source_dijkstra_path_length`` on the reversed graph for every cost-to-go, the
edges' own ``length`` for every cost); ``gymnasium.utils.env_checker.check_env``; the protocol
(:func:`dpp.game.protocol.run_rdpp`) replaying the environment's walks; the AM observer's own posterior.
"""

from __future__ import annotations

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")
nx = pytest.importorskip("networkx")

import dpp.envs  # noqa: E402,F401  (registers the ids)
from dpp import graph_problem  # noqa: E402
from dpp.envs.tables import graph_n_features  # noqa: E402
from dpp.game.protocol import PlannerAgent, run_rdpp  # noqa: E402
from observers import AMObserver  # noqa: E402


def _road() -> "nx.DiGraph":
    """A 7 × 5 street grid with jittered junctions, lengths = distance × a random detour factor, three
    diagonal streets and one one-way street (node id ``10 x + y``)."""
    rng = np.random.default_rng(3)
    G = nx.DiGraph()
    pos = {10 * x + y: (x + 0.2 * rng.standard_normal(), y + 0.2 * rng.standard_normal()) for x in range(7) for y in range(5)}
    for v, p in pos.items():
        G.add_node(v, pos=p)
    streets = [(10 * x + y, 10 * (x + 1) + y) for x in range(6) for y in range(5)]
    streets += [(10 * x + y, 10 * x + y + 1) for x in range(7) for y in range(4)]
    streets += [(11, 22), (33, 44), (40, 51)]
    for a, b in streets:
        d = float(np.hypot(*np.subtract(pos[a], pos[b]))) * (1.0 + 0.3 * rng.random())
        G.add_edge(a, b, length=d)
        G.add_edge(b, a, length=d)
    G.remove_edge(32, 22)  # a one-way street: 22 -> 32 only
    return G


G = _road()
START, GOALS = 2, [60, 64, 34]


@pytest.fixture(scope="module")
def problem():
    return graph_problem(G, START, GOALS, true_goal=0, name="road-test")


def _ctg(goal_node) -> dict:
    return nx.single_source_dijkstra_path_length(G.reverse(copy=False), goal_node, weight="length")


def _walk(env, rng, seed=None):
    obs, info = env.reset(seed=seed)
    rewards, masks, observations = [], [info["action_mask"]], [obs]
    while True:
        a = int(rng.choice(np.flatnonzero(info["action_mask"])))
        obs, r, terminated, truncated, info = env.step(a)
        rewards.append(r)
        masks.append(info["action_mask"])
        observations.append(obs)
        if terminated or truncated:
            return np.array(rewards), masks, observations, terminated, info


@pytest.mark.parametrize("env_id", ["dpp/DPP-v0", "dpp/RDPP-v0"])
@pytest.mark.parametrize("render_mode", [None, "rgb_array", "ansi"])
def test_gymnasiums_checker_passes_on_a_graph(problem, env_id, render_mode):
    import warnings

    from gymnasium.utils.env_checker import check_env

    env = gym.make(env_id, problem=problem, observer="am", render_mode=render_mode)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no warning either (infinite bounds, render modes, dtypes)
        check_env(env.unwrapped)


def test_the_actions_are_out_edge_slots_and_the_mask_is_networkxs(problem):
    env = gym.make("dpp/DPP-v0", problem=problem, observer="am", budget=1.3).unwrapped
    graph = problem.graph
    assert env.action_space == gym.spaces.Discrete(max(d for _, d in G.out_degree()))
    assert env.observation_space["node"] == gym.spaces.Discrete(G.number_of_nodes())
    assert env.observation_space["features"].shape == (graph_n_features(3, env.action_space.n),)
    d_true = _ctg(GOALS[0])
    c_star = nx.dijkstra_path_length(G, START, GOALS[0], weight="length")
    rng = np.random.default_rng(0)
    for episode in range(6):
        rewards, masks, observations, arrived, info = _walk(env, rng, seed=episode)
        assert arrived  # the mask keeps every walk within the budget, so it can always finish
        nodes = info["trajectory"].nodes
        assert nodes[0] == START and nodes[-1] == GOALS[0]
        lengths = [G.edges[a, b]["length"] for a, b in zip(nodes, nodes[1:])]  # KeyError: a step off the graph
        assert info["record"].cost == pytest.approx(sum(lengths), rel=1e-12)
        assert sum(lengths) <= 1.3 * c_star * (1 + 1e-9)
        np.testing.assert_allclose(rewards[:-1], -np.array(lengths[:-1]) / c_star, rtol=1e-12)
        walked = 0.0
        for t, (node, mask) in enumerate(zip(nodes, masks[:-1])):
            heads = sorted(G.successors(node), key=graph.index)  # slot k: the k-th out-edge by head index
            expected = np.zeros(env.action_space.n, dtype=np.int8)
            for k, h in enumerate(heads):
                expected[k] = walked + G.edges[node, h]["length"] + d_true[h] <= 1.3 * c_star + 1e-9
            np.testing.assert_array_equal(mask, expected, err_msg=f"episode {episode}, step {t} at node {node}")
            assert observations[t]["node"] == graph.index(node)
            assert env.observation_space.contains(observations[t])
            if t < len(lengths):
                walked += lengths[t]
        assert not masks[-1].any()  # the step that ends the episode leaves no move


def test_the_graph_features_are_networkxs_cost_to_go_and_q_differences(problem):
    env = gym.make("dpp/DPP-v0", problem=problem, observer="am").unwrapped
    obs, _ = env.reset(seed=0)
    d, g = env.action_space.n, len(GOALS)
    f = obs["features"].astype(np.float64)
    ctg = [_ctg(x) for x in GOALS]  # true goal first (goal 0 is the true goal)
    x0, y0, x1, y1 = (min(p[0] for _, p in G.nodes(data="pos")), min(p[1] for _, p in G.nodes(data="pos")),
                      max(p[0] for _, p in G.nodes(data="pos")), max(p[1] for _, p in G.nodes(data="pos")))
    scale = max(x1 - x0, y1 - y0)
    px, py = G.nodes[START]["pos"]
    np.testing.assert_allclose(f[:2], [(px - x0) / scale, (py - y0) / scale], rtol=1e-6)
    np.testing.assert_allclose(f[2:2 + g], 1.0, rtol=1e-6)  # d_g(s_0) / d_g(s_0)
    mean_edge = np.mean([w for _, _, w in G.edges(data="length")])
    heads = sorted(G.successors(START), key=problem.graph.index)
    q = f[2 + g:2 + g + d * g].reshape(d, g)
    for k, h in enumerate(heads):
        for j, c in enumerate(ctg):
            expect = (G.edges[START, h]["length"] + c[h] - c[START]) / mean_edge
            assert q[k, j] == pytest.approx(expect, abs=1e-5)
    assert f[2 + g + d * g:2 + g + d * g + d].tolist() == [1.0] * len(heads) + [0.0] * (d - len(heads))
    assert f[-1 - g] == 0.0 and np.all(f[-g:] == 0.0)  # nothing walked yet


def test_a_graph_episode_is_the_protocols_episode_and_the_am_observers_belief(problem):
    env = gym.make("dpp/RDPP-v0", problem=problem, observer="am").unwrapped
    rng = np.random.default_rng(4)
    walks = [_walk(env, rng, seed=9 if k == 0 else None) for k in range(3)]

    class Replay:
        def __init__(self):
            self.k = 0

        def plan(self, _problem, _rng):
            self.k += 1
            return walks[self.k - 1][4]["trajectory"]

    records = run_rdpp(problem, PlannerAgent(Replay()), AMObserver(problem), 3, 9, env.prefix_range)
    for (_, _, _, _, info), rec in zip(walks, records):
        a, b = info["record"].to_dict(), rec.to_dict()
        a.pop("timings"), b.pop("timings")
        assert a == b
        post = AMObserver(problem).posterior(info["trajectory"])
        assert info["p_true"] == pytest.approx(post[info["prefix_steps"], 0], abs=1e-12)


def test_graph_pictures(problem):
    env = gym.make("dpp/DPP-v0", problem=problem, observer="am", render_mode="rgb_array").unwrapped
    env.reset(seed=0)
    first = env.render()
    env.step(int(np.flatnonzero(env.action_masks())[0]))
    second = env.render()
    assert first.shape == second.shape == (480, 480, 3) and first.dtype == np.uint8
    assert (first != second).any()  # the walk so far is drawn
    text = gym.make("dpp/DPP-v0", problem=problem, observer="am", render_mode="ansi").unwrapped
    text.reset(seed=0)
    assert text.render().startswith("walk: 2\n") and "G0*=60" in text.render()


def test_a_uniform_street_grid_passes_the_checker_without_warnings():
    """Every street 100 m: some features are constant on this graph (e.g. a Q-difference of a slot that only
    corners lack); their box is [v, v + 1], not degenerate."""
    import warnings

    from gymnasium.utils.env_checker import check_env

    H = nx.grid_2d_graph(6, 4)
    for v in H.nodes:
        H.nodes[v]["pos"] = v
    nx.set_edge_attributes(H, 100.0, "length")
    env = gym.make("dpp/DPP-v0", problem=graph_problem(H, (0, 1), [(5, 0), (5, 3), (2, 3)]), observer="am",
                   budget=1.5).unwrapped
    box = env.observation_space["features"]
    assert np.all(box.high > box.low) and np.all(np.isfinite(box.high))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env)


def test_a_graph_without_coordinates_reads_zeros_for_the_position_and_is_drawn_on_a_circle():
    H = nx.DiGraph()
    H.add_weighted_edges_from([(0, 1, 2.0), (1, 2, 2.0), (0, 3, 1.0), (3, 2, 4.0), (3, 4, 1.0), (1, 4, 3.0),
                               (4, 2, 2.5)], weight="length")
    problem = graph_problem(H, 0, [2, 4], pos=None)
    env = gym.make("dpp/DPP-v0", problem=problem, observer="am", budget=2.0, render_mode="rgb_array").unwrapped
    obs, info = env.reset(seed=0)
    assert obs["features"][:2].tolist() == [0.0, 0.0]
    assert env.action_space.n == 2 and info["action_mask"].tolist() == [1, 1]  # 0 -> 1 (cost 4 total), 0 -> 3 (5)
    assert env.render().shape == (480, 480, 3)
    _, r, terminated, _, info = env.step(0)  # to node 1: C* = 4 (0 -> 1 -> 2)
    assert r == pytest.approx(-0.5) and not terminated
    assert info["action_mask"].tolist() == [1, 1]  # 1 -> 2 (cost 4 in all), 1 -> 4 -> 2 (7.5 <= 2 C*)
    _, _, terminated, _, info = env.step(0)  # slot 0 at node 1 is its out-edge to node 2 (the lower head)
    assert terminated and info["trajectory"].nodes == [0, 1, 2] and info["record"].cost_ratio == pytest.approx(1.0)


@pytest.mark.slow
def test_the_repeated_game_with_the_learned_observer_on_a_graph(problem, tmp_path):
    """``RDPP-v0`` with ``lstm-quick`` (pretrained on the graph's features, about 30 s): the checker passes,
    the observer is fine-tuned after every walk, and the protocol replays the walks to the same records."""
    from gymnasium.utils.env_checker import check_env

    from dpp.game.protocol import freeze

    env = gym.make("dpp/RDPP-v0", problem=problem, observer="lstm-quick", cache_dir=tmp_path).unwrapped
    check_env(env)

    def params(o):
        return np.concatenate([p.detach().numpy().ravel() for p in o.net.parameters()])

    rng = np.random.default_rng(8)
    before = params(env.observer)
    walks = []
    for k in range(3):
        walks.append(_walk(env, rng, seed=2 if k == 0 else None))
        after = params(env.observer)
        assert not np.array_equal(before, after)
        before = after

    class Replay:
        def __init__(self):
            self.k = 0

        def plan(self, _problem, _rng):
            self.k += 1
            return walks[self.k - 1][4]["trajectory"]

    records = run_rdpp(problem, PlannerAgent(Replay()), freeze(env._initial_observer), 3, 2, env.prefix_range)
    for (_, _, _, _, info), rec in zip(walks, records):
        a, b = info["record"].to_dict(), rec.to_dict()
        a.pop("timings"), b.pop("timings")
        assert a == b
