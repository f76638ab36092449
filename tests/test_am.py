"""AM against the original implementation's outputs and the rule's invariants."""

import numpy as np
import pytest

from dpp import GridMap, Problem
from planners import am_path, problem_fields


def test_am_reproduces_reference_sample_cell_for_cell(drl_records, reference_sample):
    for ref in reference_sample:
        problem = drl_records[ref["row"]].problem
        assert problem.start == tuple(ref["start"]) and problem.real_goal == tuple(ref["real_goal"])
        path = am_path(problem)
        assert path.to_list() == ref["am_path"], f"row {ref['row']}"
        assert path.cost(1.414) == pytest.approx(ref["am_cost"], abs=1e-6)


def test_am_cost_ratios_on_all_40_problems_match_the_reference_statistics(drl_records):
    ratios = []
    for rec in drl_records:
        path = am_path(rec.problem)
        assert path.start == rec.problem.start and path.end == rec.problem.real_goal
        assert not path.info["truncated"]
        ratios.append(path.cost(1.414) / rec.optcost)
    # the original AM code (Liu et al., AAMAS 2021) on the 40 problems: mean 1.33 (min 1.04, max 1.79)
    assert np.mean(ratios) == pytest.approx(1.33, abs=0.005)
    assert min(ratios) == pytest.approx(1.04, abs=0.005)
    assert max(ratios) == pytest.approx(1.79, abs=0.01)


def test_am_walk_invariants(drl_records):
    for rec in drl_records[::5]:
        p = rec.problem
        path = am_path(p)
        path.validate(p.grid)
        flat = path.flat(p.grid)
        assert len(set(flat.tolist())) == len(flat), "AM never revisits a cell"
        d_real = problem_fields(p).dist[p.true_goal, flat]
        assert np.all(np.diff(d_real) <= 1e-9), "no move increases the real goal's cost-to-go"


def test_am_with_no_fake_goal_to_approach_is_optimal():
    # Corridor: the fake goal lies behind the start, so it is dropped at once and AM walks optimally.
    grid = GridMap.from_string(".......")
    p = Problem(grid, (2, 0), [(6, 0), (0, 0)], true_goal=0)
    path = am_path(p)
    assert path.to_list() == [[2, 0], [3, 0], [4, 0], [5, 0], [6, 0]]


def test_am_hand_computed_open_grid():
    # 3x5 open map, start bottom middle, real goal top-left, fake goal top-right.  The first move
    # must keep the real goal's cost non-increasing; the most ambiguous such move is straight up
    # (N: optimal for both goals... both Q-differences 0 keeps p uniform, entropy 1 bit).
    grid = GridMap.from_string(".....\n.....\n.....")
    p = Problem(grid, (2, 2), [(0, 0), (4, 0)], true_goal=0, diagonal_cost=1.5)
    path = am_path(p)
    assert path.cells[1].tolist() == [2, 1]
    assert path.end == (0, 0)
