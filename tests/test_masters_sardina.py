"""Masters & Sardina: the reference A*, strategies ds1–ds4 and the cost-difference observer.

Oracles: the original ds1–ds4 outputs in ``reference_sample.json``, the ``optcost`` column of
``drl.GR``, networkx shortest paths, the mean cost ratios of the original code on the 40 ``drl.GR``
problems and hand-computed small cases.
"""

from __future__ import annotations

import math

import networkx as nx
import numpy as np
import pytest

from dpp import GridMap, Problem, Trajectory
from dpp.errors import InvalidProblemError, InvalidTrajectoryError, PlanningError
from observers.masters_sardina import MastersSardinaObserver, costdif_rows
from planners.astar import astar_path, octile
from planners.honest import honest_path
from planners.masters_sardina import (
    MastersSardinaPlanner,
    deception_plan,
    ds_path,
    round_half_away,
    truthful_fraction,
    truthful_mask,
)

# mean path cost / optimal cost of the original ds1-ds4 code on the 40 drl.GR problems
REFERENCE_RATIOS = {1: 1.24, 2: 1.12, 3: 1.13, 4: 1.14}


def _sigmoid_lik(delta: float, beta: float = 0.1) -> float:
    """e^{-βΔ} / (1 + e^{-βΔ}) written out by hand."""
    return math.exp(-beta * delta) / (1.0 + math.exp(-beta * delta))


# -- A* ------------------------------------------------------------------------------------------


def test_astar_reproduces_every_drl_optcost(drl_records):
    assert len(drl_records) == 40
    for rec in drl_records:
        p = rec.problem
        path, cost = astar_path(p.grid, p.start, p.real_goal, p.diagonal_cost)
        assert abs(cost - rec.optcost) <= 1e-3, (rec.row, cost, rec.optcost)
        traj = Trajectory.from_cells(path).validate(p.grid)
        assert traj.start == p.start and traj.end == p.real_goal
        assert traj.cost(p.diagonal_cost) == pytest.approx(cost, abs=1e-9)


def _nx_graph(terrain: np.ndarray, diagonal_cost: float) -> nx.Graph:
    """The 8-connected, no-corner-cutting graph built directly from the terrain (no project code)."""
    h, w = terrain.shape
    free = terrain == 0
    g = nx.Graph()
    for y in range(h):
        for x in range(w):
            if not free[y, x]:
                continue
            g.add_node((x, y))
            for dx, dy in ((1, 0), (0, 1), (1, 1), (-1, 1)):
                nx_, ny = x + dx, y + dy
                if not (0 <= nx_ < w and 0 <= ny < h and free[ny, nx_]):
                    continue
                if dx and dy and not (free[y, nx_] and free[ny, x]):
                    continue
                g.add_edge((x, y), (nx_, ny), weight=diagonal_cost if dx and dy else 1.0)
    return g


@pytest.mark.parametrize("diagonal_cost", [1.414, math.sqrt(2)])
def test_astar_costs_equal_networkx_on_a_random_map(diagonal_cost):
    rng = np.random.default_rng(7)
    terrain = (rng.random((30, 40)) < 0.28).astype(np.uint8)
    grid = GridMap(terrain, "random")
    graph = _nx_graph(terrain, diagonal_cost)
    free = [tuple(int(v) for v in c) for c in grid.free_cells()]
    checked = 0
    for _ in range(60):
        a, b = (free[i] for i in rng.choice(len(free), 2, replace=False))
        try:
            want = nx.dijkstra_path_length(graph, a, b)
        except nx.NetworkXNoPath:
            with pytest.raises(PlanningError):
                astar_path(grid, a, b, diagonal_cost)
            continue
        path, cost = astar_path(grid, a, b, diagonal_cost)
        assert cost == pytest.approx(want, abs=1e-9)
        assert Trajectory.from_cells(path).validate(grid).cost(diagonal_cost) == pytest.approx(want, abs=1e-9)
        checked += 1
    assert checked >= 30


