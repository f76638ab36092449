"""Benchmark problems by name (drl-N, NAME/gK), the named suites and their listing in ``maps``."""

from __future__ import annotations

import json

import pytest

from dpp import builtin_problem
from dpp.drl import benchmark_records
from dpp.cli import main
from dpp.errors import DPPError
from dpp.suites import SUITES, UnknownSuiteError, suite_problems


def test_drl_names_are_the_rows_of_drl_gr():
    records = benchmark_records()
    for n in (1, 13, 24, 40):
        p, r = builtin_problem(f"drl-{n}"), records[n - 1].problem
        assert p.name == f"drl-{n}" and p.diagonal_cost == 1.414
        assert (p.start, p.goals, p.true_goal) == (r.start, r.goals, 0)
        assert p.grid.terrain.tobytes() == r.grid.terrain.tobytes()
    assert builtin_problem("drl-13", diagonal_cost=2 ** 0.5).diagonal_cost == 2 ** 0.5
    assert builtin_problem("standard-49").diagonal_cost == 2 ** 0.5


def test_goal_suffix_makes_that_goal_the_true_goal():
    base = builtin_problem("drl-13")
    for k in range(base.n_goals):
        p = builtin_problem(f"drl-13/g{k}")
        assert p.true_goal == k and p.goals == base.goals and p.name == f"drl-13/g{k}"
    assert builtin_problem("standard-49/g0").true_goal == 0
    with pytest.raises(DPPError, match="g0 .. g4"):
        builtin_problem("drl-13/g5")
    with pytest.raises(DPPError, match="1 to 40"):
        builtin_problem("drl-41")


def test_paper_suites_have_five_goal_problems_of_the_right_maps():
    records = benchmark_records()
    assert suite_problems("drl-49") == tuple(f"drl-{n}" for n in (13, 14, 15, 16, 21, 22, 23, 24))
    assert suite_problems("drl-100") == tuple(f"drl-{n}" for n in (29, 30, 31, 32, 37, 38, 39, 40))
    for suite, maps in (("drl-49", {"49_low", "49_high"}), ("drl-100", {"100_island", "100_maze"})):
        rows = [records[int(n[4:]) - 1] for n in suite_problems(suite)]
        assert {r.map_name for r in rows} == maps and all(r.problem.n_goals == 5 for r in rows)
    assert len(suite_problems("drl-all")) == 40


def test_one_problem_suites_and_every_goal_suites():
    assert suite_problems("standard-49") == ("standard-49",)
    assert suite_problems("drl-7/g1") == ("drl-7/g1",)
    assert suite_problems("goals:drl-13") == tuple(f"drl-13/g{k}" for k in range(5))
    assert suite_problems("goals:drl-1") == ("drl-1/g0", "drl-1/g1", "drl-1/g2")  # three candidates
    g49 = suite_problems("goals:drl-49")
    assert len(g49) == 40 and g49[:6] == tuple(f"drl-13/g{k}" for k in range(5)) + ("drl-14/g0",)
    for bad, msg in (("nope", "unknown suite"), ("goals:drl-13/g1", "already fixes"), ("drl-13/g9", "no g9")):
        with pytest.raises(DPPError, match=msg):
            suite_problems(bad)
    assert issubclass(UnknownSuiteError, DPPError)


def test_maps_lists_benchmark_problems_and_suites(capsys):
    assert main(["maps", "--json"]) == 0
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    kinds = {}
    for r in rows:
        kinds.setdefault(r["kind"], []).append(r["name"])
    assert {"standard-49", "pirate-49"} <= set(kinds["generated"])
    assert kinds["benchmark"] == [f"drl-{n}" for n in range(1, 41)]
    assert set(kinds["suite"]) == set(SUITES)
    assert main(["maps"]) == 0
    text = capsys.readouterr().out
    assert "drl-13..16" in text and "goals:NAME" in text and "drl-49" in text


def test_problem_option_takes_benchmark_names(capsys):
    assert main(["plan", "--problem", "drl-13/g2", "--method", "honest", "--json"]) == 0
    rec = json.loads(capsys.readouterr().out)
    assert rec["problem"] == "drl-13/g2" and rec["true_goal"] == 2 and rec["cost_ratio"] == pytest.approx(1.0)
