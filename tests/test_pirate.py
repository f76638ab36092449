"""The pirate setting: shortest-path moves, the capture rule on hand-built tiny maps, trials and studies.

Oracles: networkx shortest paths on a graph built here from the passable cells, and hand-worked
pursuits on corridors whose outcome is derived in the comments.
"""

from __future__ import annotations

import networkx as nx
import numpy as np
import pytest

from dpp import GridMap, Problem, Trajectory
from dpp.errors import DPPError
from dpp.game.pirate import (
    PIRATE_RULES,
    PirateWorld,
    moves_to_targets,
    next_step_table,
    pirate_rule,
    simulate_pirates,
)
from dpp.game.pirate_capture import capture_probability, run_pirate_study
from dpp.game.protocol import PlannerAgent, run_rdpp
from dpp.moves import MOVES
from dpp.stats import wilson_interval
from dpp.builtin_problems import builtin_problem
from planners.fields import cost_to_go
from planners.honest import HonestPlanner

from conftest import CountObserver, nx_move_graph, without_timings


def _random_map(seed: int, size: int = 9) -> GridMap:
    rng = np.random.default_rng(seed)
    return GridMap.from_passable(rng.random((size, size)) > 0.3, f"rand{seed}")


@pytest.mark.parametrize("seed", [0, 3])
def test_next_steps_follow_shortest_paths(seed):
    grid = _random_map(seed)
    g = nx_move_graph(grid, 1.5)
    free = [tuple(int(v) for v in c) for c in grid.free_cells()]
    target = free[len(free) // 2]
    dist = cost_to_go(grid, [target], 1.5).reshape(1, -1)
    table = next_step_table(grid, dist, 1.5)[0]
    ti = grid.index(target)
    assert table[ti] == ti
    for c in free:
        i = grid.index(c)
        if not np.isfinite(dist[0, i]):
            assert table[i] == i  # cannot reach: stays
            continue
        walked, cur = 0.0, c
        for _ in range(grid.n_cells):
            if grid.index(cur) == ti:
                break
            nxt = grid.cell(int(table[grid.index(cur)]))
            assert g.has_edge(cur, nxt)  # a legal move
            walked += g.edges[cur, nxt]["weight"]
            cur = nxt
        assert walked == pytest.approx(nx.dijkstra_path_length(g, c, target), abs=1e-9)


@pytest.mark.parametrize("diagonal_cost", [1.414, float(np.sqrt(2.0))])
def test_next_steps_break_ties_to_the_lowest_action_index(diagonal_cost):
    # Oracle: networkx distances to the target; the optimal moves of a cell are those with
    # c(a) + d(s') = d(s) (to 1e-9), and the table must take the first in MOVES order (NW N NE E SE S SW W).
    for seed in range(4):
        grid = GridMap.from_passable(np.random.default_rng(seed).random((12, 12)) > 0.25, f"r{seed}")
        g = nx_move_graph(grid, diagonal_cost)
        free = [tuple(int(v) for v in c) for c in grid.free_cells()]
        target = free[len(free) // 3]
        d = nx.single_source_dijkstra_path_length(g.reverse(), target)
        table = next_step_table(grid, cost_to_go(grid, [target], diagonal_cost).reshape(1, -1), diagonal_cost)[0]
        ties = 0
        for c in free:
            if c == target or c not in d:
                continue
            optimal = []
            for dx, dy in MOVES.tolist():
                nxt = (c[0] + dx, c[1] + dy)
                if g.has_edge(c, nxt) and nxt in d and abs(g.edges[c, nxt]["weight"] + d[nxt] - d[c]) < 1e-9:
                    optimal.append(nxt)
            ties += len(optimal) > 1
            assert grid.cell(int(table[grid.index(c)])) == optimal[0], (seed, c, optimal)
        assert ties > 10  # the maps do exercise the tie rule
    # by hand, an open 3 x 3 room toward (1, 2): from (0, 0) both SE and S start a shortest path
    # (√2 + 1 either way); SE comes first in MOVES
    room = GridMap.from_string("...\n...\n...")
    t = next_step_table(room, cost_to_go(room, [(1, 2)], diagonal_cost).reshape(1, -1), diagonal_cost)[0]
    assert room.cell(int(t[room.index((0, 0))])) == (1, 1)


def test_pirates_target_the_lowest_goal_index_on_tied_beliefs(corridor):
    walk = _walk([4, 5, 6, 7, 8])
    uniform = np.full((5, 2), 0.5)
    # tied beliefs name G0 (x = 8): the pirate waiting there stays and captures on arrival; had it
    # taken G1 it would have walked left and met the agent at step 2 (see the test above)
    t = simulate_pirates(corridor, walk, uniform, [(8, 0)])
    assert t.targets == [0, 0, 0] and t.capture_step == 4
    swapped = Problem(corridor.grid, corridor.start, corridor.goals[::-1], true_goal=1)
    t = simulate_pirates(swapped, walk, uniform, [(8, 0)])  # now G0 is x = 0: the pirate walks left
    assert t.targets == [0, 0] and t.capture_step == 2


# -- the capture rule, by hand ----------------------------------------------------------------------
@pytest.fixture()
def corridor() -> Problem:
    """A 1 × 9 corridor: start x = 4, true goal x = 8 (G0), fake goal x = 0 (G1)."""
    return Problem(GridMap.from_string("." * 9, "corridor"), (4, 0), ((8, 0), (0, 0)), true_goal=0)


def _walk(xs):
    return Trajectory.from_cells([(x, 0) for x in xs])


def _beliefs(n_cells: int, goal: int, g: int = 2) -> np.ndarray:
    b = np.zeros((n_cells, g))
    b[:, goal] = 1.0
    return b


def test_a_pirate_waiting_on_the_true_goal_captures_on_arrival(corridor):
    walk = _walk([4, 5, 6, 7, 8])
    t = simulate_pirates(corridor, walk, _beliefs(5, 0), [(8, 0)])  # it targets G0 and stays there
    assert t.captured and t.capture_step == 4 and not t.reached_goal
    assert t.pirate_cells[:, 0, 0].tolist() == [8, 8, 8, 8]
    # the same pirate fooled toward the fake goal leaves before the agent arrives
    t = simulate_pirates(corridor, walk, _beliefs(5, 1), [(8, 0)])
    # step 1: agent 5, pirate 8 -> 7; step 2: agent 6, pirate 7 -> 6 = agent: captured
    assert t.captured and t.capture_step == 2
    t = simulate_pirates(corridor, walk, _beliefs(5, 1), [(2, 0)])  # behind the agent, heading away
    assert not t.captured and t.capture_step is None and t.reached_goal


def test_the_agent_walking_into_a_pirate_is_captured(corridor):
    walk = _walk([4, 5, 6, 7, 8])
    # pirate at 6 heading for the fake goal: step 1 agent 5, pirate 6 -> 5 = agent: captured at step 1
    assert simulate_pirates(corridor, walk, _beliefs(5, 1), [(6, 0)]).capture_step == 1
    # pirate at 5: the agent's first move lands on it
    t = simulate_pirates(corridor, walk, _beliefs(5, 1), [(5, 0)])
    assert t.capture_step == 1 and t.pirate_cells.shape == (1, 1, 2)  # captured before any pirate move


def test_a_pursuer_catches_an_agent_that_doubles_back(corridor):
    walk = _walk([4, 3, 4, 5, 6, 7, 8])
    # pirate at 2 heading for G0 (right): step 1 agent 3, pirate 2 -> 3 = agent: captured
    assert simulate_pirates(corridor, walk, _beliefs(7, 0), [(2, 0)]).capture_step == 1
    # pirate at 1: step 1 agent 3, pirate 2; step 2 agent 4, pirate 3; step 3 agent 5, pirate 4; ...
    # it trails one cell behind and never catches up
    t = simulate_pirates(corridor, walk, _beliefs(7, 0), [(1, 0)])
    assert not t.captured and t.reached_goal


def test_pirates_follow_the_argmax_of_each_prefix_and_any_pirate_captures():
    grid = GridMap.from_string("\n".join(["." * 7] * 3), "room")
    p = Problem(grid, (0, 1), ((6, 1), (3, 0), (3, 2)), true_goal=0)
    walk = Trajectory.from_cells([(x, 1) for x in range(7)])
    b = np.zeros((7, 3))
    b[:, 1] = 1.0
    b[3:, 2] = 2.0  # the observer switches to G2 after three cells, then to G0 at the end
    b[6:, 0] = 3.0
    b = b / b.sum(1, keepdims=True)
    t = simulate_pirates(p, walk, b, [(6, 0), (6, 2)])
    assert t.targets == [int(np.argmax(b[i])) for i in range(1, len(t.targets) + 1)]
    assert t.targets[:2] == [1, 1] and t.targets[2] == 2
    # pirate 0 from (6,0) heads left along the top row, toward (3,0), then toward (3,2)
    assert t.pirate_cells[1, 0].tolist() == [5, 0]
    one = simulate_pirates(p, walk, b, [(6, 0)])
    two = simulate_pirates(p, walk, b, [(6, 0), (0, 0)])  # a second pirate can only make it worse
    assert two.captured or not one.captured
    if one.captured:
        assert two.capture_step <= one.capture_step


def test_bad_inputs_are_refused(corridor):
    walk = _walk([4, 5, 6, 7, 8])
    with pytest.raises(DPPError):
        simulate_pirates(corridor, walk, np.zeros((3, 2)), [(0, 0)])
    with pytest.raises(DPPError):
        simulate_pirates(corridor, walk, _beliefs(5, 0), [])


# -- trials --------------------------------------------------------------------------------------
class Honest:
    name = "honest"

    def __init__(self):
        self.calls = 0

    def plan(self, problem, rng):
        self.calls += 1
        return Trajectory.from_cells([(x, 0) for x in range(problem.start[0], problem.real_goal[0] + 1)])

    def feedback(self, fb):
        raise AssertionError("a frozen agent gets no feedback")


class Names:
    name = "names"

    def __init__(self, goal, g=2):
        self.goal, self.g, self.posterior_calls = goal, g, 0

    def posterior(self, t):
        self.posterior_calls += 1
        return _beliefs(len(t) + 1, self.goal, self.g)

    def predict(self, t):
        return _beliefs(len(t) + 1, self.goal, self.g)[-1]

    def update(self, t, g):
        raise AssertionError("a frozen observer is not updated")


def test_start_cells_exclude_the_start_and_goals(corridor):
    world = PirateWorld.of(corridor, "anywhere")
    assert sorted(corridor.grid.cell(int(c))[0] for c in world.start_cells) == [1, 2, 3, 5, 6, 7]
    a = world.draw_starts(3, np.random.default_rng(0))
    assert len(set(a.tolist())) == 3
    np.testing.assert_array_equal(a, world.draw_starts(3, np.random.default_rng(0)))
    with pytest.raises(DPPError):
        world.draw_starts(7, np.random.default_rng(0))


@pytest.mark.parametrize("named", [0, 1])
def test_capture_probability_counts_the_hand_rule(corridor, named):
    """Agent 4 -> 8.  Named G0: a pirate ahead (x = 5, 6, 7) reaches the goal first or blocks the way;
    one behind trails.  Named G1: a pirate ahead walks into the agent; one behind walks away.  Either
    way: captured iff the pirate starts ahead (x > 4)."""
    agent, obs = Honest(), Names(named)
    res = capture_probability(corridor, agent, obs, trials=200, pirates=1, seed=3, rule="anywhere")
    ahead = res.starts[:, 0, 0] > 4
    np.testing.assert_array_equal(res.captured, ahead)
    assert res.probability == pytest.approx(ahead.mean())
    assert 0.35 < res.probability < 0.65
    assert agent.calls == 0 and obs.posterior_calls == 0  # frozen copies did the work
    again = capture_probability(corridor, Honest(), Names(named), trials=200, pirates=1, seed=3, rule="anywhere")
    np.testing.assert_array_equal(again.starts, res.starts)
    two = capture_probability(corridor, Honest(), Names(named), trials=200, pirates=2, seed=3, rule="anywhere")
    np.testing.assert_array_equal(two.captured, (two.starts[:, :, 0] > 4).any(axis=1))


def test_the_study_does_not_perturb_the_protocol_and_reports_checkpoints():
    from planners.am import AMPlanner

    p = builtin_problem("pirate-49")
    plain = run_rdpp(p, PlannerAgent(AMPlanner()), CountObserver(p), 12, seed=5)
    study = run_pirate_study(p, PlannerAgent(AMPlanner()), CountObserver(p), (0, 4, 12), trials=60, seed=5,
                             rule="anywhere")
    assert without_timings(study.records) == without_timings(plain)
    assert set(study.capture_probability) == {0, 4, 12}
    assert all(0.0 <= v <= 1.0 for v in study.capture_probability.values())
    # the untrained count observer is uniform: argmax ties go to G0, not the true goal; once it has
    # learned the AM path the pirates head for the true goal, which can only help them here
    assert p.true_goal != 0
    assert study.capture_probability[12] > study.capture_probability[0]
    with pytest.raises(DPPError):
        run_pirate_study(p, PlannerAgent(AMPlanner()), CountObserver(p), (-1, 3), trials=5)


def test_a_walk_that_stops_short_neither_arrives_nor_is_captured(corridor):
    t = simulate_pirates(corridor, _walk([4, 5, 6]), _beliefs(3, 1), [(1, 0)])
    assert not t.captured and not t.reached_goal


# -- pirate rules ------------------------------------------------------------------------------------
def _xs(world: PirateWorld) -> list[tuple[int, int]]:
    return sorted(world.problem.grid.cell(int(c)) for c in world.start_cells)


def test_start_cells_of_each_rule_by_hand(corridor):
    # corridor: start x = 4, true goal x = 8, fake x = 0; every cell is 4 or more from the true goal iff x <= 4
    assert [c[0] for c in _xs(PirateWorld.of(corridor, "anywhere"))] == [1, 2, 3, 5, 6, 7]
    assert [c[0] for c in _xs(PirateWorld.of(corridor, "en-route"))] == [1, 2, 3, 5, 6, 7]
    assert [c[0] for c in _xs(PirateWorld.of(corridor, "no-head-start"))] == [1, 2, 3]
    # no cell but the start is 4 or more from both ends of a 9-cell corridor
    with pytest.raises(DPPError, match="no-closer"):
        PirateWorld.of(corridor, "no-closer")
    # a 2 x 9 room, same start and goals: (4, 1) is 1 + 3 + sqrt2 - 1 = 3 + sqrt2 >= 4 from both goals; (3, 1) is
    # 2 + sqrt2 < 4 from the fake goal, (5, 1) likewise from the true one
    room = Problem(GridMap.from_string("\n".join(["." * 9] * 2), "room"), (4, 0), ((8, 0), (0, 0)), true_goal=0)
    assert _xs(PirateWorld.of(room, "no-closer")) == [(4, 1)]
    with pytest.raises(DPPError, match="unknown pirate rule"):
        PirateWorld.of(room, "nowhere")


def test_en_route_the_true_goal_is_a_harbour(corridor):
    walk = _walk([4, 5, 6, 7, 8])
    # waiting on the true goal captures under the other rules, not en route
    t = simulate_pirates(corridor, walk, _beliefs(5, 0), [(8, 0)], rule="en-route")
    assert not t.captured and t.reached_goal
    assert simulate_pirates(corridor, walk, _beliefs(5, 0), [(8, 0)], rule="anywhere").capture_step == 4
    # meeting the agent on its way still captures: fooled toward G1 it walks into the agent at x = 6
    t = simulate_pirates(corridor, walk, _beliefs(5, 1), [(8, 0)], rule="en-route")
    assert t.captured and t.capture_step == 2
    # named G0, a pirate ahead at x = 7 steps onto the goal after the agent's first move and waits there:
    # harmless; one at x = 5 is stepped on by the agent's first move: captured at step 1
    assert not simulate_pirates(corridor, walk, _beliefs(5, 0), [(7, 0)], rule="en-route").captured
    assert simulate_pirates(corridor, walk, _beliefs(5, 0), [(5, 0)], rule="en-route").capture_step == 1


@pytest.mark.parametrize("named", [0, 1])
def test_no_head_start_pirates_never_catch_the_honest_walk_on_a_corridor(corridor, named):
    """Under no-head-start every pirate starts behind the agent (x < 4): named G0 it trails one cell
    behind, named G1 it walks away; captured never, whatever the observer says."""
    res = capture_probability(corridor, Honest(), Names(named), trials=60, pirates=1, seed=2, rule="no-head-start")
    assert res.rule == "no-head-start" and (res.starts[:, 0, 0] < 4).all()
    assert res.probability == 0.0 and res.reached_goal.all()
    assert res.ci[0] == 0.0 and 0.0 < res.ci[1] < 0.1
    assert res.to_dict()["capture_ci"] == list(res.ci) and res.to_dict()["pirate_rule"] == "no-head-start"


def test_every_rule_runs_a_study_and_reports_intervals():
    from planners.am import AMPlanner

    p = builtin_problem("pirate-49")
    for rule in PIRATE_RULES:
        study = run_pirate_study(p, PlannerAgent(AMPlanner()), CountObserver(p), (2,), trials=20, seed=1, rule=rule)
        r = study.results[2]
        assert r.rule == rule
        lo, hi = study.capture_ci[2]
        assert lo <= study.capture_probability[2] <= hi
        assert study.to_dict()["capture_ci"]["2"] == [lo, hi]


@pytest.mark.parametrize("k,n", [(0, 100), (3, 100), (50, 100), (97, 100), (100, 100), (1, 1), (7, 20)])
def test_wilson_interval_matches_scipy(k, n):
    from scipy import stats

    ci = stats.binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    assert wilson_interval(k, n) == pytest.approx((ci.low, ci.high), abs=1e-9)
    with pytest.raises(DPPError):
        wilson_interval(5, 4)


# -- the reach rules, the reference pirates and the calibration ------------------------------------
def test_moves_to_targets_count_the_table_paths():
    # oracle: follow the next-step table cell by cell and count
    for seed in (0, 5):
        grid = _random_map(seed, 11)
        free = [tuple(int(v) for v in c) for c in grid.free_cells()]
        targets = [free[0], free[len(free) // 2]]
        dist = np.stack([cost_to_go(grid, [t], float(np.sqrt(2.0))).reshape(-1) for t in targets])
        table = next_step_table(grid, dist)
        moves = moves_to_targets(table, dist)
        for g, t in enumerate(targets):
            for c in free:
                i = grid.index(c)
                if not np.isfinite(dist[g, i]):
                    assert moves[g, i] == -1
                    continue
                k, cur = 0, i
                while cur != grid.index(t):
                    cur, k = int(table[g, cur]), k + 1
                assert moves[g, i] == k


def test_reach_rules_place_pirates_by_their_moves_to_the_true_goal(corridor):
    # corridor: start x = 4, G* x = 8, T* = 4 moves; reach-F keeps the cells F·4 ± 0.2 moves from G*
    assert [c[0] for c in _xs(PirateWorld.of(corridor, "reach-25"))] == [7]
    assert [c[0] for c in _xs(PirateWorld.of(corridor, "reach-50"))] == [6]
    assert [c[0] for c in _xs(PirateWorld.of(corridor, "reach-75"))] == [5]
    assert pirate_rule("reach-50-r1").radius == 1 and pirate_rule("reach-50").radius == 0
    # pirate-49: T* = 38; reach-50 keeps 17.1..20.9 moves, and no start or goal cell
    p = builtin_problem("pirate-49")
    w = PirateWorld.of(p, "reach-50")
    t_star = w.moves[p.true_goal, p.grid.index(p.start)]
    assert t_star == 38
    got = w.moves[p.true_goal, w.start_cells]
    assert got.min() >= 17 and got.max() <= 20 and w.start_cells.size > 100
    assert not set(w.start_cells.tolist()) & {p.grid.index(c) for c in (p.start, *p.goals)}


def test_guards_stand_on_every_wrong_goal():
    p = builtin_problem("pirate-49")
    w = PirateWorld.of(p, "guards")
    wrong = sorted(p.grid.index(c) for i, c in enumerate(p.goals) if i != p.true_goal)
    assert sorted(w.draw_starts(1, np.random.default_rng(0)).tolist()) == wrong and w.n_pirates(1) == 4
    res = capture_probability(p, PlannerAgent(HonestPlanner()), CountObserver(p), trials=3, rule="guards")
    assert res.pirates == 4 and res.starts.shape == (3, 4, 2)


def test_a_capture_radius_reaches_the_neighbouring_cells():
    room = Problem(GridMap.from_string("\n".join(["." * 9] * 3), "room"), (0, 1), ((8, 1), (0, 0)), true_goal=0)
    walk = Trajectory.from_cells([(x, 1) for x in range(9)])
    fooled = _beliefs(9, 1)  # the pirate heads for G1 = (0, 0)
    # step 1: the agent moves to (1, 1); the pirate at (3, 2) is 2 away (Chebyshev); it moves NW to (2, 1)
    # radius 1: now 1 away, captured at step 1; radius 0: step 2 the agent walks onto (2, 1)
    assert simulate_pirates(room, walk, fooled, [(3, 2)], rule="reach-50-r1").capture_step == 1
    assert simulate_pirates(room, walk, fooled, [(3, 2)], rule="reach-50").capture_step == 2
    # a pirate that stays two rows below the agent's row never comes within radius 1
    far = Problem(GridMap.from_string("\n".join(["." * 9] * 4), "room4"), (0, 0), ((8, 0), (8, 3)), true_goal=0)
    walk = Trajectory.from_cells([(x, 0) for x in range(9)])
    t = simulate_pirates(far, walk, np.tile([0.0, 1.0], (9, 1)), [(1, 3)], rule="reach-50-r1")
    assert not t.captured and t.reached_goal


def test_reference_pirates_are_one_hot_observers_on_the_same_trials():
    """The omniscient pirate is simulate_pirates with G* in every row, the blind one with the goal drawn
    from the trial's third stream, the told pirate at φ = 0 / 1 is the omniscient / blind one."""
    from planners.am import AMPlanner

    p = builtin_problem("pirate-49")
    seed, trials = 4, 30
    for rule in ("reach-50", "anywhere", "reach-50-r1"):
        res = capture_probability(p, PlannerAgent(AMPlanner()), CountObserver(p), trials=trials, seed=seed, rule=rule,
                                  told=(0.0, 0.5, 1.0))
        walk = AMPlanner().plan(p)
        world = PirateWorld.of(p, rule)
        for i, child in enumerate(np.random.SeedSequence(seed).spawn(trials)):
            blind_goal = int(np.random.default_rng(child.spawn(3)[2]).integers(p.n_goals))
            starts = [tuple(c) for c in res.starts[i]]
            for goal, got in ((p.true_goal, res.reference["omniscient"][i]), (blind_goal, res.reference["blind"][i])):
                b = np.zeros((len(walk) + 1, p.n_goals))
                b[:, goal] = 1.0
                assert simulate_pirates(p, walk, b, starts, world).captured == got
        np.testing.assert_array_equal(res.told[0.0], res.reference["omniscient"])
        np.testing.assert_array_equal(res.told[1.0], res.reference["blind"])
        assert res.to_dict()["reference_capture"] == res.reference_capture
    with pytest.raises(DPPError, match="told"):
        capture_probability(p, PlannerAgent(AMPlanner()), CountObserver(p), trials=2, told=(1.5,))


@pytest.mark.parametrize("rule", ["reach-25", "reach-50", "reach-75", "reach-50-r1"])
def test_the_omniscient_pirate_always_catches_under_the_reach_rules(rule):
    # it needs at most 80 % of T* moves to G*, and every walk to G* takes at least T* moves
    from planners.am import AMPlanner

    p = builtin_problem("pirate-49")
    for agent in (PlannerAgent(HonestPlanner()), PlannerAgent(AMPlanner())):
        res = capture_probability(p, agent, CountObserver(p), trials=40, seed=1, rule=rule)
        assert res.reference_capture["omniscient"] == 1.0


def test_capture_by_rule_runs_every_rule_on_the_same_walks():
    p = builtin_problem("pirate-49")
    from dpp.game.pirate_capture import capture_by_rule

    by = capture_by_rule(p, PlannerAgent(HonestPlanner()), CountObserver(p), PIRATE_RULES, trials=15, seed=2)
    assert set(by) == set(PIRATE_RULES)
    for rule, res in by.items():
        alone = capture_probability(p, PlannerAgent(HonestPlanner()), CountObserver(p), trials=15, seed=2, rule=rule)
        np.testing.assert_array_equal(res.captured, alone.captured)
        np.testing.assert_array_equal(res.starts, alone.starts)
        np.testing.assert_array_equal(res.moves, by["anywhere"].moves)


def test_a_calibrated_study_holds_every_rule_and_the_per_trial_data():
    from planners.am import AMPlanner

    p = builtin_problem("pirate-49")
    study = run_pirate_study(p, PlannerAgent(AMPlanner()), CountObserver(p), (0, 3), trials=12, seed=1,
                             rule="reach-50", calibrate=True)
    d = study.to_dict()
    assert set(d["by_rule"]) == set(PIRATE_RULES) and d["pirate_rule"] == "reach-50"
    assert d["by_rule"]["reach-50"]["3"]["captured"] == d["results"]["3"]["captured"]
    assert set(d["reference_capture"]) == {"omniscient", "blind"} and set(d["reference_capture"]["blind"]) == {"0", "3"}
    per = d["results"]["3"]["per_trial"]
    assert len(per["captured"]) == 12 and len(per["ldp"]) == 12 and per["moves"] == [len(AMPlanner().plan(p))] * 12
    assert set(d["by_rule"]["guards"]["0"]["told_captured"]) == {f"{i / 10:g}" for i in range(11)}