def test_astar_tie_break_by_g_then_parent():
    # (0,0) -> (2,1): via (1,0) or (1,1), both 2.414.  (1,0) [f 2.414, g 1] pops before (1,1)
    # [f 2.414, g 1.414]; then (2,1) is pushed with parent (1,0) and with parent (1,1), equal f, g, x, y:
    # the smaller parent (1,0) wins.
    grid = GridMap.from_string("...\n...\n...")
    path, cost = astar_path(grid, (0, 0), (2, 1), 1.414)
    assert path == [(0, 0), (1, 0), (2, 1)]
    assert cost == pytest.approx(2.414)
    # Reverse direction: (1,1) [g 1] and (1,0) [g 1.414] are both popped (smaller g than the target's
    # entries) and both push (0,0) with f = g = 2.414; again the smaller parent (1,0) wins.
    assert astar_path(grid, (2, 1), (0, 0), 1.414)[0] == [(2, 1), (1, 0), (0, 0)]
    assert astar_path(grid, (1, 1), (1, 1), 1.414) == ([(1, 1)], 0.0)


def test_astar_errors():
    grid = GridMap.from_string("..T..\n..T..")
    with pytest.raises(PlanningError, match="no path"):
        astar_path(grid, (0, 0), (4, 0), 1.414)
    with pytest.raises(InvalidProblemError, match="blocked"):
        astar_path(grid, (2, 0), (0, 0), 1.414)
    with pytest.raises(InvalidProblemError, match="outside"):
        astar_path(grid, (0, 0), (9, 0), 1.414)
    with pytest.raises(InvalidProblemError, match="shape"):
        astar_path(grid, (0, 0), (1, 1), 1.414, avoid=np.zeros((3, 3), bool))


def test_octile_uses_unrounded_diagonal_surcharge():
    # max + (1.414 - 1) * min in float arithmetic (the literal 0.414 gives other reference paths).
    assert octile((0, 0), (7, 3), 1.414) == 7 + (1.414 - 1.0) * 3
    assert octile((0, 0), (7, 3), 1.414) != 7 + 0.414 * 3


def test_round_half_away():
    assert round_half_away([0.0005, -0.0005, 0.0015, -2.0004, 1.2345], 3).tolist() == [0.001, -0.001, 0.002, -2.0, 1.235]


# -- ds1-ds4 against the original outputs ----------------------------------------------------------


@pytest.fixture(scope="module")
def sample_plans(drl_records, reference_sample):
    return [(ref, drl_records[ref["row"]].problem, deception_plan(drl_records[ref["row"]].problem)) for ref in reference_sample]


def test_reference_sample_has_five_rows(reference_sample):
    assert [r["row"] for r in reference_sample] == [1, 9, 17, 25, 33]


def test_rmp_fake_goal_and_target_match_reference(sample_plans):
    for ref, problem, plan in sample_plans:
        assert problem.start == tuple(ref["start"]) and problem.real_goal == tuple(ref["real_goal"])
        assert plan.rmp == pytest.approx(ref["ds_rmp"], abs=1e-9), ref["row"]
        assert problem.goals[plan.fake_goal] == tuple(ref["ds_argmin_fake_goal"]), ref["row"]
        assert plan.target == tuple(ref["ds_target"]), ref["row"]


@pytest.mark.parametrize("strategy", [1, 2, 3, 4])
def test_ds_paths_match_reference_cell_for_cell(sample_plans, strategy):
    for ref, problem, plan in sample_plans:
        traj = ds_path(problem, strategy, plan)
        assert traj.to_list() == ref[f"ds{strategy}_path"], (ref["row"], strategy)
        assert traj.cost(1.414) == pytest.approx(ref[f"ds{strategy}_cost"], abs=1e-6)
        assert traj.info["cost"] == pytest.approx(ref[f"ds{strategy}_cost"], abs=1e-6)
        assert traj.info["strategy"] == f"ds{strategy}"
        assert traj.info["target"] == tuple(ref["ds_target"])
        assert traj.info["rmp"] == plan.rmp


def test_planner_objects(sample_plans):
    ref, problem, _ = sample_plans[1]
    for k in (1, 2, 3, 4):
        planner = MastersSardinaPlanner(k)
        assert planner.name == f"ds{k}"
        assert planner.plan(problem, rng=np.random.default_rng(0)).to_list() == ref[f"ds{k}_path"]
    with pytest.raises(InvalidProblemError, match="1, 2, 3 or 4"):
        MastersSardinaPlanner(5)
    with pytest.raises(InvalidProblemError, match="1, 2, 3 or 4"):
        ds_path(problem, 0)


@pytest.fixture(scope="module")
def all_ratios(drl_records):
    ratios = {k: [] for k in (1, 2, 3, 4)}
    for rec in drl_records:
        plan = deception_plan(rec.problem)
        for k in ratios:
            traj = ds_path(rec.problem, k, plan)
            traj.validate(rec.problem.grid)
            assert traj.start == rec.problem.start and traj.end == rec.problem.real_goal
            ratios[k].append(traj.cost(1.414) / rec.optcost)
    return ratios  # (speed: benchmarks/bench_fields.py)


