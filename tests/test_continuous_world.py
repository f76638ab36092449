"""The continuous world and its exact cost-to-go, against independent oracles.

* segment collision against shapely (exact predicates on the closed obstacle squares);
* the visibility graph's distances against a construction by shapely + networkx (same nodes, edges
  decided by shapely, Dijkstra by networkx), and against the full (unpruned) visibility graph;
* a hand case (one wall) solved on paper; the metric's axioms; fast marching (scikit-fmm) on a fine
  raster as a loose oracle of the geodesic distance;
* the ``drl-N-c`` problems and their recomputed optimal costs.
"""

from __future__ import annotations

import math

import networkx as nx
import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, box

from dpp import GridMap, InvalidProblemError, UnreachableGoalError
from dpp.drl import BENCHMARK_MAPS, benchmark_map, benchmark_records
from dpp.continuous import (
    ContinuousProblem,
    OccupancyWorld,
    PointTrajectory,
    continuous_benchmark_problem,
    continuous_optimal_costs,
    visibility_graph,
)
from dpp.errors import InvalidTrajectoryError
from planners.fields import cost_to_go


def _obstacles(world: OccupancyWorld):
    """The blocked set as shapely geometry: closed unit squares plus everything outside the map."""
    ys, xs = np.nonzero(world.blocked)
    squares = [box(x, y, x + 1, y + 1) for x, y in zip(xs, ys)]
    w, h = world.width, world.height
    outside = box(-1, -1, w + 1, h + 1).difference(box(0, 0, w, h))  # the border lines stay in `outside`
    geom = shapely.union_all(squares + [outside])
    shapely.prepare(geom)
    return geom


def _shapely_free(geom, p, q) -> np.ndarray:
    lines = shapely.linestrings(np.stack([p, q], axis=1))
    return ~shapely.intersects(geom, lines)


@pytest.fixture(scope="module")
def worlds():
    return {name: OccupancyWorld(benchmark_map(name)) for name in BENCHMARK_MAPS}


@pytest.mark.parametrize("name", BENCHMARK_MAPS)
def test_segments_agree_with_shapely_on_random_segments(worlds, name):
    world = worlds[name]
    geom = _obstacles(world)
    rng = np.random.default_rng(15)
    n = 10_000
    w, h = world.width, world.height
    p = rng.uniform([0.2, 0.2], [w - 0.2, h - 0.2], size=(n, 2))
    length = np.where(rng.random(n) < 0.7, rng.exponential(2.0, n), rng.uniform(0, max(w, h), n))
    angle = rng.uniform(0, 2 * np.pi, n)
    q = np.clip(p + length[:, None] * np.stack([np.cos(angle), np.sin(angle)], axis=1), 0.2, [w - 0.2, h - 0.2])
    ours = world.segments_free(p, q)
    ref = _shapely_free(geom, p, q)
    assert 0.1 < ours.mean() < 0.98  # both outcomes are exercised
    assert np.array_equal(ours, ref), f"{(ours != ref).sum()} of {n} segments disagree"


def test_degenerate_segments_touching_corners_and_sides():
    # T at cells (1, 1) and (2, 2): they share only the corner (2, 2).
    world = OccupancyWorld(GridMap.from_string("....\n.T..\n..T.\n...."))
    geom = _obstacles(world)
    cases = {
        ((2.5, 1.5), (1.5, 2.5)): False,  # through the shared corner: the diagonal gap is closed
        ((2.1, 1.5), (1.5, 2.1)): False,  # the free cells (2, 1) and (1, 2) meet only at that corner
        ((2.5, 1.1), (3.5, 2.1)): True,  # from (2, 1) to (3, 2) by (3, 1), clear of the obstacles
        ((0.5, 1.0), (3.5, 1.0)): False,  # along the top side of (1, 1)
        ((0.5, 0.999), (3.5, 0.999)): True,  # just above it
        ((0.5, 0.5), (2.0, 1.0)): False,  # ends on the corner (2, 1) of cell (1, 1)
        ((0.5, 0.5), (0.5, 3.5)): True,
        ((0.0, 0.5), (0.5, 0.5)): False,  # starts on the map's border
        ((3.5, 0.5), (3.5, 0.5)): True,  # a point
        ((1.5, 1.5), (1.5, 1.5)): False,  # a point inside an obstacle
    }
    for (p, q), expected in cases.items():
        assert world.segment_free(p, q) is expected, (p, q)
        assert bool(_shapely_free(geom, np.array([p]), np.array([q]))[0]) is expected, (p, q)


