"""Dijkstra cost-to-go fields, Q-values, Q-differences and optimal paths against independent oracles.

The oracle graph is built here directly from the terrain array (own move list, own legality rules),
never from ``GridMap.neighbours()``; distances come from ``scipy.sparse.csgraph.dijkstra`` and
networkx.  Conventions (docs/domains.md, "Conventions"): straight moves cost 1, diagonals
``diagonal_cost``; without corner cutting a diagonal needs both orthogonal neighbours not blocked
(water is not blocked); water is entered only from water.
"""

from __future__ import annotations

import math

import networkx as nx
import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from dpp import GridMap, Problem, Trajectory
from planners import CostFields, cost_to_go, problem_fields

from conftest import _STEPS, BLOCKED, WATER, oracle_edges, random_terrain


# ---------------------------------------------------------------------------------------------
# The independent oracle (the move graph itself: conftest.oracle_edges)
# ---------------------------------------------------------------------------------------------


def scipy_cost_to_go(terrain, goals, diagonal_cost, connectivity, corner_cutting) -> np.ndarray:
    """(G, H, W) cost-to-go by scipy Dijkstra from each goal on the reversed graph."""
    h, w = terrain.shape
    n = h * w
    e = oracle_edges(terrain, diagonal_cost, connectivity, corner_cutting)
    if e:
        src, dst, c = (np.array(v) for v in zip(*e))
    else:
        src = dst = np.zeros(0, dtype=int)
        c = np.zeros(0)
    rev = csr_matrix((c, (dst, src)), shape=(n, n))
    idx = [gy * w + gx for gx, gy in goals]
    return dijkstra(rev, directed=True, indices=idx).reshape(len(goals), h, w)


def networkx_reversed(terrain, diagonal_cost, connectivity, corner_cutting) -> nx.DiGraph:
    g = nx.DiGraph()
    g.add_nodes_from(range(terrain.size))
    g.add_weighted_edges_from((d, s, c) for s, d, c in oracle_edges(terrain, diagonal_cost, connectivity, corner_cutting))
    return g


def random_goals(rng: np.random.Generator, terrain: np.ndarray, k: int) -> list[tuple[int, int]]:
    ys, xs = np.nonzero(terrain != BLOCKED)
    pick = rng.choice(ys.size, size=min(k, ys.size), replace=False)
    return [(int(xs[i]), int(ys[i])) for i in pick]


# ---------------------------------------------------------------------------------------------
# Random maps: scipy and networkx
# ---------------------------------------------------------------------------------------------
SIZES = [(1, 9), (8, 1), (5, 7), (17, 13), (40, 40)]
DENSITIES = [0.0, 0.25, 0.45]
DIAGONALS = [math.sqrt(2.0), 1.414]


@pytest.mark.parametrize("corner_cutting", [False, True])
@pytest.mark.parametrize("connectivity", [4, 8])
@pytest.mark.parametrize("density", DENSITIES)
@pytest.mark.parametrize("size", SIZES)
def test_cost_to_go_matches_scipy_and_networkx(size, density, connectivity, corner_cutting):
    h, w = size
    rng = np.random.default_rng([h, w, int(density * 100), connectivity, int(corner_cutting)])
    terrain = random_terrain(rng, h, w, density, water=0.1)
    if not (terrain != BLOCKED).any():
        terrain[0, 0] = 0
    grid = GridMap(terrain)
    goals = random_goals(rng, terrain, 5)
    for dc in DIAGONALS:
        ours = cost_to_go(grid, goals, diagonal_cost=dc, connectivity=connectivity, corner_cutting=corner_cutting)
        assert ours.shape == (len(goals), h, w) and ours.dtype == np.float64
        ref = scipy_cost_to_go(terrain, goals, dc, connectivity, corner_cutting)
        assert np.array_equal(np.isinf(ours), np.isinf(ref))
        fin = np.isfinite(ref)
        np.testing.assert_allclose(ours[fin], ref[fin], rtol=0, atol=1e-9)
        assert np.all(np.isinf(ours[:, terrain == BLOCKED]))  # blocked cells are unreachable

        graph = networkx_reversed(terrain, dc, connectivity, corner_cutting)
        flat = ours.reshape(len(goals), -1)
        for gi, (gx, gy) in enumerate(goals):
            lengths = nx.single_source_dijkstra_path_length(graph, gy * w + gx)
            assert set(lengths) == set(np.flatnonzero(np.isfinite(flat[gi])).tolist())
            got = np.array([flat[gi, v] for v in lengths])
            np.testing.assert_allclose(got, np.array(list(lengths.values())), rtol=0, atol=1e-9)
        # Multi-source on the reversed graph = distance to the nearest goal = min over our fields.
        multi = nx.multi_source_dijkstra_path_length(graph, {gy * w + gx for gx, gy in goals})
        nearest = flat.min(axis=0)
        assert set(multi) == set(np.flatnonzero(np.isfinite(nearest)).tolist())
        np.testing.assert_allclose(
            np.array([nearest[v] for v in multi]), np.array(list(multi.values())), rtol=0, atol=1e-9
        )


