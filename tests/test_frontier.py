"""The static deception–cost frontier (dpp.game.frontier) and ``python -m dpp frontier``."""

from __future__ import annotations

import itertools
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import networkx as nx
import numpy as np
import pytest

from dpp import GridMap, Problem, Trajectory
from dpp.errors import DPPError
from dpp.game.frontier import (depends_on_last_cell, exact_frontier, expected_p_true, pareto_staircase,
                               plot_frontier, route_kind, static_frontier)
from dpp.game.registry import PLANNER_METHODS
from observers.cost_based import AMObserver, DEAMObserver
from observers.masters_sardina import MastersSardinaObserver

ROOT = Path(__file__).resolve().parents[1]
TINY_MAP = """\
......
......
..@@..
......
......"""
BUDGETS = (1.0, 1.1, 1.25, 1.5)


@pytest.fixture(scope="module")
def tiny() -> Problem:
    return Problem(GridMap.from_string(TINY_MAP, name="tiny"), (0, 4), [(5, 0), (0, 0), (5, 4)], 0, 1.414,
                   name="tiny")


@pytest.fixture(scope="module")
def result(tiny):
    return static_frontier(tiny, AMObserver(tiny), BUDGETS, exact=True)


def test_frontier_is_monotone_and_within_budget(result):
    ps = [r["p_true"] for r in result.route_library]
    assert all(a >= b for a, b in zip(ps, ps[1:]))
    for r in result.route_library:
        assert 1.0 - 1e-12 <= r["cost_ratio"] <= r["budget"] + 1e-9
        assert r["kind"] == route_kind(r["name"])
    exact = [e["p_true"] for e in result.exact]
    assert all(a >= b for a, b in zip(exact, exact[1:]))
    for e in result.exact:
        assert e["cost_ratio"] <= e["budget"] + 1e-9


def test_exact_is_at_most_the_library(result):
    for lib, e in zip(result.route_library, result.exact):
        assert e["p_true"] <= lib["p_true"] + 1e-12
        assert e["gap"] == pytest.approx(lib["p_true"] - e["p_true"])
        assert e["gap"] >= -1e-12


def _brute_force_walks(problem: Problem, max_cost: float) -> list[Trajectory]:
    """Every move sequence (itertools.product over the 8 moves) of the right length, kept when legal,
    ending at the true goal (only there) and within the cost: independent of the search's pruning."""
    grid = problem.grid
    out = []
    goal = problem.real_goal
    max_moves = int(math.floor(max_cost))
    from dpp.moves import MOVES

    for n in range(1, max_moves + 1):
        for seq in itertools.product(range(8), repeat=n):
            cells = [problem.start]
            for a in seq:
                x, y = cells[-1]
                cells.append((x + int(MOVES[a][0]), y + int(MOVES[a][1])))
            if cells[-1] != goal or goal in cells[:-1]:
                continue
            if any(not grid.in_bounds(c) for c in cells):
                continue
            t = Trajectory.from_cells(cells)
            if t.invalid_reason(problem.grid) is None and t.cost(problem.diagonal_cost) <= max_cost + 1e-9:
                out.append(t)
    return out


@pytest.mark.parametrize("make", [AMObserver, lambda p: MastersSardinaObserver(p, "simple", beta=1.0)],
                         ids=["am", "ms-simple"])
def test_exact_equals_brute_force_on_a_tiny_map(make):
    # 3 x 2 open map: start bottom left, true goal bottom right, a decoy top left
    p = Problem(GridMap.from_string("...\n..."), (0, 1), [(2, 1), (0, 0)], 0, 1.414)
    obs = make(p)
    for budget in (1.0, 1.5, 2.5):
        walks = _brute_force_walks(p, budget * 2.0)
        brute = min(expected_p_true(obs, p, t) for t in walks)
        methods = ("enumeration", "programme") if depends_on_last_cell(obs) else ("enumeration",)
        for method in methods:
            search = exact_frontier(p, obs, budget, method=method)
            assert search.at(budget)["p_true"] == pytest.approx(brute, abs=1e-12)
            assert search.at(budget)["routes"] == len(walks)
        assert exact_frontier(p, obs, budget).method == ("dynamic programme" if len(methods) == 2 else "enumeration")


@pytest.mark.parametrize("make", [AMObserver, DEAMObserver, lambda p: MastersSardinaObserver(p, "minimal")],
                         ids=["am", "deam", "ms-minimal"])
