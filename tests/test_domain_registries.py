"""The registries by domain name above the domains (issue 28's last refactor, issue 29's frontier on graphs):
route libraries (:mod:`learners.routes`), walk tables and pictures (:mod:`dpp.envs`), Masters & Sardina's
analysis (:class:`dpp.domain.Domain`), and the static frontier on a road graph.

Oracles: networkx Dijkstra on the road graph's own edges for ``C*`` and every route's cost; a midpoint grid
over α of the AM observer's own posterior for ``P(G*)``; a renamed copy of the grid domain (a "fourth"
domain registered from outside) that must behave exactly as the grid; and the outputs recorded before the
refactor (the anticipating agent's library and choices, the road frontier), which must not move.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import networkx as nx
import numpy as np
import pytest

from dpp import GridMap, Problem, builtin_problem
from dpp.domain import domain_of, register_domain, unregister_domain
from dpp.errors import DPPError, InvalidProblemError, PlanningError
from dpp.metrics import prefix_index
from learners.graph_routes import GraphRouteLibrary
from learners.routes import (ROUTE_LIBRARIES, RouteLibrary, has_route_library, register_route_library,
                             route_library_class)
from observers.cost_based import AMObserver
from planners.domains.grid import GridDomain

pytestmark = pytest.mark.usefixtures("one_torch_thread")

TINY = "\n".join(["..........", "..........", "....TT....", "....TT....", "..........", ".........."])


@pytest.fixture(scope="module")
def tiny() -> Problem:
    return Problem(GridMap.from_string(TINY, "tiny"), (0, 3), [(9, 0), (9, 5), (5, 0)], 0, 1.414, "tiny")


@pytest.fixture(scope="module")
def road():
    return builtin_problem("road-oakland-1")


@pytest.fixture(scope="module")
def road_nx(road) -> nx.DiGraph:
    """The road graph's own edges (CSR) as a networkx digraph of node indices."""
    g = road.graph
    out = nx.DiGraph()
    out.add_nodes_from(range(g.n_nodes))
    for u in range(g.n_nodes):
        for k in range(g.indptr[u], g.indptr[u + 1]):
            out.add_edge(u, int(g.heads[k]), weight=float(g.weights[k]))
    return out


class Grid2Domain(GridDomain):
    """The grid under another name: a domain the shipped registries do not know."""

    name = "grid2"


@dataclass(frozen=True)
class Grid2Problem(Problem):
    pass


@pytest.fixture()
def grid2():
    """Register the renamed grid for one test, and forget it (and its registry entries) afterwards."""
    from dpp.envs.render import PICTURES
    from dpp.envs.tables import WALK_TABLES

    register_domain(Grid2Problem, Grid2Domain())
    yield
    unregister_domain(Grid2Problem)
    for registry in (ROUTE_LIBRARIES, WALK_TABLES, PICTURES):
        registry.pop("grid2", None)


def _as_grid2(p: Problem) -> Grid2Problem:
    return Grid2Problem(p.grid, p.start, p.goals, p.true_goal, p.diagonal_cost, p.name)


def _p_true_oracle(observer, route, goal: int, n: int = 2001) -> float:
    post = observer.posterior(route)[:, goal]
    alphas = 0.4 + 0.2 * (np.arange(n) + 0.5) / n
    return float(np.mean([post[prefix_index(len(route), a)] for a in alphas]))


# -- the route-library registry --------------------------------------------------------------------
def test_each_domain_has_its_route_library_or_a_refusal_naming_the_fix(tiny, road):
    assert route_library_class(tiny) is RouteLibrary
    assert route_library_class(road) is GraphRouteLibrary
    assert has_route_library(tiny) and has_route_library(road)
    plane = builtin_problem("drl-13-c")
    assert not has_route_library(plane)
    with pytest.raises(InvalidProblemError, match=r"continuous domain.*register_route_library\('continuous'"):
        route_library_class(plane)
    with pytest.raises(DPPError, match="RouteLibrary subclass"):
        register_route_library("continuous", dict)
    assert "continuous" not in ROUTE_LIBRARIES
    # the cache keys tell maps, starts and true goals apart, and equal problems share one
    assert RouteLibrary.cache_key(tiny) == RouteLibrary.cache_key(tiny.with_true_goal(0))
    assert RouteLibrary.cache_key(tiny) != RouteLibrary.cache_key(tiny.with_true_goal(1))
    assert GraphRouteLibrary.cache_key(road) != GraphRouteLibrary.cache_key(road.with_start(0))


def test_a_registered_domain_gets_the_grids_frontier_with_no_other_change(tiny, grid2):
    from dpp.game.frontier import static_frontier

    q = _as_grid2(tiny)
    with pytest.raises(InvalidProblemError, match="grid2 domain"):
        static_frontier(q, AMObserver(q), (1.25,), methods=("honest",))
    register_route_library("grid2", RouteLibrary)
    a = static_frontier(tiny, AMObserver(tiny), (1.1, 1.5), methods=("honest", "am", "ds2")).to_dict()
    b = static_frontier(q, AMObserver(q), (1.1, 1.5), methods=("honest", "am", "ds2")).to_dict()
    assert a == b