def _graph_oracle(world, goals, prune: bool):
    """D_g at every node, built independently: shapely decides visibility, networkx runs Dijkstra."""
    geom = _obstacles(world)
    nodes, lattice, quad = world.corners
    n = len(nodes)
    a, b = np.triu_indices(n, 1)
    keep = np.ones(a.size, bool)
    if prune:  # the reduced graph: pairs tangent at both corners
        d = lattice[b] - lattice[a]
        keep = (d[:, 0] * d[:, 1] * quad[a, 0] * quad[a, 1] <= 0) & (d[:, 0] * d[:, 1] * quad[b, 0] * quad[b, 1] <= 0)
    a, b = a[keep], b[keep]
    vis = _shapely_free(geom, nodes[a], nodes[b])
    G = nx.Graph()
    G.add_nodes_from(range(n))
    for i, j in zip(a[vis], b[vis]):
        G.add_edge(int(i), int(j), weight=float(np.hypot(*(nodes[i] - nodes[j]))))
    out = np.full((len(goals), n), np.inf)
    for k, g in enumerate(goals):
        H = G.copy()
        gv = _shapely_free(geom, np.repeat([g], n, axis=0), nodes)
        for v in np.flatnonzero(gv):
            H.add_edge("goal", int(v), weight=float(np.hypot(*(nodes[v] - g))))
        for v, dist in nx.single_source_dijkstra_path_length(H, "goal").items():
            if v != "goal":
                out[k, v] = dist
    return out, geom


def _oracle_query(geom, nodes, node_dist, goals, points):
    out = np.empty((len(points), len(goals)))
    for k, p in enumerate(points):
        vis = _shapely_free(geom, np.repeat([p], len(nodes), axis=0), nodes) if len(nodes) else np.zeros(0, bool)
        for g, goal in enumerate(goals):
            if _shapely_free(geom, np.array([p]), np.array([goal]))[0]:
                out[k, g] = np.hypot(*(goal - p))
            else:
                cand = np.hypot(*(nodes[vis] - p).T) + node_dist[g, vis]
                out[k, g] = cand.min() if cand.size else np.inf
    return out


@pytest.mark.parametrize("n", [12, 21, 30, 39])
def test_graph_distances_equal_an_independent_construction(n):
    problem = continuous_benchmark_problem(n)
    world = problem.world
    goals = np.array(problem.goals)
    ctg = problem.cost_to_go()
    oracle, geom = _graph_oracle(world, goals, prune=False)
    assert np.array_equal(np.isfinite(ctg.node_dist), np.isfinite(oracle))
    fin = np.isfinite(oracle)
    assert np.abs(ctg.node_dist[fin] - oracle[fin]).max() < 1e-9
    # point queries at random free points and at the start
    rng = np.random.default_rng(n)
    pts = rng.uniform(0.01, [world.width - 0.01, world.height - 0.01], size=(400, 2))
    pts = np.vstack([[problem.start], pts[world.points_free(pts)][:60]])
    ours = ctg.distance(pts)
    ref = _oracle_query(geom, ctg.graph.nodes, oracle, goals, pts)
    assert np.array_equal(np.isfinite(ours), np.isfinite(ref))
    f = np.isfinite(ref)
    assert np.abs(ours[f] - ref[f]).max() < 1e-9