@pytest.mark.parametrize(
    "costs",
    [
        [1.0] * 8,  # one distinct cost (diagonal_cost = 1)
        [1.5, 1.0, 1.5, 1.0, 1.5, 1.0, 1.5, 1.0],  # two, the diagonal first
        [1.3, 1.0, 1.7, 2.0, 1.1, 0.5, 3.0, 1.0],  # many: the kernel's heap path
        [0.7, 0.7, 0.7, 0.7, 0.7, 0.7, 0.7, 2.2],  # two, unevenly spread over the actions
    ],
)
def test_kernel_with_per_action_costs(costs):
    """The raw kernel with arbitrary positive per-action costs (the order NW N NE E SE S SW W)."""
    from planners import kernels as K

    order = [(-1, -1), (0, -1), (1, -1), (1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0)]
    cost_of = dict(zip(order, costs))
    rng = np.random.default_rng(21)
    terrain = random_terrain(rng, 25, 31, 0.3, water=0.1)
    h, w = terrain.shape
    goals = random_goals(rng, terrain, 4)
    edges = [(s, d, cost_of[((d % w) - (s % w), (d // w) - (s // w))]) for s, d, _ in oracle_edges(terrain, 1.0, 8, False)]
    src, dst, c = (np.array(v) for v in zip(*edges))
    ref = dijkstra(csr_matrix((c, (dst, src)), shape=(h * w, h * w)), indices=[y * w + x for x, y in goals])
    grid = GridMap(terrain)
    pred = K.predecessor_table(grid.neighbours(8, False))
    out = np.empty((len(goals), h * w))
    K.dijkstra_to_targets(pred, np.array(costs, dtype=np.float64), np.array([grid.index(g) for g in goals]), out)
    assert np.array_equal(np.isinf(out), np.isinf(ref))
    np.testing.assert_allclose(out[np.isfinite(ref)], ref[np.isfinite(ref)], rtol=0, atol=1e-9)


def test_water_makes_the_graph_directed():
    """With water the move graph is not symmetric: the oracle must use the reversed graph."""
    rng = np.random.default_rng(11)
    terrain = random_terrain(rng, 20, 20, 0.15, water=0.3)
    grid = GridMap(terrain)
    goals = random_goals(rng, terrain, 5)
    ours = cost_to_go(grid, goals, diagonal_cost=1.414)
    ref = scipy_cost_to_go(terrain, goals, 1.414, 8, False)
    e = oracle_edges(terrain, 1.414, 8, False)
    src, dst, c = (np.array(v) for v in zip(*e))
    forward = dijkstra(csr_matrix((c, (src, dst)), shape=(400, 400)), indices=[y * 20 + x for x, y in goals])
    assert not np.array_equal(np.isinf(forward), np.isinf(ref.reshape(5, -1)))  # the direction matters here
    assert np.array_equal(np.isinf(ours), np.isinf(ref))
    fin = np.isfinite(ref)
    np.testing.assert_allclose(ours[fin], ref[fin], rtol=0, atol=1e-9)


# ---------------------------------------------------------------------------------------------
# Hand-computed tiny cases
# ---------------------------------------------------------------------------------------------
def test_three_by_three_with_a_wall_in_the_middle():
    grid = GridMap.from_string("...\n.T.\n...")
    inf = math.inf
    # To the bottom-right corner (2, 2), diagonal 1.414, no corner cutting: no diagonal touches (1, 1).
    no_cut = cost_to_go(grid, [(2, 2)], diagonal_cost=1.414)[0]
    np.testing.assert_array_equal(no_cut, [[4.0, 3.0, 2.0], [3.0, inf, 1.0], [2.0, 1.0, 0.0]])
    # With corner cutting (0, 1) -> (1, 2) and (1, 0) -> (2, 1) are allowed.
    cut = cost_to_go(grid, [(2, 2)], diagonal_cost=1.414, corner_cutting=True)[0]
    np.testing.assert_allclose(cut, [[3.414, 2.414, 2.0], [2.414, inf, 1.0], [2.0, 1.0, 0.0]], rtol=0, atol=1e-12)
    # 4-connected: Manhattan around the wall.
    four = cost_to_go(grid, [(2, 2)], connectivity=4)[0]
    np.testing.assert_array_equal(four, [[4.0, 3.0, 2.0], [3.0, inf, 1.0], [2.0, 1.0, 0.0]])
    # To the middle of the top row (1, 0), diagonal 1.5: the diagonal (0, 1) -> (1, 0) passes the wall
    # (1, 1), so without corner cutting (0, 1) goes via (0, 0) and (1, 2) walks round: 4.
    top = cost_to_go(grid, [(1, 0)], diagonal_cost=1.5)[0]
    np.testing.assert_array_equal(top, [[1.0, 0.0, 1.0], [2.0, inf, 2.0], [3.0, 4.0, 3.0]])
    top_cut = cost_to_go(grid, [(1, 0)], diagonal_cost=1.5, corner_cutting=True)[0]
    # With it: (0, 1) -> (1, 0) is one diagonal and (1, 2) takes two: 3.
    np.testing.assert_array_equal(top_cut, [[1.0, 0.0, 1.0], [1.5, inf, 1.5], [2.5, 3.0, 2.5]])


def test_corner_and_open_cases():
    corner = GridMap.from_string(".T\n..")
    assert cost_to_go(corner, [(1, 1)], diagonal_cost=1.414)[0, 0, 0] == 2.0  # round the corner
    assert cost_to_go(corner, [(1, 1)], diagonal_cost=1.414, corner_cutting=True)[0, 0, 0] == 1.414
    open3 = GridMap.from_string("...\n...\n...")
    d = cost_to_go(open3, [(2, 2), (0, 0)], diagonal_cost=1.5)
    assert d[0, 0, 0] == 3.0 and d[0, 0, 1] == 2.5 and d[1, 2, 2] == 3.0 and d[1, 0, 2] == 2.0
    # A diagonal dearer than two straight moves is never used.
    assert cost_to_go(open3, [(2, 2)], diagonal_cost=2.5)[0, 0, 0] == 4.0
    corridor = GridMap.from_string("." * 9)
    np.testing.assert_array_equal(cost_to_go(corridor, [(0, 0)])[0, 0], np.arange(9.0))


def test_unreachable_cells_are_inf():
    grid = GridMap.from_string(".T.\n.T.\n.T.")
    d = cost_to_go(grid, [(2, 0)])[0]
    assert np.all(np.isinf(d[:, :2])) and np.array_equal(d[:, 2], [0.0, 1.0, 2.0])
    # A diagonal gap is sealed without corner cutting and open with it.
    gap = GridMap.from_string(".T\nT.")
    assert np.isinf(cost_to_go(gap, [(1, 1)])[0, 0, 0])
    assert cost_to_go(gap, [(1, 1)], corner_cutting=True)[0, 0, 0] == pytest.approx(math.sqrt(2.0), abs=0)


def test_water_is_entered_only_from_water():
    #   x: 0 1 2 3
    # y=0  . W W .
    # y=1  . W W .
    # y=2  . . . .
    grid = GridMap.from_string(".WW.\n.WW.\n....")
    inf = math.inf
    to_land = cost_to_go(grid, [(3, 0)], connectivity=4)[0]
    # Land cells go round the pool; water cells may leave it.
    np.testing.assert_array_equal(to_land, [[7.0, 2.0, 1.0, 0.0], [6.0, 3.0, 2.0, 1.0], [5.0, 4.0, 3.0, 2.0]])
    to_water = cost_to_go(grid, [(1, 0)], connectivity=4)[0]
    np.testing.assert_array_equal(to_water, [[inf, 0.0, 1.0, inf], [inf, 1.0, 2.0, inf], [inf, inf, inf, inf]])
    # 8-connected, diagonal 1.5, to (0, 2): water leaves the pool diagonally ((1, 1) -> (0, 2): 1.5;
    # (2, 0) -> (1, 1) -> (0, 2): 3); the land cell (3, 0) must go round it:
    # (3, 0) -> (3, 1) -> (2, 2) -> (1, 2) -> (0, 2) = 1 + 1.5 + 1 + 1 (a diagonal past water is no cut).
    d8 = cost_to_go(grid, [(0, 2)], diagonal_cost=1.5)[0]
    assert d8[1, 1] == 1.5 and d8[0, 2] == 3.0 and d8[0, 3] == 4.5
    assert np.all(np.isinf(cost_to_go(grid, [(2, 1)], diagonal_cost=1.5)[0][grid.terrain != WATER]))


# ---------------------------------------------------------------------------------------------
# drl.GR optimal costs
# ---------------------------------------------------------------------------------------------
# ``drl_records`` (conftest.py): read_problems(drl.GR, diagonal_cost=1.414), header warnings silenced.


def test_every_drl_optcost_is_reproduced_with_1414(drl_records):
    assert len(drl_records) == 40
    errors = []
    for rec in drl_records:
        p = rec.problem
        got = problem_fields(p).optimal_cost(p.start, p.true_goal)
        errors.append(abs(got - rec.optcost))
    assert max(errors) <= 1e-3
    # The diagonal cost matters: with sqrt(2) some recorded costs are missed by more than 1e-3.
    sqrt2_err = [
        abs(CostFields.compute(r.problem.grid, r.problem.goals, math.sqrt(2.0)).optimal_cost(r.problem.start, 0) - r.optcost)
        for r in drl_records
    ]
    assert max(sqrt2_err) > 1e-3


def test_drl_fields_match_scipy(drl_records):
    seen = set()
    for rec in drl_records:
        if rec.map_name in seen:
            continue
        seen.add(rec.map_name)
        p = rec.problem
        f = problem_fields(p)
        ref = scipy_cost_to_go(p.grid.terrain, list(p.goals), 1.414, 8, False).reshape(p.n_goals, -1)
        assert np.array_equal(np.isinf(f.dist), np.isinf(ref))
        fin = np.isfinite(ref)
        np.testing.assert_allclose(f.dist[fin], ref[fin], rtol=0, atol=1e-9)
    assert len(seen) == 5


# ---------------------------------------------------------------------------------------------
# Q-values, Q-differences and optimal paths
# ---------------------------------------------------------------------------------------------
def test_q_differences_are_exactly_zero_on_optimal_paths(drl_records):
    for rec in drl_records:
        p = rec.problem
        f = problem_fields(p)
        for g in range(p.n_goals):
            path = f.optimal_path(p.start, g)
            assert path.start == p.start and path.end == p.goals[g]
            path.validate(p.grid)
            assert path.cost(1.414) == pytest.approx(f.optimal_cost(p.start, g), abs=1e-9)
            qd = f.q_differences(path)
            assert qd.shape == (len(path), p.n_goals)
            assert np.all(qd[:, g] == 0.0), (rec.row, g, qd[:, g][qd[:, g] != 0.0])
            assert np.all(qd >= 0.0)


@pytest.mark.parametrize("diagonal_cost", DIAGONALS)
def test_q_differences_are_exactly_zero_on_every_optimal_move(diagonal_cost):
    # Walks that take a random optimal move at every step (optimal by the scipy oracle's distances, to
    # 1e-9), not only the lowest-index one: sums of 1 and the diagonal cost reached in other orders
    # differ by float rounding (~1e-16), which the snap to 1e-6 must remove.
    rng = np.random.default_rng(11)
    nonzero_unsnapped = 0
    for _ in range(3):
        terrain = random_terrain(rng, 20, 20, 0.2, 0.0)
        goals = random_goals(rng, terrain, 3)
        grid = GridMap(terrain)
        f = CostFields.compute(grid, goals, diagonal_cost)
        ref = scipy_cost_to_go(terrain, goals, diagonal_cost, 8, False).reshape(len(goals), -1)
        out = {}
        for s_, d_, c in oracle_edges(terrain, diagonal_cost, 8, False):
            out.setdefault(s_, []).append((d_, c))
        free = np.flatnonzero(terrain.ravel() != BLOCKED)
        for g in range(len(goals)):
            for s0 in rng.choice(free, size=8, replace=False):
                if not np.isfinite(ref[g, s0]):
                    continue
                walk, step_costs = [int(s0)], []
                while ref[g, walk[-1]] > 0:
                    best = [(d_, c) for d_, c in out[walk[-1]] if abs(c + ref[g, d_] - ref[g, walk[-1]]) < 1e-9]
                    d_, c = best[rng.integers(len(best))]
                    walk.append(int(d_))
                    step_costs.append(c)
                cells = [(i % grid.width, i // grid.width) for i in walk]
                qd = f.q_differences(Trajectory.from_cells(cells))
                assert np.all(qd[:, g] == 0.0), qd[:, g][qd[:, g] != 0.0]
                d = f.dist[g]  # the same difference without the snap
                nonzero_unsnapped += int(np.sum(np.array(step_costs) + d[walk[1:]] - d[walk[:-1]] != 0.0))
    assert nonzero_unsnapped > 0  # the walks do meet float rounding that only the snap removes


# NW N NE E SE S SW W: the action order of the original AM code (docs/domains.md, "Conventions")
_REFERENCE_ORDER = [(-1, -1), (0, -1), (1, -1), (1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0)]


@pytest.mark.parametrize("diagonal_cost", DIAGONALS)
def test_optimal_paths_take_the_lowest_index_optimal_move(diagonal_cost):
    # At every cell the path's next move is the first of the reference order among the moves that are
    # optimal by the scipy oracle (to 1e-9): float rounding must not decide equal-cost ties.
    rng = np.random.default_rng(5)
    ties = 0
    for _ in range(3):
        terrain = random_terrain(rng, 20, 20, 0.2, 0.0)
        goals = random_goals(rng, terrain, 3)
        grid = GridMap(terrain)
        f = CostFields.compute(grid, goals, diagonal_cost)
        ref = scipy_cost_to_go(terrain, goals, diagonal_cost, 8, False).reshape(len(goals), -1)
        cost = {(s_, d_): c for s_, d_, c in oracle_edges(terrain, diagonal_cost, 8, False)}
        w = grid.width
        free = np.flatnonzero(terrain.ravel() != BLOCKED)
        for g in range(len(goals)):
            for s0 in rng.choice(free, size=8, replace=False):
                if not np.isfinite(ref[g, s0]) or ref[g, s0] == 0:
                    continue
                path = f.optimal_path((int(s0 % w), int(s0 // w)), g).to_list()
                for (x, y), nxt in zip(path[:-1], path[1:]):
                    s_ = y * w + x
                    optimal = [
                        [x + dx, y + dy] for dx, dy in _REFERENCE_ORDER
                        if (s_, (y + dy) * w + x + dx) in cost
                        and abs(cost[s_, (y + dy) * w + x + dx] + ref[g, (y + dy) * w + x + dx] - ref[g, s_]) < 1e-9
                    ]
                    ties += len(optimal) > 1
                    assert nxt == optimal[0], ((x, y), optimal)
    assert ties > 10


def test_q_differences_of_a_detour_are_positive(drl_records):
    rng = np.random.default_rng(3)
    oracle = {}
    for rec in drl_records[::3]:
        p = rec.problem
        f = problem_fields(p)
        key = (p.grid.name, p.goals)
        if key not in oracle:
            oracle[key] = scipy_cost_to_go(p.grid.terrain, list(p.goals), 1.414, 8, False).reshape(p.n_goals, -1)
        ref = oracle[key]
        g = p.true_goal
        w = p.grid.width
        s = p.grid.index(p.start)
        # A first step that is legal but not optimal, then the optimal path from there.
        legal = []
        for dx, dy, diag in _STEPS:
            x, y = p.start[0] + dx, p.start[1] + dy
            if not p.grid.is_passable((x, y)) or (x, y) in p.goals:
                continue
            if diag and not (p.grid.is_passable((x, p.start[1])) and p.grid.is_passable((p.start[0], y))):
                continue
            c = 1.414 if diag else 1.0
            excess = c + ref[g, y * w + x] - ref[g, s]
            if excess > 1e-6:
                legal.append(((x, y), excess))
        assert legal
        (nxt, excess) = legal[rng.integers(len(legal))]
        rest = f.optimal_path(nxt, g)
        detour = Trajectory.from_cells([p.start] + [tuple(c) for c in rest.cells.tolist()])
        qd = f.q_differences(detour)
        assert qd[0, g] > 0.0
        assert qd[0, g] == pytest.approx(excess, abs=1e-6)
        assert np.all(qd[1:, g] == 0.0)
        # The Q-differences telescope to the excess cost of the detour.
        assert qd[:, g].sum() == pytest.approx(detour.cost(1.414) - ref[g, s], abs=1e-5)


def test_q_values_match_hand_computation():
    rng = np.random.default_rng(5)
    for dc in (1.414, math.sqrt(2.0)):
        terrain = random_terrain(rng, 12, 15, 0.3, water=0.1)
        grid = GridMap(terrain)
        goals = random_goals(rng, terrain, 3)
        f = CostFields.compute(grid, goals, dc)
        ref = scipy_cost_to_go(terrain, goals, dc, 8, False).reshape(len(goals), -1)
        legal = {(s, d): c for s, d, c in oracle_edges(terrain, dc, 8, False)}
        h, w = terrain.shape
        for g in range(len(goals)):
            q = f.q_values(g)
            assert q.shape == (h * w, 8)
            # Actions in the reference order NW N NE E SE S SW W.
            for a, (dx, dy) in enumerate([(-1, -1), (0, -1), (1, -1), (1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0)]):
                for y in range(h):
                    for x in range(w):
                        s = y * w + x
                        d = (y + dy) * w + (x + dx)
                        if 0 <= x + dx < w and 0 <= y + dy < h and (s, d) in legal:
                            expect = -(legal[(s, d)] + ref[g, d])
                            if math.isinf(expect):
                                assert q[s, a] == -math.inf
                            else:
                                assert q[s, a] == pytest.approx(expect, abs=1e-9)
                        else:
                            assert q[s, a] == -math.inf, (x, y, a)


def test_optimal_path_cost_equals_field_value():
    rng = np.random.default_rng(9)
    for trial in range(6):
        terrain = random_terrain(rng, 30, 30, 0.3, water=0.0)
        grid = GridMap(terrain)
        goals = random_goals(rng, terrain, 2)
        f = CostFields.compute(grid, goals, 1.414)
        ref = scipy_cost_to_go(terrain, goals, 1.414, 8, False).reshape(2, -1)
        for start in random_goals(rng, terrain, 10):
            for g in range(2):
                if math.isinf(ref[g, grid.index(start)]):
                    with pytest.raises(ValueError, match="unreachable"):
                        f.optimal_path(start, g)
                    continue
                path = f.optimal_path(start, g)
                path.validate(grid)
                assert path.start == start and path.end == goals[g]
                assert path.cost(1.414) == pytest.approx(ref[g, grid.index(start)], abs=1e-9)


def test_problem_fields_of_a_hand_problem():
    grid = GridMap.from_string("....\n.T..\n....")
    p = Problem(grid, (0, 0), [(3, 2), (0, 2)], diagonal_cost=1.414)
    f = problem_fields(p)
    # (1, 0) -> (2, 1) would pass the wall (1, 1), so the best is (0,0)->(1,0)->(2,0)->(3,1)->(3,2):
    # 1 + 1 + 1.414 + 1.
    assert f.optimal_cost((0, 0), 0) == pytest.approx(4.414, abs=1e-12)
    assert f.optimal_cost((0, 0), 1) == 2.0
    assert problem_fields(p) is f  # memoised