def test_every_trajectory_type_copies_itself_with_new_info(road):
    from dpp import Trajectory
    from dpp.continuous import PointTrajectory

    walks = [Trajectory.from_cells([(0, 0), (1, 1)], {"a": 1}), PointTrajectory.from_points([(0.5, 0.5), (1.0, 0.5)], {"a": 1}),
             road.walk(np.array([39, 32]))]
    for w in walks:
        info = {"b": 2}
        c = w.with_info(info)
        assert type(c) is type(w) and c.info == {"b": 2} and c.info is not info and w.info.get("b") is None
        assert np.array_equal(c.vertices, w.vertices)
    assert walks[2].with_info().graph is road.graph


# -- the anticipating agent: what it chose before the refactor -------------------------------------
def _anticipating_run(problem, source):
    from dpp.game.protocol import run_rdpp
    from learners.anticipate import AnticipateConfig, AnticipatingAgent
    from learners.surrogate import Surrogate, SurrogateConfig

    sur = Surrogate.pretrain(problem, 3, SurrogateConfig(quick=True, distill_lr=0.0))
    agent = AnticipatingAgent(AnticipateConfig(horizon=2, candidates=3, pool=4, budget=1.5), seed=0, surrogate=sur,
                              route_sources=[source], samples_per_source=3)
    records = run_rdpp(problem, agent, AMObserver(problem), episodes=4, seed=0)
    return agent, records


def test_the_anticipating_agent_on_a_grid_is_as_before(tiny):
    from planners import honest_path

    agent, records = _anticipating_run(tiny, lambda p, rng: honest_path(p, beta=2.0, rng=rng))
    lib, _ = agent.library(tiny)
    assert lib.names == ["honest", "am", "deam", "ds1", "am/g1", "ds1/g1", "ds2/g1", "via/g1@0.25", "via/g1@0.5",
                         "via/g1@0.75", "am/g2", "via/(1,1)", "via/(3,1)", "via/(5,1)", "via/(7,1)", "via/(9,1)",
                         "via/(1,3)", "via/(3,3)", "via/(7,3)", "via/(1,5)", "via/(3,5)", "via/(5,5)", "via/(7,5)"]
    # every sampled walk reaches the goal within the budget here: the library plus 3 per episode
    assert [r.trajectory.info["library_size"] for r in records] == [26] * 4
    assert [r.trajectory.info["route"] for r in records] == ["via/(3,5)"] * 4
    assert [r.p_true for r in records] == pytest.approx([0.1940130780191377] * 4, abs=1e-12)


def test_the_anticipating_agent_on_a_road_graph_is_as_before(road, road_nx):
    from planners.graph.walks import graph_honest_path

    agent, records = _anticipating_run(road, lambda p, rng: graph_honest_path(p, beta=2.0 / 50, rng=rng))
    lib, _ = agent.library(road)
    assert lib.names == ["honest", "via/g0@0.75", "via/1", "via/6", "via/9", "via/16", "via/18", "via/20", "via/22",
                         "via/74"]
    assert [r.trajectory.info["library_size"] for r in records] == [13] * 4
    assert [r.trajectory.info["route"] for r in records] == ["via/9", "via/9", "via/18", "via/18"]
    assert [r.p_true for r in records] == pytest.approx([1 / 3] * 4, abs=1e-12)
    c_star = nx.dijkstra_path_length(road_nx, road.start, road.real_goal)
    for rec in records:  # the walked route's cost ratio is networkx's
        v = rec.trajectory.vertices.tolist()
        cost = sum(road_nx.edges[a, b]["weight"] for a, b in zip(v, v[1:]))
        assert rec.cost_ratio == pytest.approx(cost / c_star, rel=1e-12)