def test_programme_equals_enumeration(tiny, make):
    obs = make(tiny)
    enum = exact_frontier(tiny, obs, 1.4, method="enumeration")
    prog = exact_frontier(tiny, obs, 1.4, method="programme")
    for b in (1.0, 1.1, 1.25, 1.4):
        e, d = enum.at(b), prog.at(b)
        assert d["p_true"] == pytest.approx(e["p_true"], abs=1e-9)
        assert d["routes"] == e["routes"]
        assert d["cost_ratio"] <= b + 1e-9
        # the programme's route is scored by the observer itself
        assert d["p_true"] == pytest.approx(expected_p_true(obs, tiny, Trajectory.from_cells(d["path"])))


def test_programme_refused_where_it_does_not_hold(tiny):
    with pytest.raises(DPPError, match="last cell only"):
        exact_frontier(tiny, MastersSardinaObserver(tiny, "simple"), 1.2, method="programme")
    with pytest.raises(DPPError, match="last cell only"):
        exact_frontier(tiny, AMObserver(tiny), 1.2, route_set="simple", method="programme")


def test_exact_hand_computed_corridor():
    # "...", start in the middle, true goal right, decoy left: within cost 3 the walk may step to the decoy
    # and back; the observer then sees one move (alpha T in [1.2, 1.8]) towards the decoy:
    # P(G*) = e^-2 / (e^-2 + e^0) under AM (beta 1)
    p = Problem(GridMap.from_string("..."), (1, 0), [(2, 0), (0, 0)], 0, 1.414)
    s = exact_frontier(p, AMObserver(p), 3.0)
    assert s.at(1.0)["p_true"] == pytest.approx(0.5)
    assert s.at(2.9)["p_true"] == pytest.approx(0.5)
    assert s.at(3.0)["p_true"] == pytest.approx(1 / (1 + math.e ** 2))
    assert s.at(3.0)["path"] == [[1, 0], [0, 0], [1, 0], [2, 0]]
    with pytest.raises(DPPError, match="above the largest budget"):
        s.at(3.5)


def test_simple_paths_match_networkx(tiny):
    obs = AMObserver(tiny)
    budget = 1.25
    s = exact_frontier(tiny, obs, budget, route_set="simple")
    g = nx.DiGraph()
    nbr, grid = tiny.grid.neighbours(8, False), tiny.grid
    for i in range(grid.n_cells):
        for a, j in enumerate(nbr[i]):
            if j >= 0:
                g.add_edge(i, int(j), w=tiny.diagonal_cost if a % 2 == 0 else 1.0)  # even actions: diagonal
    from planners.fields import problem_fields

    c_star = problem_fields(tiny).optimal_cost(tiny.start, tiny.true_goal)
    best, n = math.inf, 0
    for path in nx.all_simple_paths(g, grid.index(tiny.start), grid.index(tiny.real_goal), cutoff=int(budget * c_star)):  # a move costs >= 1
        cost = nx.path_weight(g, path, "w")
        if cost <= budget * c_star + 1e-9:
            n += 1
            best = min(best, expected_p_true(obs, tiny, Trajectory.from_flat(grid, np.array(path))))
    assert n == len(s.p_true)
    assert s.at(budget)["p_true"] == pytest.approx(best)


def test_exact_refuses_a_large_search(tiny, monkeypatch):
    with pytest.raises(DPPError, match="more than 10 routes"):
        exact_frontier(tiny, AMObserver(tiny), 1.5, max_routes=10, method="enumeration")
    import dpp.game.route_search as route_search

    monkeypatch.setattr(route_search, "MAX_PROGRAMME_WORK", 10.0)
    with pytest.raises(DPPError, match="times the work allowed"):
        exact_frontier(tiny, AMObserver(tiny), 1.5)


def test_planners_are_points_scored_like_the_library(tiny, result):
    assert set(result.planners) == set(PLANNER_METHODS)
    assert result.planners["honest"]["cost_ratio"] == pytest.approx(1.0)
    from dpp.game.registry import make_planner

    route = make_planner("am").plan(tiny, np.random.default_rng(0))
    assert result.planners["am"]["p_true"] == pytest.approx(expected_p_true(AMObserver(tiny), tiny, route))
    # the library's own scoring of its AM route is the same number (the same D)
    from learners.anticipate import RouteLibrary

    lib = RouteLibrary.build(tiny, 2.0)
    d = lib.expected_p_true(AMObserver(tiny))
    same = [i for i, r in enumerate(lib.routes) if np.array_equal(r.cells, route.cells)]
    if same:
        assert d[same[0]] == pytest.approx(result.planners["am"]["p_true"])


