"""The domain interface (:mod:`dpp.domain`): both shipped domains implement it, the registry finds them,
and each method agrees with an independent oracle on small problems."""

from __future__ import annotations

import math

import networkx as nx
import numpy as np
import pytest

import planners  # noqa: F401  (registers the shipped domains)
from dpp import GridMap, Problem, Trajectory
from dpp.continuous import ContinuousProblem, PointTrajectory
from dpp.domain import Domain, domain_of, register_domain, registered_domains, trajectory_from_record
from dpp.errors import InvalidProblemError, InvalidTrajectoryError, PlanningError
from planners import DEAMPlanner
from planners.domains import ContinuousDomain, GridDomain

MAP = GridMap.from_string(
    "........\n"
    "..@@@@..\n"
    "......@.\n"
    ".@@...@.\n"
    "........\n",
    name="walls",
)
C = 1.5  # a diagonal cost other than √2, so that a wrong cost shows


@pytest.fixture(scope="module")
def grid_problem() -> Problem:
    return Problem(MAP, (0, 0), [(7, 4), (3, 2), (0, 4)], 0, C, name="small-grid")


@pytest.fixture(scope="module")
def plane_problem() -> ContinuousProblem:
    return ContinuousProblem(MAP, (0.5, 0.5), [(7.5, 4.5), (3.5, 2.5), (0.5, 4.5)], 0, 1.0, name="small-plane")


@pytest.fixture(scope="module", params=["grid", "plane"])
def problem(request, grid_problem, plane_problem):
    return grid_problem if request.param == "grid" else plane_problem


def _move_graph(grid: GridMap, diagonal_cost: float) -> nx.DiGraph:
    """The 8-connected move graph without corner cutting, built here from the passable mask alone."""
    g = nx.DiGraph()
    free = grid.passable
    h, w = free.shape
    for y in range(h):
        for x in range(w):
            if not free[y, x]:
                continue
            for dx in (-1, 0, 1):
                for dy in (-1, 0, 1):
                    nx_, ny = x + dx, y + dy
                    if (dx, dy) == (0, 0) or not (0 <= nx_ < w and 0 <= ny < h) or not free[ny, nx_]:
                        continue
                    if dx and dy and not (free[y, nx_] and free[ny, x]):
                        continue  # no corner cutting
                    g.add_edge((x, y), (nx_, ny), weight=diagonal_cost if dx and dy else 1.0)
    return g


# -- the registry and the abstract class -------------------------------------------------------------
@pytest.mark.parametrize("cls", [GridDomain, ContinuousDomain])
def test_every_abstract_method_is_implemented(cls):
    missing = [m for m in Domain.__abstractmethods__ if getattr(cls, m) is getattr(Domain, m)]
    assert missing == []
    assert isinstance(cls(), Domain)


def test_domain_of_finds_the_shipped_domains(grid_problem, plane_problem):
    assert isinstance(domain_of(grid_problem), GridDomain) and domain_of(grid_problem).name == "grid"
    assert isinstance(domain_of(plane_problem), ContinuousDomain) and domain_of(plane_problem).name == "continuous"
    assert {Problem, ContinuousProblem} <= set(registered_domains())


def test_domain_of_an_unregistered_type_names_the_type_and_the_fix():
    class RoadProblem:
        pass

    with pytest.raises(InvalidProblemError, match=r"RoadProblem.*register_domain\(RoadProblem"):
        domain_of(RoadProblem())


def test_domain_of_follows_the_mro_and_register_domain_checks_its_argument(grid_problem):
    class TaggedProblem(Problem):
        pass

    p = TaggedProblem(MAP, (0, 0), [(7, 4), (3, 2)], 0, C)
    assert domain_of(p) is domain_of(grid_problem)
    with pytest.raises(InvalidProblemError, match="Domain instance"):
        register_domain(TaggedProblem, object())


# -- identity --------------------------------------------------------------------------------------
def test_identity_entries(grid_problem, plane_problem):
    g, c = domain_of(grid_problem), domain_of(plane_problem)
    assert g.kind_entry() == {} and g.parameters(grid_problem) == {"diagonal_cost": C}
    assert c.kind_entry() == {"kind": "continuous"} and c.parameters(plane_problem) == {"step": 1.0}
    assert g.parameter_mismatch(grid_problem, {"diagonal_cost": C}) is None
    assert "diagonal cost 1.414" in g.parameter_mismatch(grid_problem, {"diagonal_cost": 1.414})
    assert c.parameter_mismatch(plane_problem, {"step": 1.0}) is None
    assert "step length 0.5" in c.parameter_mismatch(plane_problem, {"step": 0.5})