@pytest.mark.parametrize("strategy", [1, 2, 3, 4])
def test_mean_cost_ratios_match_the_original(all_ratios, strategy):
    r = np.asarray(all_ratios[strategy])
    assert r.size == 40
    assert r.min() >= 1.0 - 1e-9
    assert abs(r.mean() - REFERENCE_RATIOS[strategy]) <= 0.01, r.mean()


# -- truthful cells ------------------------------------------------------------------------------


def test_truthful_mask_and_fraction_by_hand():
    # Corridor, start (2,0), real goal (0,0), fake (4,0): costdif(rg, x) = x - 2, costdif(fake, x) = 2 - x.
    # Truthful iff 2 - x > x - 2 (x < 2), and never the fake goal; the real goal is truthful.
    p = Problem(GridMap.from_string("....."), (2, 0), [(0, 0), (4, 0)], 0, 1.414)
    assert truthful_mask(p).tolist() == [[True, True, False, False, False]]
    honest = Trajectory.from_cells([(2, 0), (1, 0), (0, 0)])
    assert truthful_fraction(p, honest) == 1.0
    detour = Trajectory.from_cells([(2, 0), (3, 0), (2, 0), (1, 0), (0, 0)])
    assert truthful_fraction(p, detour) == 0.5
    with pytest.raises(InvalidTrajectoryError):
        truthful_fraction(p, Trajectory.from_cells([(2, 0)]))


def test_ds4_avoids_truthful_cells_before_the_target(sample_plans):
    for _ref, problem, plan in sample_plans:
        traj = ds_path(problem, 4, plan)
        cells = [tuple(c) for c in traj.cells.tolist()]
        k = cells.index(plan.target)
        assert not any(plan.truthful[y, x] for x, y in cells[1 : k + 1])


def test_ds4_without_a_deceptive_route_raises():
    # The fake goal (6,0) is a dead end: (5,0) is blocked and the diagonal from (5,1) cuts that corner,
    # so it is entered only from the real goal (6,1), which is truthful.  The target is the fake goal.
    grid = GridMap.from_string(".T...T.\nT..T...\n.......\n.......\n.....TT\n.T....T")
    p = Problem(grid, (2, 4), [(6, 1), (6, 0)], 0, 1.414)
    plan = deception_plan(p)
    assert plan.target == (6, 0) and plan.truthful[1, 6]
    with pytest.raises(PlanningError, match="truthful"):
        ds_path(p, 4, plan)
    assert ds_path(p, 2, plan).to_list()[-3:] == [[6, 1], [6, 0], [6, 1]]


# -- the observer --------------------------------------------------------------------------------

LOOP = ".....\n.TTT.\n....."


def test_observer_hand_computed_loop():
    # Start (0,0), goals A (4,0) and B (4,2); no diagonal move is legal on this map.
    # optc(s0, A) = 4, optc(s0, B) = 6; after (0,0) -> (1,0): optc(n, A) = 3, optc(n, B) = 5;
    # avoiding (1,0): optc(s0, ¬O, A) = 8 (the bottom loop), optc(s0, ¬O, B) = 6.
    p = Problem(GridMap.from_string(LOOP), (0, 0), [(4, 0), (4, 2)], 0, 1.414)
    traj = Trajectory.from_cells([(0, 0), (1, 0)])
    expected_delta = {"minimal": [-1.0, -1.0], "simple": [0.0, 0.0], "complex": [4 - 8, 6 - 6]}
    for form, delta in expected_delta.items():
        obs = MastersSardinaObserver(p, form)
        assert obs.costdif(traj).tolist() == [[0.0, 0.0], delta]
        lik = np.array([_sigmoid_lik(d) for d in delta])
        post = obs.posterior(traj)
        np.testing.assert_allclose(post[0], [0.5, 0.5])
        np.testing.assert_allclose(post[1], lik / lik.sum(), rtol=1e-12)
    assert MastersSardinaObserver(p, "complex").posterior(traj)[1, 0] == pytest.approx(0.544911608501342, abs=1e-12)