def test_pareto_staircase():
    stairs = pareto_staircase(np.array([1.0, 1.2, 1.1, 1.3]), np.array([0.8, 0.5, 0.9, 0.5]))
    assert stairs == [(1.0, 0.8, 0), (1.2, 0.5, 1)]


def test_observer_by_name(tiny, result):
    by_name = static_frontier(tiny, "am", BUDGETS, methods=("honest",))
    assert by_name.route_library == result.route_library
    with pytest.raises(DPPError, match="held fixed"):
        static_frontier(tiny, "lstm-quick", BUDGETS)


def test_bad_budgets(tiny):
    for bad in ([0.9], [], [math.nan]):
        with pytest.raises(DPPError):
            static_frontier(tiny, AMObserver(tiny), bad)


def test_plot_frontier(result, tmp_path):
    out = tmp_path / "f.png"
    plot_frontier(result, out)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# -- the command line ------------------------------------------------------------------------------
def _run(*argv: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
    return subprocess.run([sys.executable, "-m", "dpp", "frontier", *argv], capture_output=True, text=True, env=env,
                          cwd=ROOT, timeout=600)


@pytest.fixture(scope="module")
def tiny_map(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("frontier") / "tiny.map"
    path.write_text(f"type octile\nheight 5\nwidth 6\nmap\n{TINY_MAP}\n")
    return path


@pytest.fixture(scope="module")
def small_map(tmp_path_factory) -> Path:
    """4 x 3, open: every walk within budget 2 is a few thousand routes."""
    path = tmp_path_factory.mktemp("frontier") / "small.map"
    path.write_text("type octile\nheight 3\nwidth 4\nmap\n....\n....\n....\n")
    return path


def test_cli_json_contract_and_plot(small_map, tmp_path):
    png = tmp_path / "f.png"
    r = _run("--map", str(small_map), "--start", "0,2", "--goals", "3,2", "0,0", "3,0", "--diagonal-cost", "1.414",
             "--observer", "am", "--budgets", "1.1,1.25,1.5,2.0", "--exact", "--json", "--plot", str(png))
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["budgets"] == [1.1, 1.25, 1.5, 2.0]
    assert len(d["route_library"]) == 4
    for row in d["route_library"]:
        assert {"cost_ratio", "p_true", "kind", "name"} <= set(row)
    for method in PLANNER_METHODS:
        assert {"cost_ratio", "p_true"} <= set(d["planners"][method])
    assert d["planners"]["honest"]["cost_ratio"] == pytest.approx(1.0)
    assert [e["budget"] for e in d["exact"]] == d["budgets"]
    assert png.read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize("argv, message", [
    (["--problem", "drl-13", "--budgets", "0.9"], "cost ratios >= 1"),
    (["--problem", "drl-13", "--budgets", "1.1,x"], "cost ratios >= 1"),
    (["--problem", "drl-13", "--observer", "nobody"], "unknown observer"),
    (["--problem", "no-such-problem"], "no-such-problem"),
    (["--problem", "drl-13", "--observer", "am:beta=x"], "beta"),
    (["--problem", "drl-13", "--observer", "lstm-quick"], "--fixed"),
    (["--problem", "drl-13", "--observer", "am", "--fixed"], "drop --fixed"),
    (["--problem", "drl-13", "--prefix-range", "0.6,0.4"], "--prefix-range"),
    (["--problem", "drl-13", "--exact", "--max-routes", "0"], "--max-routes"),
    (["--problem", "drl-1-c"], "has no route library"),
    (["--problem", "road-oakland-1", "--exact"], "for grid problems"),
    (["--problem", "drl-13", "--routes", "simple"], "--exact"),
    (["--problem", "drl-13", "--cache-dir", "/tmp"], "a learned observer"),
])
def test_cli_bad_input_exits_2_with_one_line(argv, message, capsys):
    from dpp.cli import main

    assert main(["frontier", *argv]) == 2  # in-process: the same main() as python -m dpp, faster
    out, err = capsys.readouterr()
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and message in lines[0], err


def test_cli_exact_refused_when_too_large(tiny_map):
    r = _run("--map", str(tiny_map), "--start", "0,4", "--goals", "5,0", "0,0", "--observer", "ms-simple",
             "--budgets", "2.0", "--exact", "--max-routes", "100")
    assert r.returncode == 2
    assert "more than 100 routes" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_cli_help_has_an_example():
    r = _run("--help")
    assert r.returncode == 0 and "python -m dpp frontier --problem drl-13" in r.stdout