def test_hand_case_a_single_wall():
    # A 9 x 9 room with a vertical wall in column 4, rows 2..6 (the square [4, 5] x [2, 7]).
    rows = ["." * 9 for _ in range(9)]
    for y in range(2, 7):
        rows[y] = "....T...."
    world = OccupancyWorld(GridMap.from_string("\n".join(rows)))
    ctg = visibility_graph(world).cost_to_go([(7.5, 4.5)])
    # from (1.5, 4.5) the shortest path bends over the wall's top corners (4, 2) and (5, 2)
    expected = 2 * math.hypot(2.5, 2.5) + 1.0
    assert abs(ctg.distance([(1.5, 4.5)])[0, 0] - expected) < 1e-5
    path = ctg.shortest_path((1.5, 4.5), 0)
    assert len(path) == 4 and np.allclose(path[1:3], [[4, 2], [5, 2]], atol=1e-5) or np.allclose(
        path[1:3], [[4, 7], [5, 7]], atol=1e-5
    )
    assert abs(np.hypot(*np.diff(path, axis=0).T).sum() - expected) < 1e-5
    # a point that sees the goal: straight line
    assert abs(ctg.distance([(6.0, 1.0)])[0, 0] - math.hypot(1.5, 3.5)) < 1e-12


def test_metric_axioms(worlds):
    world = worlds["49_high"]
    rng = np.random.default_rng(1)
    pts = rng.uniform(0.01, 48.99, size=(600, 2))
    pts = pts[world.points_free(pts)][:40]
    ctg = visibility_graph(world).cost_to_go(pts)
    d = ctg.distance(pts)  # d[i, j]: from point i to goal j
    assert np.all(np.diag(d) == 0.0)  # zero at the goal
    fin = np.isfinite(d)
    assert np.array_equal(fin, fin.T)
    assert np.abs(d[fin] - d.T[fin]).max() < 1e-9  # symmetric
    eucl = np.hypot(*(pts[:, None, :] - pts[None, :, :]).transpose(2, 0, 1))
    assert np.all(d[fin] >= eucl[fin] - 1e-12)
    # 1-Lipschitz: |d_g(p) - d_g(q)| <= |p - q| for nearby pairs
    q = pts + rng.normal(0, 0.3, pts.shape)
    ok = world.points_free(q)
    dq = ctg.distance(q[ok])
    diff = np.abs(dq - d[ok])
    both = np.isfinite(diff)
    step = np.hypot(*(q[ok] - pts[ok]).T)[:, None] * np.ones_like(diff)
    assert np.all(diff[both] <= step[both] + 1e-9)
    # triangle inequality through a third point
    for i, j, k in rng.integers(0, len(pts), size=(50, 3)):
        if np.isfinite(d[i, j]) and np.isfinite(d[i, k]) and np.isfinite(d[k, j]):
            assert d[i, j] <= d[i, k] + d[k, j] + 1e-9