def test_observer_hand_computed_corridor_two_steps():
    # Corridor of 7, start (3,0), goals (0,0) [index 0] and (6,0); path (3,0) -> (4,0) -> (5,0).
    p = Problem(GridMap.from_string("......."), (3, 0), [(0, 0), (6, 0)], 0, 1.414)
    traj = Trajectory.from_cells([(3, 0), (4, 0), (5, 0)])
    minimal = [[0, 0], [4 - 3, 2 - 3], [5 - 3, 1 - 3]]
    simple = [[0, 0], [1 + 4 - 3, 1 + 2 - 3], [2 + 5 - 3, 2 + 1 - 3]]
    # Avoiding (4,0): (0,0) costs 3, (6,0) unreachable (Δ = -inf); avoiding (5,0): 3 and unreachable.
    complex_ = [[0, 0], [5 - 3, -np.inf], [7 - 3, -np.inf]]
    for form, delta in (("minimal", minimal), ("simple", simple), ("complex", complex_)):
        obs = MastersSardinaObserver(p, form, beta=0.5)
        np.testing.assert_array_equal(costdif_rows(p, traj, form), np.array(delta, dtype=float))
        post = obs.posterior(traj)
        for i, row in enumerate(delta):
            lik = np.array([1.0 if d == -np.inf else _sigmoid_lik(d, 0.5) for d in row])
            np.testing.assert_allclose(post[i], lik / lik.sum(), rtol=1e-12)


def test_observer_complex_form_against_networkx(drl_records):
    p = drl_records[9].problem
    traj = ds_path(p, 2)
    delta = costdif_rows(p, traj, "complex")
    graph = _nx_graph(p.grid.terrain, p.diagonal_cost)
    walked = np.concatenate([[0.0], np.cumsum(np.where(np.all(np.diff(traj.cells, axis=0) != 0, axis=1), 1.414, 1.0))])
    for i in (3, 11, len(traj) // 2):
        n = tuple(int(v) for v in traj.cells[i])
        cut = graph.copy()
        cut.remove_node(n)
        for gi, goal in enumerate(p.goals):
            through = walked[i] + nx.dijkstra_path_length(graph, n, goal)
            avoiding = nx.dijkstra_path_length(cut, p.start, goal) if goal != n else math.inf
            assert delta[i, gi] == pytest.approx(through - avoiding, abs=1e-3), (i, gi)


@pytest.mark.parametrize("form", ["simple", "minimal", "complex"])
def test_observer_rows_shape_and_honest_path(drl_records, form):
    for rec in drl_records[::5]:
        p = rec.problem
        obs = MastersSardinaObserver(p, form)
        deceptive = obs.posterior(ds_path(p, 1))
        honest = obs.posterior(honest_path(p))
        for post, traj_len in ((deceptive, len(ds_path(p, 1))), (honest, len(honest_path(p)))):
            assert post.shape == (traj_len + 1, p.n_goals)
            assert np.all(np.isfinite(post)) and np.all(post >= 0)
            np.testing.assert_allclose(post.sum(axis=1), 1.0, atol=1e-12)
            np.testing.assert_allclose(post[0], 1.0 / p.n_goals)
        last = honest[-1]
        assert last[p.true_goal] > np.delete(last, p.true_goal).max(), (rec.row, form)


def test_observer_prior_and_errors():
    p = Problem(GridMap.from_string(LOOP), (0, 0), [(4, 0), (4, 2)], 0, 1.414)
    traj = Trajectory.from_cells([(0, 0), (1, 0)])
    post = MastersSardinaObserver(p, "complex", prior=[3, 1]).posterior(traj)
    np.testing.assert_allclose(post[0], [0.75, 0.25])
    lik = np.array([_sigmoid_lik(-4.0), _sigmoid_lik(0.0)]) * [0.75, 0.25]
    np.testing.assert_allclose(post[1], lik / lik.sum(), rtol=1e-12)
    np.testing.assert_allclose(MastersSardinaObserver(p, "complex", beta=0.0).posterior(traj), 0.5)
    with pytest.raises(InvalidProblemError, match="form"):
        MastersSardinaObserver(p, "fancy")
    with pytest.raises(InvalidProblemError, match="beta"):
        MastersSardinaObserver(p, beta=-1)
    with pytest.raises(InvalidTrajectoryError, match="start"):
        MastersSardinaObserver(p).posterior(Trajectory.from_cells([(1, 0), (2, 0)]))
    with pytest.raises(InvalidTrajectoryError):
        MastersSardinaObserver(p).posterior(Trajectory.from_cells([(0, 0), (1, 1)]))