def test_moves_are_the_legal_actions(grid_problem, plane_problem):
    nxt, legal, cost = domain_of(grid_problem).moves(grid_problem, (1, 0))
    graph = _move_graph(MAP, C)
    assert sorted(map(tuple, nxt[legal].tolist())) == sorted(graph.successors((1, 0)))
    assert all(cost[a] == graph.edges[(1, 0), tuple(nxt[a])]["weight"] for a in np.flatnonzero(legal))
    with pytest.raises(InvalidProblemError, match="8 moves"):
        domain_of(grid_problem).moves(grid_problem, (1, 0), 4)
    nxt, legal, cost = domain_of(plane_problem).moves(plane_problem, (2.5, 0.5), 4)  # east, south, west, north
    np.testing.assert_allclose(nxt[0], [3.5, 0.5], atol=1e-12)
    assert legal.tolist() == [True, False, True, False]  # (2.5, 1.5) is in the wall; y = -0.5 off the map
    assert cost.tolist() == [1.0] * 4


# -- costs -----------------------------------------------------------------------------------------
def test_grid_optimal_cost_is_networkx_dijkstra(grid_problem):
    d = domain_of(grid_problem)
    dist = nx.single_source_dijkstra_path_length(_move_graph(MAP, C), grid_problem.start)
    for g, goal in enumerate(grid_problem.goals):
        assert d.optimal_cost(grid_problem, g) == pytest.approx(dist[goal], abs=1e-12)


def test_plane_optimal_cost_on_an_open_line_is_the_euclidean_distance(plane_problem):
    # goal 2 (0.5, 4.5) straight below the start (0.5, 0.5) along the free first column
    assert domain_of(plane_problem).optimal_cost(plane_problem, 2) == pytest.approx(4.0, abs=1e-9)


def test_cost_to_go_along_starts_at_the_optimal_costs(problem):
    d = domain_of(problem)
    walk = d.honest_path(problem, 1)
    ctg = d.cost_to_go_along(problem, walk)
    assert ctg.shape == (len(walk) + 1, problem.n_goals)
    np.testing.assert_allclose(ctg[0], [d.optimal_cost(problem, g) for g in range(problem.n_goals)], atol=1e-9)
    assert ctg[-1, 1] == pytest.approx(0.0, abs=1e-9)


def test_q_differences_telescope(problem):
    d = domain_of(problem)
    walk = d.am_path(problem)
    qd = d.q_differences(problem, walk)
    ctg = d.cost_to_go_along(problem, walk)
    assert qd.shape == (len(walk), problem.n_goals) and (qd >= 0).all()
    np.testing.assert_allclose(qd.sum(axis=0), d.path_cost(problem, walk) + ctg[-1] - ctg[0], atol=1e-3)


def test_honest_path_is_optimal_and_counts_its_steps(problem):
    d = domain_of(problem)
    for g in range(problem.n_goals):
        walk = d.honest_path(problem, g)
        assert isinstance(walk, d.trajectory_type)
        assert np.allclose(walk.end, problem.goals[g])
        assert d.path_cost(problem, walk) == pytest.approx(d.optimal_cost(problem, g), rel=1e-9)
        assert d.honest_steps(problem, g) == len(walk)


def test_step_cap(grid_problem, plane_problem):
    assert domain_of(grid_problem).step_cap(2.0, 10.2, 7) == 21  # twice the optimal cost, rounded up
    assert domain_of(plane_problem).step_cap(2.0, 10.2, 7) == 14  # twice the honest walk's steps
    assert domain_of(grid_problem).step_cap(1.0, 0.0, 0) == 1


def test_validate_refuses_an_illegal_walk(grid_problem, plane_problem):
    domain_of(grid_problem).validate(grid_problem, Trajectory.from_cells([(0, 0), (1, 0), (2, 0)]))
    with pytest.raises(InvalidTrajectoryError):
        domain_of(grid_problem).validate(grid_problem, Trajectory.from_cells([(2, 0), (2, 1)]))  # into a wall
    domain_of(plane_problem).validate(plane_problem, PointTrajectory.from_points([(0.5, 0.5), (1.5, 0.5)]))
    with pytest.raises(InvalidTrajectoryError):
        domain_of(plane_problem).validate(plane_problem, PointTrajectory.from_points([(2.5, 0.5), (2.5, 1.5)]))


