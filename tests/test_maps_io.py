"""Map, MovingAI scenario and problem I/O, and the validation of problems and trajectories.

Every bad input must raise the matching domain error (a :class:`dpp.DPPError`) whose message names
the problem; the expected values of the good inputs are parsed here independently (csv, by hand).
"""

from __future__ import annotations

import csv
import re
import warnings
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from dpp import (
    DPPError,
    GridMap,
    InvalidProblemError,
    InvalidTrajectoryError,
    MapFormatError,
    MapHeaderWarning,
    Problem,
    Trajectory,
    UnreachableGoalError,
    read_map,
    read_problems,
    read_scen,
    write_map,
)

from dpp.drl import benchmark_dir

DRL = benchmark_dir()
HEADER = "type octile\nheight {h}\nwidth {w}\nmap\n"


def write(tmp_path: Path, name: str, text: str) -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="ascii")
    return p


# ---------------------------------------------------------------------------------------------
# read_map: malformed files
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "text, pattern",
    [
        (HEADER.format(h=2, w=3) + "...\n..\n", r"line 6: row has 2 characters but the first row has 3"),
        (HEADER.format(h=2, w=3) + "...\n.x.\n", r"line 6, column 2: unknown map character 'x'"),
        (HEADER.format(h=2, w=3) + "...\n. .\n", r"line 6, column 2: unknown map character ' '"),
        ("...\n...\n", r"missing header"),
        ("", r"missing header"),
        ("type octile\nheight 2\nwidth 3\n", r"missing header"),
        ("type octile\nwidth 3\nmap\n...\n...\n", r"line 2: expected 'height N', got 'width 3'"),
        ("type octile\nheight 2\nmap\n...\n...\n", r"line 3: expected 'width N', got 'map'"),
        ("type octile\nheight 2\nwidth 3\n...\n...\n", r"line 4: expected 'map', got '...'"),
        ("height 2\nwidth 3\nmap\n...\n...\n", r"line 1: expected 'type octile', got 'height 2'"),
        ("type octile\nheight two\nwidth 3\nmap\n...\n...\n", r"line 2: 'height' must be an integer, got 'two'"),
        ("type octile\nheight 2.5\nwidth 3\nmap\n...\n...\n", r"'height' must be an integer, got '2.5'"),
        (HEADER.format(h=10**9, w=3) + "...\n...\n", r"line 2: height 1000000000 is out of range"),
        (HEADER.format(h=2, w=10**9) + "...\n...\n", r"line 3: width 1000000000 is out of range"),
        (HEADER.format(h=0, w=3) + "...\n", r"height 0 is out of range"),
        (HEADER.format(h=-2, w=3) + "...\n...\n", r"height -2 is out of range"),
        (HEADER.format(h=2, w=3), r"the map body is empty"),
        (HEADER.format(h=2, w=3) + "\n\n\n", r"the map body is empty"),
        (HEADER.format(h=2, w=3) + "\n...\n", r"line 5: empty map row"),
        (HEADER.format(h=1, w=4097) + "." * 4097 + "\n", r"out of range"),
        (HEADER.format(h=1, w=4096) + "." * 4097 + "\n", r"4097 x 1 cells exceeds the limit of 4096"),
    ],
)
def test_read_map_rejects_malformed_files(tmp_path, text, pattern):
    p = write(tmp_path, "bad.map", text)
    with pytest.raises(MapFormatError, match=pattern) as info:
        read_map(p)
    assert str(p) in str(info.value)  # the message names the file


def test_read_map_missing_or_unreadable_file(tmp_path):
    with pytest.raises(MapFormatError, match="map file not found"):
        read_map(tmp_path / "nope.map")
    with pytest.raises(MapFormatError, match="cannot read the map file"):
        read_map(tmp_path)  # a directory
    p = tmp_path / "latin.map"
    p.write_bytes(HEADER.format(h=1, w=3).encode() + "..\xe9\n".encode("latin-1"))
    with pytest.raises(MapFormatError, match="cannot read the map file"):
        read_map(p)