# -- the static frontier on a road graph -----------------------------------------------------------
def test_the_frontier_of_a_road_graph_by_the_command_line(road, road_nx, tmp_path, capsys):
    from dpp.cli import main
    from dpp.game.registry import PLANNER_METHODS

    png = tmp_path / "road.png"
    assert main(["frontier", "--problem", "road-oakland-1", "--observer", "am", "--budgets", "1.1,1.25,1.5,2.0",
                 "--json", "--plot", str(png)]) == 0
    d = json.loads(capsys.readouterr().out)
    assert png.read_bytes()[:4] == b"\x89PNG"
    assert d["budgets"] == [1.1, 1.25, 1.5, 2.0]
    c_star = nx.dijkstra_path_length(road_nx, road.start, road.real_goal)
    assert d["optimal_cost"] == pytest.approx(c_star, rel=1e-12)
    # the library's routes, costed by networkx and scored by the AM observer's own posterior
    lib = GraphRouteLibrary.build(road, 2.0)
    observer = AMObserver(road)
    by_name = dict(zip(lib.names, lib.routes))
    for row in d["route_library"]:
        assert {"cost_ratio", "p_true", "kind", "name"} <= set(row)
        v = by_name[row["name"]].vertices.tolist()
        cost = sum(road_nx.edges[a, b]["weight"] for a, b in zip(v, v[1:]))
        assert row["cost_ratio"] == pytest.approx(cost / c_star, rel=1e-12) and row["cost_ratio"] <= row["budget"] + 1e-9
        assert row["p_true"] == pytest.approx(_p_true_oracle(observer, by_name[row["name"]], road.true_goal), abs=1e-3)
    # the numbers at the first run (the frontier falls at budget 2: ds1 by the first fake goal)
    assert [(r["name"], r["kind"], r["routes"]) for r in d["route_library"]] == [
        ("honest", "honest", 2), ("honest", "honest", 3), ("honest", "honest", 10), ("ds1/g0", "ds1", 21)]
    assert [r["p_true"] for r in d["route_library"]] == pytest.approx([1 / 3, 1 / 3, 1 / 3, 0.1343966192735738],
                                                                      abs=1e-12)
    assert set(d["planners"]) == set(PLANNER_METHODS)
    assert d["planners"]["honest"]["cost_ratio"] == pytest.approx(1.0)
    assert d["planners"]["ds1"]["cost_ratio"] == pytest.approx(1.1958590997483818, rel=1e-12)
    assert d["planners"]["ds4"]["p_true"] is None and "truthful node" in d["planners"]["ds4"]["error"]


def test_the_exact_search_is_refused_on_a_graph_by_name(road):
    from dpp.game.frontier import exact_frontier, static_frontier

    with pytest.raises(InvalidProblemError, match="road-oakland-1 is a GraphProblem.*grid problems"):
        static_frontier(road, "am", (1.5,), exact=True)
    with pytest.raises(InvalidProblemError, match="grid problems"):
        exact_frontier(road, AMObserver(road), 1.5)


# -- the environments: a domain with walk tables and pictures --------------------------------------
def test_a_registered_domain_walks_the_environment_as_the_grid_does(grid2):
    from dpp.envs import RDPPEnv
    from dpp.envs.render import PICTURES, register_picture
    from dpp.envs.tables import WALK_TABLES, register_walk_table

    p = builtin_problem("drl-13")
    q = _as_grid2(p)
    with pytest.raises(DPPError, match=r"grid2 domain.*register_walk_table\('grid2'"):
        RDPPEnv(q, "am")
    register_walk_table("grid2", WALK_TABLES["grid"])

    def roll(prob, mode):
        env = RDPPEnv(prob, "am", render_mode=mode, budget=1.5)
        rng = np.random.default_rng(0)
        out = [str(env.observation_space)]
        env.reset(seed=3)
        for _ in range(120):
            a = int(rng.choice(np.flatnonzero(env.action_masks())))
            obs, r, term, trunc, info = env.step(a)
            out.append((a, r, obs["cell"].tolist(), obs["features"].tobytes()))
            if term or trunc:
                out += [info["p_true"], info["trajectory"].to_list()]
                env.reset()
        if mode is not None:
            picture = env.render()
            out.append(picture if mode == "ansi" else picture.tobytes())
        return out

    assert roll(p, None) == roll(q, None)
    with pytest.raises(DPPError, match=r"register_picture\('grid2'"):
        roll(q, "ansi")
    register_picture("grid2", *PICTURES["grid"])
    assert roll(p, "ansi") == roll(q, "ansi")
    assert roll(p, "rgb_array") == roll(q, "rgb_array")


def test_the_environment_refuses_a_domain_without_walk_tables():
    from dpp.envs import RDPPEnv

    with pytest.raises(DPPError, match=r"continuous domain.*register_walk_table"):
        RDPPEnv("drl-13-c", "am")
    with pytest.raises(InvalidProblemError, match="no domain is registered"):
        RDPPEnv(object(), "am")


# -- Masters & Sardina's analysis asks the domain --------------------------------------------------
def test_masters_sardinas_analysis_asks_the_domain(tiny, road, grid2):
    from planners import deception_plan, ds_path, truthful_fraction, truthful_mask

    q = _as_grid2(tiny)
    assert np.array_equal(truthful_mask(q), truthful_mask(tiny))
    assert deception_plan(q).target == deception_plan(tiny).target
    walk = ds_path(tiny, 2)
    assert truthful_fraction(q, walk) == truthful_fraction(tiny, walk)
    assert truthful_mask(road).shape == (road.graph.n_nodes,) and domain_of(road).truthful_mask(road).dtype == bool
    plane = builtin_problem("drl-13-c")
    for f, args in ((truthful_mask, ()), (deception_plan, ()), (truthful_fraction, (None,))):
        with pytest.raises(PlanningError, match=r"drl-13-c: the continuous domain .*ds_path\(problem, s\) for s in \[1, 2\]"):
            f(plane, *args)