def test_cost_differences_minimal_is_the_change_of_the_cost_to_go(problem):
    d = domain_of(problem)
    walk = d.honest_path(problem, 2)
    ctg = d.cost_to_go_along(problem, walk)
    np.testing.assert_allclose(d.cost_differences(problem, walk, "minimal"), ctg - ctg[:1], atol=1e-9)
    simple = d.cost_differences(problem, walk, "simple")
    assert simple[:, 2] == pytest.approx(np.zeros(len(walk) + 1), abs=1e-9)  # an optimal walk to goal 2


def test_the_complex_form_carries_over_to_the_grid_only(grid_problem, plane_problem):
    assert domain_of(grid_problem).cost_differences(grid_problem, None, "complex").shape[1] == 3
    with pytest.raises(InvalidProblemError, match="continuous domain"):
        domain_of(plane_problem).cost_differences(plane_problem, None, "complex")


# -- planners --------------------------------------------------------------------------------------
def test_deceptive_planners_reach_the_true_goal(problem):
    d = domain_of(problem)
    for walk in (d.am_path(problem), d.deam_plan(DEAMPlanner(), problem), d.ds_path(problem, 2)):
        assert isinstance(walk, d.trajectory_type)
        assert np.allclose(walk.end, problem.real_goal)
        d.validate(problem, walk)


def test_ds_strategies_that_do_not_carry_over_raise(grid_problem, plane_problem):
    assert domain_of(grid_problem).ds_strategies == (1, 2, 3, 4)
    assert domain_of(plane_problem).ds_strategies == (1, 2)
    domain_of(grid_problem).ds_path(grid_problem, 3)
    with pytest.raises(PlanningError):
        domain_of(plane_problem).ds_path(plane_problem, 3)


# -- the learned observer's inputs -----------------------------------------------------------------
def test_observer_features_have_the_declared_width_and_are_causal(problem):
    d = domain_of(problem)
    features = ("cell", "move", "offsets", "distance", "progress", "costs")
    tables = d.observer_tables(problem, True)
    walk = d.am_path(problem)
    step, goal = d.observer_features(problem, walk, features, tables)
    assert step.shape == (len(walk) + 1, d.observer_step_width(features, problem.n_goals))
    assert goal.shape == (len(walk) + 1, problem.n_goals, 5)
    assert step.dtype == goal.dtype == np.float32
    k = len(walk) // 2
    s2, g2 = d.observer_features(problem, walk.prefix(k), features, tables)
    np.testing.assert_array_equal(s2, step[: k + 1])
    np.testing.assert_array_equal(g2, goal[: k + 1])


def test_pretraining_walks(problem):
    from observers.pretrain import DataConfig

    d = domain_of(problem)
    c = DataConfig(n_honest=2, n_noisy=2, n_varied=3, min_start_cost=0.1)
    walks, labels, kinds = d.pretraining_walks(problem, c, np.random.default_rng(0), 1.0)
    assert len(walks) == len(labels) == len(kinds) == problem.n_goals * 7
    assert sorted(set(labels)) == list(range(problem.n_goals))
    for w, g in zip(walks, labels):
        assert isinstance(w, d.trajectory_type) and np.allclose(w.end, problem.goals[g])


# -- the trajectory types ----------------------------------------------------------------------------
@pytest.mark.parametrize("walk", [Trajectory.from_cells([(0, 0), (1, 1), (2, 1)]),
                                  PointTrajectory.from_points([(0.5, 0.5), (1.5, 1.5), (2.25, 1.5)])])
def test_trajectory_types_share_the_record_and_drawing_interface(walk):
    again = type(walk).from_vertices(np.asarray(walk.vertices).astype(type(walk).STORE_DTYPE))
    np.testing.assert_array_equal(again.vertices, walk.vertices)
    assert type(walk).RECORD_KEY in ("cells", "points")
    assert walk.positions().shape == (3, 2) and walk.positions().dtype == np.float64
    assert walk.visited_cells(8, 5).tolist() == [[0, 0], [1, 1], [2, 1]]
    np.testing.assert_allclose(walk.arc_length(), [0.0, math.sqrt(2.0), math.sqrt(2.0) + (1.0 if walk.MAP_UNITS is False else 0.75)])


def test_trajectory_from_record():
    grid = trajectory_from_record({"cells": [[0, 0], [1, 0]]})
    plane = trajectory_from_record({"points": [[0.5, 0.5], [1.0, 0.5]]})
    assert isinstance(grid, Trajectory) and grid.to_list() == [[0, 0], [1, 0]]
    assert isinstance(plane, PointTrajectory) and plane.to_list() == [[0.5, 0.5], [1.0, 0.5]]
    with pytest.raises(InvalidTrajectoryError, match="holds no walk"):
        trajectory_from_record({"edges": [1, 2]})