def test_map_errors_are_domain_errors(tmp_path):
    p = write(tmp_path, "bad.map", HEADER.format(h=1, w=1) + "?\n")
    with pytest.raises(DPPError):
        read_map(p)
    with pytest.raises(ValueError):  # DPPError derives from ValueError
        read_map(p)


def test_from_string_and_terrain_validation():
    with pytest.raises(MapFormatError, match="the map body is empty"):
        GridMap.from_string("")
    with pytest.raises(MapFormatError, match="row has 1 characters but the first row has 2"):
        GridMap.from_string("..\n.")
    with pytest.raises(MapFormatError, match="non-empty 2-D array"):
        GridMap(np.zeros((0, 3), dtype=np.uint8))
    with pytest.raises(MapFormatError, match="terrain codes must be 0"):
        GridMap(np.full((2, 2), 7, dtype=np.uint8))


# ---------------------------------------------------------------------------------------------
# read_map: good files
# ---------------------------------------------------------------------------------------------
def test_island_header_mismatch_warns_and_the_body_decides():
    with pytest.warns(MapHeaderWarning, match=r"header says 100 x 100 but the body is 99 x 100"):
        grid = read_map(DRL / "100_island.map")
    assert (grid.width, grid.height) == (99, 100)
    assert grid.name == "100_island"
    lines = (DRL / "100_island.map").read_text().splitlines()[4:]
    assert len(lines) == 100 and {len(ln) for ln in lines} == {99}
    expect = np.array([[ch != "T" for ch in ln] for ln in lines])
    np.testing.assert_array_equal(grid.passable, expect)


def test_header_mismatch_in_a_written_file(tmp_path):
    p = write(tmp_path, "m.map", HEADER.format(h=3, w=5) + "....\n.T..\n")
    with pytest.warns(MapHeaderWarning, match=r"header says 5 x 3 but the body is 4 x 2"):
        grid = read_map(p)
    assert grid.shape == (2, 4)


def test_consistent_maps_do_not_warn():
    with warnings.catch_warnings():
        warnings.simplefilter("error", MapHeaderWarning)
        for name in ["empty", "49_low", "49_high", "100_maze"]:
            grid = read_map(DRL / f"{name}.map")
            body = (DRL / f"{name}.map").read_text().splitlines()[4:]
            assert grid.shape == (len(body), len(body[0]))


def test_read_map_characters_and_line_endings(tmp_path):
    p = write(tmp_path, "chars.map", "type octile\r\nheight 2\r\nwidth 7\r\nmap\r\n.GS@OTW\r\nWWW....\r\n\r\n")
    grid = read_map(p)
    np.testing.assert_array_equal(grid.terrain, [[0, 0, 0, 1, 1, 1, 2], [2, 2, 2, 0, 0, 0, 0]])
    np.testing.assert_array_equal(grid.passable, [[1, 1, 1, 0, 0, 0, 1], [1, 1, 1, 1, 1, 1, 1]])


def test_write_map_read_map_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    for h, w in [(1, 1), (3, 8), (17, 5)]:
        terrain = rng.choice(np.array([0, 1, 2], dtype=np.uint8), size=(h, w))
        grid = GridMap(terrain, name="x")
        p = tmp_path / f"rt_{h}_{w}.map"
        write_map(grid, p)
        lines = p.read_text().splitlines()
        assert lines[:4] == ["type octile", f"height {h}", f"width {w}", "map"]
        with warnings.catch_warnings():
            warnings.simplefilter("error", MapHeaderWarning)
            back = read_map(p)
        np.testing.assert_array_equal(back.terrain, terrain)
        assert back.name == f"rt_{h}_{w}"
    # A benchmark map survives the round trip too ('.'/'T' only).
    grid = read_map(DRL / "49_high.map")
    write_map(grid, tmp_path / "49_high.map")
    assert (tmp_path / "49_high.map").read_text() == (DRL / "49_high.map").read_text().replace("\r", "")