def test_straight_line_on_the_empty_map(worlds):
    world = worlds["empty"]
    assert visibility_graph(world).n_nodes == 0
    rng = np.random.default_rng(2)
    a = rng.uniform(1.01, 47.99, size=(50, 2))
    b = rng.uniform(1.01, 47.99, size=(5, 2))
    d = visibility_graph(world).cost_to_go(b).distance(a)
    assert np.allclose(d, np.hypot(*(a[:, None, :] - b[None, :, :]).transpose(2, 0, 1)), rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", ["49_low", "49_high"])
def test_fast_marching_stays_within_one_percent_of_the_exact_cost(worlds, name):
    skfmm = pytest.importorskip("skfmm")
    world = worlds[name]
    problem = next(r.problem for r in benchmark_records() if r.map_name == name)
    res = 8  # raster pixels per map unit
    # the goal at the centre of a pixel of its cell; its zero level set is a ring of half a pixel
    gx, gy = problem.goals[0][0] * res + res // 2, problem.goals[0][1] * res + res // 2
    goal = ((gx + 0.5) / res, (gy + 0.5) / res)
    phi = np.ones((world.height * res, world.width * res))
    phi[gy, gx] = -1.0
    mask = np.repeat(np.repeat(world.blocked, res, axis=0), res, axis=1)
    fmm = np.asarray(skfmm.distance(np.ma.MaskedArray(phi, mask), dx=1.0 / res).filled(np.inf)) + 0.5 / res
    # compare at the pixel centres that are cell centres' neighbours: every free cell, one pixel each
    cx, cy = np.meshgrid(np.arange(world.width) * res + res // 2, np.arange(world.height) * res + res // 2)
    px = np.stack([cx.ravel(), cy.ravel()], axis=1)
    pts = (px + 0.5) / res
    free = world.points_free(pts)
    px, pts = px[free], pts[free]
    exact = visibility_graph(world).cost_to_go([goal]).distance(pts)[:, 0]
    approx = fmm[px[:, 1], px[:, 0]]
    ok = np.isfinite(exact) & np.isfinite(approx) & (exact > 2.0)
    rel = (approx[ok] - exact[ok]) / exact[ok]
    assert ok.sum() > 500
    assert abs(rel.mean()) < 0.01, rel.mean()
    assert np.all(approx[ok] > exact[ok] - 2.0 / res)  # a raster solution beats the exact one by its resolution at most


def test_continuous_problems_and_their_optimal_costs():
    costs = continuous_optimal_costs()
    assert len(costs) == 40
    for n, rec in enumerate(benchmark_records(), start=1):
        p = continuous_benchmark_problem(n)
        assert p.name == f"drl-{n}-c" and p.start == (rec.problem.start[0] + 0.5, rec.problem.start[1] + 0.5)
        assert p.n_goals == rec.problem.n_goals and p.true_goal == 0
        c = costs[n - 1]
        # below the grid's optimum with diagonal sqrt(2) (a grid path is a free polyline here) ...
        grid_sqrt2 = cost_to_go(rec.problem.grid, [rec.problem.real_goal])[0][rec.problem.start[1], rec.problem.start[0]]
        assert c <= grid_sqrt2 + 1e-9
        # ... and at least the straight-line distance
        assert c >= math.dist(p.start, p.real_goal) - 1e-12
        assert 0.85 * rec.optcost < c < rec.optcost  # the recorded (grid) cost does not apply
    # the straight line is optimal on the empty map when nothing is in the way
    p = continuous_benchmark_problem(1)
    assert abs(costs[0] - math.dist(p.start, p.real_goal)) < 1e-9


def test_problem_validation_and_corner_placement():
    world = OccupancyWorld(benchmark_map("49_low"))
    with pytest.raises(InvalidProblemError, match="not in free space"):
        ContinuousProblem(world, (0.0, 5.0), [(3.5, 3.5), (5.5, 5.5)])
    with pytest.raises(InvalidProblemError, match="at least two"):
        ContinuousProblem(world, (2.5, 2.5), [(3.5, 3.5)])
    with pytest.raises(InvalidProblemError, match="listed twice"):
        ContinuousProblem(world, (2.5, 2.5), [(3.5, 3.5), (3.5, 3.5)])
    with pytest.raises(InvalidProblemError, match="step"):
        ContinuousProblem(world, (2.5, 2.5), [(3.5, 3.5), (5.5, 5.5)], step=0)
    walled = GridMap.from_string(".....\n..T..\n.T.T.\n..T..\n.....")
    with pytest.raises(UnreachableGoalError):
        ContinuousProblem(walled, (0.5, 0.5), [(2.5, 2.5), (4.5, 4.5)])
    corner = continuous_benchmark_problem(9, placement="corner")
    assert corner.start == tuple(float(v) for v in benchmark_records()[8].problem.start)
    with pytest.raises(InvalidProblemError, match="drl-19-cc"):
        continuous_benchmark_problem(19, placement="corner")  # a corner point on an obstacle square
    with pytest.raises(InvalidProblemError, match="N runs from 1 to 40"):
        continuous_benchmark_problem(41)


def test_point_trajectory_validation():
    world = OccupancyWorld(GridMap.from_string("....\n.T..\n..T.\n...."))
    ok = PointTrajectory.from_points([(0.5, 0.5), (1.5, 0.5), (2.5, 0.5), (3.5, 1.5)])
    assert ok.validate(world, max_step=1.5) is ok and abs(ok.cost() - (2 + math.sqrt(2))) < 1e-12
    assert ok.steps_within_length(2.0) == 2 and ok.steps_within_length(1.99) == 1
    with pytest.raises(InvalidTrajectoryError, match="touches an obstacle"):
        PointTrajectory.from_points([(2.5, 1.5), (1.5, 2.5)]).validate(world)
    with pytest.raises(InvalidTrajectoryError, match="more than the step length"):
        ok.validate(world, max_step=1.0)
    with pytest.raises(InvalidTrajectoryError, match="not in free space"):
        PointTrajectory.from_points([(1.5, 1.5)]).validate(world)
    with pytest.raises(InvalidTrajectoryError, match="non-empty"):
        PointTrajectory.from_points(np.zeros((0, 2)))


def test_point_queries_whose_first_visible_candidate_ranks_deep():
    """The query kernel tries candidates by repeated linear minimum search and, past
    ``_LINEAR_TRIES`` hidden ones, sorts the rest: points of ``49_high`` exercise both branches
    (checked here, so the test cannot pass on the linear branch alone) and both agree with the oracle."""
    from dpp.continuous._kernels import _LINEAR_TRIES

    problem = continuous_benchmark_problem(21)  # 49_high: many corners hide behind others
    world = problem.world
    goals = np.array(problem.goals)
    ctg = problem.cost_to_go()
    oracle, geom = _graph_oracle(world, goals, prune=False)
    nodes = ctg.graph.nodes
    _, lattice, quad = world.corners
    rng = np.random.default_rng(7)
    pts = rng.uniform(0.01, [world.width - 0.01, world.height - 0.01], size=(1500, 2))
    pts = pts[world.points_free(pts)][:500]
    ranks = []  # rank (in bound order) of goal 0's first visible candidate: the kernel's tries - 1
    for p in pts:
        if _shapely_free(geom, np.array([p]), goals[:1])[0]:
            continue
        vis = _shapely_free(geom, np.repeat([p], len(nodes), axis=0), nodes)
        cand = (lattice[:, 0] - p[0]) * (lattice[:, 1] - p[1]) * quad[:, 0] * quad[:, 1] <= 0
        bound = np.where(cand, np.hypot(*(nodes - p).T) + oracle[0], np.inf)
        order = np.argsort(bound, kind="stable")
        ranks.append(next(r for r, v in enumerate(order) if vis[v]))
    ranks = np.array(ranks)
    assert (ranks >= _LINEAR_TRIES).any() and (ranks < _LINEAR_TRIES).any()
    ours = ctg.distance(pts)
    ref = _oracle_query(geom, nodes, oracle, goals, pts)
    assert np.array_equal(np.isfinite(ours), np.isfinite(ref))
    f = np.isfinite(ref)
    assert np.abs(ours[f] - ref[f]).max() < 1e-9


def test_a_remembered_validation_is_not_reused_in_another_world_or_step():
    line = [(0.5, 0.5), (1.5, 0.5), (2.5, 0.5)]
    open_world = OccupancyWorld(GridMap.from_string("....\n...."))
    walled = OccupancyWorld(GridMap.from_string("..T.\n..T."))  # the last point lies in the column-2 wall
    t = PointTrajectory.from_points(line)
    assert t.validate(open_world, 1.0) is t
    with pytest.raises(InvalidTrajectoryError, match="not in free space|touches an obstacle"):
        t.validate(walled, 1.0)
    with pytest.raises(InvalidTrajectoryError, match="more than the step length"):
        t.validate(open_world, 0.5)
    assert t.validate(open_world, 1.0) is t
    assert np.array_equal(t.step_lengths, [1.0, 1.0]) and not t.step_lengths.flags.writeable


def test_a_pickled_point_trajectory_leaves_its_caches_behind():
    import pickle

    world = OccupancyWorld(GridMap.from_string("....\n...."))
    t = PointTrajectory.from_points([(0.5, 0.5), (1.5, 0.5)], {"k": 1})
    t.validate(world, 1.0)
    t.step_lengths
    t.remember_distances(object(), np.zeros((2, 3)))
    assert {"_valid_in", "_step_lengths", "_distances"} <= set(t.__dict__)
    u = pickle.loads(pickle.dumps(t))
    assert set(u.__dict__) == {"points", "info"}
    assert np.array_equal(u.points, t.points) and u.info == {"k": 1} and not u.points.flags.writeable
    assert u.validate(world, 1.0) is u and np.array_equal(u.step_lengths, [1.0])