# ---------------------------------------------------------------------------------------------
# read_scen
# ---------------------------------------------------------------------------------------------
def test_read_scen(tmp_path):
    p = write(
        tmp_path,
        "s.scen",
        "version 1\n0\tm.map\t4\t3\t0\t0\t3\t2\t3.82842712\n\n1\tm.map\t4\t3\t1\t2\t2\t0\t2.41421356\n",
    )
    entries = read_scen(p)
    assert len(entries) == 2
    e = entries[1]
    assert (e.bucket, e.map_name, e.map_width, e.map_height) == (1, "m.map", 4, 3)
    assert e.start == (1, 2) and e.goal == (2, 0) and e.optimal_length == pytest.approx(2.41421356)
    assert entries[0].start == (0, 0) and entries[0].goal == (3, 2)


@pytest.mark.parametrize(
    "line, pattern",
    [
        ("0\tm.map\t4\t3\t0\t0\t3\t2\n", r"line 2: expected 9 fields .* got 8"),
        ("0\tm.map\t4\t3\t0\t0\t3\t2\t1.0\textra\n", r"line 2: expected 9 fields .* got 10"),
        ("0\tm.map\t4\t3\tx\t0\t3\t2\t1.0\n", r"line 2: non-numeric field"),
        ("0\tm.map\t4\t3\t0\t0\t3\t2\tlong\n", r"line 2: non-numeric field"),
    ],
)
def test_read_scen_malformed_line(tmp_path, line, pattern):
    p = write(tmp_path, "bad.scen", "version 1\n" + line)
    with pytest.raises(MapFormatError, match=pattern):
        read_scen(p)


def test_read_scen_missing_file(tmp_path):
    with pytest.raises(MapFormatError, match="scenario file not found"):
        read_scen(tmp_path / "none.scen")


# ---------------------------------------------------------------------------------------------
# read_problems
# ---------------------------------------------------------------------------------------------
def test_read_problems_on_drl_gr():
    with pytest.warns(MapHeaderWarning, match="100_island"):
        records = read_problems(DRL / "drl.GR")
    rows = list(csv.reader((DRL / "drl.GR").read_text().splitlines()))[1:]
    rows = [r for r in rows if r]
    assert len(records) == len(rows) == 40
    assert Counter(r.map_name for r in records) == {m: 8 for m in ["empty", "49_low", "49_high", "100_island", "100_maze"]}
    for rec, row in zip(records, rows):
        nums = [int(v) for v in row[3:] if v.strip()]
        p = rec.problem
        assert rec.map_name == row[0] and p.grid.name == row[0]
        assert rec.optcost == float(row[1])
        assert p.true_goal == 0 and p.real_goal == (nums[2], nums[3])
        assert p.n_goals == int(row[2]) + 1 and p.n_goals in (3, 5)
        assert p.start == (nums[0], nums[1])
        assert list(p.goals) == [(nums[i], nums[i + 1]) for i in range(2, len(nums), 2)]
        assert p.fake_goals == p.goals[1:]
        assert p.diagonal_cost == 1.414
    assert Counter(r.problem.n_goals for r in records) == {3: 20, 5: 20}
    assert [r.row for r in records] == list(range(40))
    # Maps are shared between the problems of one map.
    assert records[0].problem.grid is records[7].problem.grid


GR_HEADER = "map,optcost,#goals,start_x,start_y,goal0_x,goal0_y,goal1_x,goal1_y,goal2_x,goal2_y\n"


@pytest.fixture
def gr_dir(tmp_path):
    write(tmp_path, "tiny.map", HEADER.format(h=3, w=5) + ".....\n.T.T.\n.....\n")
    return tmp_path


def test_read_problems_small_file(gr_dir):
    p = write(gr_dir, "ok.GR", GR_HEADER + "tiny,4.0,2,0,0,4,2,2,0,0,2\n\n")
    (rec,) = read_problems(p, diagonal_cost=1.5)
    assert rec.problem.start == (0, 0) and rec.problem.goals == ((4, 2), (2, 0), (0, 2))
    assert rec.problem.diagonal_cost == 1.5 and rec.optcost == 4.0
    # map_dir resolves the map elsewhere.
    other = gr_dir / "sub"
    other.mkdir()
    q = write(other, "ok.GR", GR_HEADER + "tiny,4.0,2,0,0,4,2,2,0,0,2\n")
    assert read_problems(q, map_dir=gr_dir)[0].problem.grid.shape == (3, 5)


@pytest.mark.parametrize(
    "text, error, pattern",
    [
        ("map,cost,#goals\ntiny,4.0,2,0,0,4,2,2,0,0,2\n", MapFormatError, r"line 1: expected the header 'map,optcost,#goals"),
        ("", MapFormatError, r"line 1: expected the header"),
        (GR_HEADER + "tiny,4.0,2,0,0,4,2,2,0\n", MapFormatError, r"line 2: #goals=2 needs 8 coordinates .* got 6"),
        (GR_HEADER + "tiny,4.0,1,0,0,4,2,2,0,0,2\n", MapFormatError, r"line 2: #goals=1 needs 6 coordinates .* got 8"),
        (GR_HEADER + "tiny,4.0,2,0,0,4,two,2,0,0,2\n", MapFormatError, r"line 2: non-numeric or missing fields"),
        (GR_HEADER + "tiny,cheap,2,0,0,4,2,2,0,0,2\n", MapFormatError, r"line 2: non-numeric or missing fields"),
        (GR_HEADER + "tiny,4.0,x,0,0,4,2,2,0,0,2\n", MapFormatError, r"line 2: non-numeric or missing fields"),
        (GR_HEADER + "tiny,4.0\n", MapFormatError, r"line 2: non-numeric or missing fields"),
        (GR_HEADER + "tiny,4.0,2,0,0,4,2.5,2,0,0,2\n", MapFormatError, r"line 2: non-numeric"),
        (GR_HEADER + "nomap,4.0,2,0,0,4,2,2,0,0,2\n", MapFormatError, r"nomap\.map: map file not found"),
        (GR_HEADER + "tiny,4.0,2,0,0,4,2,2,0,0,2\ntiny,4.0,2,1,1,4,2,2,0,0,2\n", InvalidProblemError, r"line 3: start \(1, 1\) is in a blocked cell"),
        (GR_HEADER + "tiny,4.0,2,0,0,9,2,2,0,0,2\n", InvalidProblemError, r"line 2: goal 0 \(9, 2\) is outside the 5 x 3 map"),
    ],
)
def test_read_problems_malformed(gr_dir, text, error, pattern):
    p = write(gr_dir, "bad.GR", text)
    with pytest.raises(error, match=pattern) as info:
        read_problems(p)
    assert type(info.value) is error


def test_read_problems_unreachable_goal_keeps_its_type(gr_dir):
    write(gr_dir, "walled.map", HEADER.format(h=3, w=5) + "..T..\n..T..\n..T..\n")
    p = write(gr_dir, "u.GR", GR_HEADER + "walled,4.0,2,0,0,1,2,4,0,0,2\n")
    with pytest.raises(UnreachableGoalError, match=r"line 2: goal 1 \(4, 0\) cannot be reached"):
        read_problems(p)


def test_read_problems_missing_file(tmp_path):
    with pytest.raises(MapFormatError, match="problem file not found"):
        read_problems(tmp_path / "none.GR")


# ---------------------------------------------------------------------------------------------
# Problem validation
# ---------------------------------------------------------------------------------------------
GRID = GridMap.from_string("....\n.T..\n....", name="small")


@pytest.mark.parametrize(
    "kwargs, error, pattern",
    [
        (dict(start=(9, 0)), InvalidProblemError, r"start \(9, 0\) is outside the 4 x 3 map 'small'; x must be in \[0, 3\]"),
        (dict(start=(0, -1)), InvalidProblemError, r"start \(0, -1\) is outside the 4 x 3 map"),
        (dict(start=(1, 1)), InvalidProblemError, r"start \(1, 1\) is in a blocked cell of map 'small'"),
        (dict(goals=[(3, 2), (0, 3)]), InvalidProblemError, r"goal 1 \(0, 3\) is outside the 4 x 3 map"),
        (dict(goals=[(1, 1), (0, 2)]), InvalidProblemError, r"goal 0 \(1, 1\) is in a blocked cell"),
        (dict(goals=[(3, 2), (0, 2), (3, 2)]), InvalidProblemError, r"goal \(3, 2\) is listed twice"),
        (dict(goals=[(3, 2), (0, 0)]), InvalidProblemError, r"the start \(0, 0\) equals goal 1"),
        (dict(goals=[(3, 2)]), InvalidProblemError, r"at least two candidate goals, got 1"),
        (dict(goals=[]), InvalidProblemError, r"at least two candidate goals, got 0"),
        (dict(goals=None), InvalidProblemError, r"goals must be a sequence of \(x, y\) cells"),
        (dict(goals=[(3, 2), (0.5, 2)]), InvalidProblemError, r"goal 1 must be an \(x, y\) pair of integers"),
        (dict(start=(0, 0, 0)), InvalidProblemError, r"start must be an \(x, y\) pair of integers"),
        (dict(true_goal=2), InvalidProblemError, r"true_goal must be an index in \[0, 1\], got 2"),
        (dict(true_goal=-1), InvalidProblemError, r"true_goal must be an index in \[0, 1\], got -1"),
        (dict(true_goal=1.0), InvalidProblemError, r"true_goal must be an index in \[0, 1\], got 1.0"),
        (dict(true_goal=True), InvalidProblemError, r"true_goal must be an index in \[0, 1\], got True"),
        (dict(diagonal_cost=0.0), InvalidProblemError, r"diagonal_cost must be a positive number"),
        (dict(diagonal_cost=float("nan")), InvalidProblemError, r"diagonal_cost must be a positive number"),
    ],
)
def test_problem_validation(kwargs, error, pattern):
    args = dict(grid=GRID, start=(0, 0), goals=[(3, 2), (0, 2)])
    args.update(kwargs)
    with pytest.raises(error, match=pattern):
        Problem(**args)


def test_problem_unreachable_goal():
    walled = GridMap.from_string("..T..\n..T..\n..T..", name="walled")
    with pytest.raises(UnreachableGoalError, match=r"goal 1 \(4, 2\) cannot be reached from the start \(0, 0\) on map 'walled'"):
        Problem(walled, (0, 0), [(1, 2), (4, 2)])
    # A diagonal gap does not connect (no corner cutting).
    gap = GridMap.from_string(".T.\nT..\n...", name="gap")
    with pytest.raises(UnreachableGoalError, match=r"goal 0 \(1, 1\) cannot be reached"):
        Problem(gap, (0, 0), [(1, 1), (2, 2)])
    # Water is not entered from land.
    pool = GridMap.from_string("..W\n..W", name="pool")
    with pytest.raises(UnreachableGoalError, match=r"goal 1 \(2, 0\) cannot be reached"):
        Problem(pool, (0, 0), [(1, 1), (2, 0)])
    assert issubclass(UnreachableGoalError, InvalidProblemError)
    # From water, land can be reached (water may be left); a diagonal between land cells across water
    # corners is legal (water is passable, so no corner is cut).
    assert Problem(GridMap.from_string("W..\nW.."), (0, 0), [(2, 1), (1, 0)]).n_goals == 2
    assert Problem(GridMap.from_string(".W.\nW.."), (0, 0), [(1, 1), (2, 0)]).n_goals == 2


@pytest.mark.parametrize("water", [0.0, 0.15])
@pytest.mark.parametrize("connectivity, corner_cutting", [(8, False), (8, True), (4, False)])
def test_reachable_mask_matches_a_networkx_search(water, connectivity, corner_cutting):
    import networkx as nx

    from dpp.problem import reachable_mask, region_labels

    from conftest import oracle_edges, random_terrain

    rng = np.random.default_rng(7)
    for _ in range(6):
        terrain = random_terrain(rng, 17, 23, 0.35, water)
        grid = GridMap(terrain)
        graph = nx.DiGraph()
        graph.add_nodes_from(range(terrain.size))
        graph.add_edges_from((a, b) for a, b, _ in oracle_edges(terrain, 1.5, connectivity, corner_cutting))
        free = np.flatnonzero(grid.passable.ravel())
        for s in rng.choice(free, size=5, replace=False):
            expected = np.zeros(terrain.size, dtype=bool)
            expected[list(nx.descendants(graph, int(s)) | {int(s)})] = True
            got = reachable_mask(grid, grid.cell(int(s)), connectivity, corner_cutting)
            np.testing.assert_array_equal(got.ravel(), expected)
        assert (region_labels(grid, connectivity, corner_cutting) is None) == bool((terrain == 2).any())


def test_valid_problem():
    p = Problem(GRID, (0, 0), [(3, 2), (0, 2), (3, 0)], true_goal=np.int64(2))
    assert p.true_goal == 2 and type(p.true_goal) is int
    assert p.real_goal == (3, 0) and p.fake_goals == ((3, 2), (0, 2)) and p.n_goals == 3
    assert p.with_true_goal(0).real_goal == (3, 2)
    with pytest.raises(InvalidProblemError, match="equals goal"):
        p.with_start((0, 2))


# ---------------------------------------------------------------------------------------------
# Trajectories
# ---------------------------------------------------------------------------------------------
def test_from_cells_rejects_non_adjacent_cells():
    with pytest.raises(InvalidTrajectoryError, match=re.escape("cells (1, 0) -> (3, 0) (step 1) are not 8-neighbours")):
        Trajectory.from_cells([(0, 0), (1, 0), (3, 0)])
    with pytest.raises(InvalidTrajectoryError, match=re.escape("cells (0, 0) -> (0, 0) (step 0) are not 8-neighbours")):
        Trajectory.from_cells([(0, 0), (0, 0)])
    with pytest.raises(InvalidTrajectoryError, match=r"non-empty \(n, 2\) array"):
        Trajectory.from_cells([])
    with pytest.raises(InvalidTrajectoryError, match=r"non-empty \(n, 2\) array"):
        Trajectory.from_cells([(0, 0, 0)])


def test_from_cells_actions_follow_the_reference_order():
    # NW N NE E SE S SW W around (1, 1).
    ring = [(1, 1), (0, 0), (0, 1), (1, 0), (2, 0), (2, 1), (2, 2), (1, 2), (0, 2), (0, 1)]
    t = Trajectory.from_cells(ring)
    np.testing.assert_array_equal(t.actions, [0, 5, 2, 3, 5, 5, 7, 7, 1])
    assert t.cost(1.5) == 1.5 * 2 + 7 and len(t) == 9


def test_validate_rejects_corner_cuts_blocked_cells_and_water_from_land():
    grid = GridMap.from_string("....\n.T..\n...W", name="g")
    with pytest.raises(InvalidTrajectoryError, match=r"map 'g': move 1 from \(1, 0\) to \(2, 1\) is illegal \(corner cut"):
        Trajectory.from_cells([(0, 0), (1, 0), (2, 1)]).validate(grid)
    with pytest.raises(InvalidTrajectoryError, match=r"cell \(1, 1\) \(index 2\) is blocked"):
        Trajectory.from_cells([(0, 0), (1, 0), (1, 1)]).validate(grid)
    with pytest.raises(InvalidTrajectoryError, match=r"cell \(-1, 0\) \(index 1\) is outside the 4 x 3 map"):
        Trajectory.from_cells([(0, 0), (-1, 0)]).validate(grid)
    with pytest.raises(InvalidTrajectoryError, match=r"move 0 from \(3, 1\) to \(3, 2\) is illegal .*water entered from land"):
        Trajectory.from_cells([(3, 1), (3, 2)]).validate(grid)
    # Corner cutting allowed: the same diagonal is legal; water may be left.
    assert Trajectory.from_cells([(0, 0), (1, 0), (2, 1)]).is_valid(grid, corner_cutting=True)
    assert Trajectory.from_cells([(3, 2), (2, 2)]).validate(grid).end == (2, 2)
    assert not Trajectory.from_cells([(0, 0), (1, 0), (2, 1)]).is_valid(grid)
    # A diagonal is illegal under 4-connectivity.
    with pytest.raises(InvalidTrajectoryError, match=r"move 0 from \(2, 0\) to \(3, 1\) is illegal"):
        Trajectory.from_cells([(2, 0), (3, 1)]).validate(grid, connectivity=4)


def test_trajectory_rejects_non_integer_cells():
    from dpp import InvalidTrajectoryError, Trajectory

    with pytest.raises(InvalidTrajectoryError, match="integer"):
        Trajectory.from_cells([(0.5, 0), (1, 0)])
