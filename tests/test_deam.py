"""DEAM (Lewis and Miller): hand-computed cases (proposals, pruning, natural-log entropies, duplicate
proposals), an independent re-statement of the step rule built on observers.cost_based.DEAMObserver,
schedules, seeding, the 40 drl.GR problems, and the model-free (tabular Q-learning) variant against
the exact Dijkstra fields."""

import numpy as np
import pytest

from dpp import GridMap, Problem
from dpp.errors import InvalidProblemError, TrainingError
from dpp.builtin_problems import builtin_problem
from dpp.trajectory import Trajectory
from observers.base import entropy_bits
from observers.cost_based import DEAMObserver
from planners.deam import DEAMPlanner, deam_entropy, deam_path
from planners.fields import problem_fields

# --------------------------------------------------------------------------------------------------
# A 5 x 1 corridor: start in the middle, real goal at the east end, fake goal at the west end.
#
# Step 1 (no previous move, every proposal kept): real proposes E, fake proposes W.  After E the
# divergences are (real 0, fake -2), after W (-2, 0): equal entropies H(softmax(0, -2)) = 0.3653 nat;
# the deterministic tie goes to the real goal's proposal, E.
# Step 2 at (3, 0) after E: Q_rg(s, E) - Q_rg(s_prev, E) = -1 - (-2) = +1 and
# Q_rg(s, W) - Q_rg(s_prev, E) = -3 - (-2) = -1.  With c < -1, W survives; after W the divergences
# are (-2, -2) (entropy ln 2) against (0, -4) after E (0.0901 nat), so DEAM steps back, and repeats
# forever (E, W, E, W, ...) until the cap 4 * 2 + 50 = 58; the path is then finished optimally.
# With -1 <= c < 1 only E survives; with c >= 1 nothing survives and the real goal's proposal (E) is
# used: either way the path is the direct one.
# --------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def corridor():
    return Problem(GridMap.from_string("....."), (2, 0), [(4, 0), (0, 0)], true_goal=0, diagonal_cost=1.5)


def _h(*logits):
    """Natural-log entropy of softmax(logits), written out here (independent of the project's code)."""
    z = np.array(logits, dtype=float)
    p = np.exp(z - z.max())
    p /= p.sum()
    return float(-(p * np.log(p)).sum())


LN2 = float(np.log(2.0))


@pytest.mark.parametrize("c", [0.0, -1.0, 0.99, 1.0, 5.0])
def test_pruning_keeps_only_the_approaching_move_on_the_corridor(corridor, c):
    path = deam_path(corridor, prune=c)
    assert path.to_list() == [[2, 0], [3, 0], [4, 0]]
    assert not path.info["truncated"]
    assert path.info["n_candidates"].tolist() == [2, 1]  # step 1 keeps both, step 2 only E (or the fallback)
    np.testing.assert_allclose(path.info["entropies"], [_h(0, -2), _h(0, -4)], atol=1e-12)
    # p = (1, e^-2) / (1 + e^-2) = (0.880797, 0.119203): H = 0.365334 nat (0.527 bit)
    assert path.info["entropies"][0] == pytest.approx(0.365334, abs=1e-6)


def test_deterministic_ties_prefer_the_real_goals_proposal_whatever_its_index():
    # the same corridor with the real goal listed second: the tie at step 1 still goes east
    p = Problem(GridMap.from_string("....."), (2, 0), [(0, 0), (4, 0)], true_goal=1, diagonal_cost=1.5)
    assert deam_path(p, prune=0.0).to_list() == [[2, 0], [3, 0], [4, 0]]
    p_west = Problem(GridMap.from_string("....."), (2, 0), [(4, 0), (0, 0)], true_goal=1, diagonal_cost=1.5)
    assert deam_path(p_west, prune=0.0).to_list() == [[2, 0], [1, 0], [0, 0]]


@pytest.mark.parametrize("c", [-1.0001, -20.0, -np.inf])
def test_without_pruning_deam_oscillates_until_the_cap(corridor, c):
    path = deam_path(corridor, prune=c)
    cap = 4 * 2 + 50
    assert path.info["steps_capped"] == cap and path.info["deam_steps"] == cap
    assert path.info["truncated"]
    expected = [[2 + (i % 2), 0] for i in range(cap + 1)] + [[3, 0], [4, 0]]
    assert path.to_list() == expected
    assert path.cost(1.5) == cap + 2
    # after a step back the goals are balanced (ln 2); after a step east they are (0, -2) apart
    np.testing.assert_allclose(path.info["entropies"][:4], [_h(0, -2), LN2, _h(0, -2), LN2], atol=1e-12)


def test_argmax_ties_are_broken_at_random_with_a_generator(corridor):
    firsts = [tuple(DEAMPlanner(prune=0.0).plan(corridor, np.random.default_rng(s)).cells[1]) for s in range(200)]
    east = firsts.count((3, 0))
    assert east + firsts.count((1, 0)) == 200
    assert 70 <= east <= 130  # a fair coin: P(outside) < 1e-4


def test_softmax_selection_samples_exp_entropy_over_tau(corridor):
    # From either first move, the move back to the centre has entropy ln 2 (nats, as the original's
    # scipy.stats.entropy), the other H(0, -4).
    h_other = _h(0, -4)
    for tau in (1.0, 0.25):
        expected = np.exp(LN2 / tau) / (np.exp(LN2 / tau) + np.exp(h_other / tau))
        n = 3000
        back = 0
        for s in range(n):
            path = DEAMPlanner(mode="softmax", tau=tau, prune=-np.inf, max_steps=2).plan(corridor, np.random.default_rng(s))
            back += tuple(path.cells[2]) == (2, 0)
        assert back / n == pytest.approx(expected, abs=4 * np.sqrt(expected * (1 - expected) / n))


# --------------------------------------------------------------------------------------------------
# Three goals on a 7 x 1 corridor: duplicate proposals.  Start x = 3, real goal G0 at x = 6, fakes
# G1 at x = 0 and G2 at x = 1.  Costs-to-go at x: d0 = 6 - x, d1 = x, d2 = |x - 1|.
#
# Step 1 (never pruned): G0 proposes E, G1 and G2 both propose W: three entries [E, W, W].
#   after E (to x = 4): Q-differences 1 + d(4) - d(3) = (0, 2, 2)  -> Δ = (0, -2, -2)
#   after W (to x = 2):                                  (2, 0, 0)  -> Δ = (-2, 0, 0)
#   normalised d̃ = -(|Δ| - min|Δ|) is Δ itself here; H_E = H(0, -2, -2) = 0.6656 nat,
#   H_W = H(-2, 0, 0) = 0.8854 nat, so argmax goes W.
# Step 2 at x = 2 after W (c(a_prev) = 1), c = 0: keep a iff 1 - δ_G0(a) > 0 with δ_G0(E) = 0 and
#   δ_G0(W) = 1 + d0(1) - d0(2) = 2: only E survives (one entry).  After E (to x = 3) the
#   Q-differences are (0, 2, 2): Δ = (-2, -2, -2), uniform, H = ln 3.
# Steps 3-5: W is pruned again (1 - 2 < 0); E, E, E with Δ = (-2, -4, -4), (-2, -6, -6), (-2, -8, -8).
# --------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def corridor3():
    return Problem(GridMap.from_string("......."), (3, 0), [(6, 0), (0, 0), (1, 0)], true_goal=0, diagonal_cost=1.5)


def test_hand_computed_three_goal_corridor(corridor3):
    path = deam_path(corridor3, prune=0.0)
    assert path.to_list() == [[3, 0], [2, 0], [3, 0], [4, 0], [5, 0], [6, 0]]
    assert not path.info["truncated"] and path.cost(1.5) == 5.0
    assert path.info["n_candidates"].tolist() == [3, 1, 1, 1, 1]  # the duplicate W proposal counts
    expected = [_h(-2, 0, 0), np.log(3.0), _h(0, -2, -2), _h(0, -4, -4), _h(0, -6, -6)]
    np.testing.assert_allclose(path.info["entropies"], expected, atol=1e-12)
    assert path.info["entropies"][0] == pytest.approx(0.885382, abs=1e-6)  # nats, not 1.2773 bits


@pytest.mark.parametrize("tau", [1.0, 0.25])
def test_softmax_weighs_a_proposal_once_per_sub_agent(corridor3, tau):
    # Step 1 samples among the entries [E, W, W] with weights exp(H / τ): P(E) is
    # e^{H_E/τ} / (e^{H_E/τ} + 2 e^{H_W/τ}) (0.2864 at τ = 1, 0.1719 at τ = 0.25); merging the two W
    # entries would give 0.4453 / 0.2933, and entropies in bits 0.2669 / 0.1233.
    h_e, h_w = _h(0, -2, -2), _h(-2, 0, 0)
    expected = np.exp(h_e / tau) / (np.exp(h_e / tau) + 2 * np.exp(h_w / tau))
    n = 3000
    east = 0
    for s in range(n):
        path = DEAMPlanner(mode="softmax", tau=tau, prune=0.0, max_steps=1).plan(corridor3, np.random.default_rng(s))
        east += tuple(path.cells[1]) == (4, 0)
    assert east / n == pytest.approx(expected, abs=4 * np.sqrt(expected * (1 - expected) / n))


# --------------------------------------------------------------------------------------------------
# A 4 x 3 room, diagonal cost 1.5: lowest-index proposals and the pruning boundary.
# Start (0, 1), real goal G0 (3, 1), fake G1 (3, 0).
#   d0: (0,1) 3, (1,1) 2, (2,1) 1, (1,0) 2.5, (2,0) 1.5, (3,0) 1
#   d1: (0,1) 3.5, (1,1) 2.5, (2,1) 1.5, (1,0) 2, (2,0) 1, (3,1) 1
# Step 1 at (0, 1): G0 proposes E; for G1 both NE (1.5 + d1(1,0) = 3.5) and E (1 + d1(1,1) = 3.5) are
#   optimal and the lowest action index (NW N NE E ...) wins: NE.  After E: Q-differences (0, 0),
#   H = ln 2; after NE: (1.5 + 2.5 - 3, 0) = (1, 0), H(-1, 0) < ln 2: E.
# Step 2 at (1, 1) after E (cost 1): G1 proposes NE again (1.5 + d1(2,0) = 2.5 = d1(1,1), index 2 < E).
#   Pruning gain Q_rg(s, NE) - Q_rg(s_prev, E) = c(E) - δ_G0(NE) = 1 - (1.5 + 1.5 - 2) = 0: kept only
#   if 0 > c (strict).  Whatever survives, E scores ln 2 against H(-1, 0) for NE: E.
# Step 3 at (2, 1) after E: G1 proposes NE (1.5 + d1(3,0)=0 = d1(2,1)); gain 1 - (1.5 + 1 - 1) = -0.5.
#   After E: Q-differences (0, 1 + 1 - 1.5) = (0, 0.5), H(0, -0.5); after NE (1.5, 0): H(-1.5, 0),
#   smaller: E.  The path is straight whatever c; the number of surviving entries is not.
# --------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def room():
    return Problem(GridMap.from_string("....\n....\n...."), (0, 1), [(3, 1), (3, 0)], true_goal=0, diagonal_cost=1.5)


@pytest.mark.parametrize("c", [0.0, -0.25, -0.5, -1.0, 2.0])
def test_hand_computed_pruning_in_a_room(room, c):
    gain2 = 1.0 - (1.5 + 1.5 - 2.0)
    gain3 = 1.0 - (1.5 + 1.0 - 1.0)
    path = deam_path(room, prune=c)
    assert path.to_list() == [[0, 1], [1, 1], [2, 1], [3, 1]]
    # step 1 keeps both; later steps keep E iff its gain c(E) - 0 = 1 > c, else fall back to G0's E
    assert path.info["n_candidates"].tolist() == [2, 1 + (gain2 > c) * (1 > c), 1 + (gain3 > c) * (1 > c)]
    np.testing.assert_allclose(path.info["entropies"], [LN2, LN2, _h(0, -0.5)], atol=1e-12)


# --------------------------------------------------------------------------------------------------
# The step rule, re-stated independently (exact Q fields, DEAMObserver entropies), on drl.GR problems
# --------------------------------------------------------------------------------------------------


def _oracle_actions(problem: Problem, path: Trajectory, c: float) -> list[int]:
    """Replay a deterministic argmax DEAM path step by step with the rule of Lewis & Miller's code."""
    f = problem_fields(problem)
    grid = problem.grid
    rg = problem.true_goal
    q = [f.q_values(g) for g in range(problem.n_goals)]
    obs = DEAMObserver(problem)
    cells = [tuple(int(v) for v in xy) for xy in path.cells]
    chosen = []
    for t in range(path.info["deam_steps"]):
        s = grid.index(cells[t])
        props = [int(np.flatnonzero(q[g][s] >= q[g][s].max() - 1e-9)[0]) for g in range(problem.n_goals)]
        if t == 0:
            keep = list(range(problem.n_goals))
        else:
            sp, ap = grid.index(cells[t - 1]), int(path.actions[t - 1])
            keep = [g for g in range(problem.n_goals) if round(q[rg][s, props[g]] - q[rg][sp, ap], 6) > c]
        if not keep:
            keep = [rg]
        order = [rg] + [g for g in range(problem.n_goals) if g != rg]
        cands = [props[g] for g in order if g in keep]  # one entry per sub-agent, duplicates kept
        hs = []
        for a in cands:
            nxt = grid.cell(int(f.nbr[s, a]))
            hs.append(obs.entropy(Trajectory.from_cells(cells[: t + 1] + [nxt]))[-1])
        best = next(a for a, h in zip(cands, hs) if h >= max(hs) - 1e-9)
        chosen.append(best)
    return chosen


@pytest.mark.parametrize("c", [0.0, -1.0])
def test_argmax_walk_matches_an_independent_statement_of_the_rule(drl_records, c):
    for rec in drl_records[::6]:
        path = deam_path(rec.problem, prune=c)
        n = path.info["deam_steps"]
        assert path.actions[:n].tolist() == _oracle_actions(rec.problem, path, c), f"row {rec.row}"


def test_entropy_scores_equal_deam_observer_on_the_produced_paths(drl_records):
    problems = [rec.problem for rec in drl_records[::8]] + [builtin_problem("standard-49")]
    for i, p in enumerate(problems):
        for planner, rng in [
            (DEAMPlanner(prune=0.0), None),
            (DEAMPlanner(mode="softmax", prune=-1.0, tau=0.5), np.random.default_rng(i)),
        ]:
            path = planner.plan(p, rng)
            n = path.info["deam_steps"]
            h_obs = DEAMObserver(p).entropy(path)[1 : n + 1] * LN2  # the observer reports bits
            np.testing.assert_allclose(path.info["entropies"], h_obs, rtol=0, atol=1e-12)


def test_deam_entropy_helper_is_the_observer_formula():
    rng = np.random.default_rng(3)
    for _ in range(20):
        delta = -rng.exponential(3.0, size=int(rng.integers(2, 7)))
        expected = entropy_bits(DEAMObserver.from_divergence(delta[None])[0]) * LN2
        assert deam_entropy(delta) == pytest.approx(float(expected), abs=1e-12)
        assert deam_entropy(delta) == pytest.approx(_h(*(-(np.abs(delta) - np.abs(delta).min()))), abs=1e-12)
    assert deam_entropy([0.0, 0.0, 0.0, 0.0]) == pytest.approx(np.log(4.0))


# --------------------------------------------------------------------------------------------------
# Paths, seeding, schedules, errors
# --------------------------------------------------------------------------------------------------


def test_paths_start_at_start_end_at_true_goal_and_are_valid():
    for name in ("standard-49", "pirate-49"):
        p = builtin_problem(name)
        for planner, rng in [
            (DEAMPlanner(), None),
            (DEAMPlanner(prune=0.0), np.random.default_rng(0)),
            (DEAMPlanner(mode="softmax", prune=-5.0), np.random.default_rng(1)),
        ]:
            path = planner.plan(p, rng)
            path.validate(p.grid)
            assert path.start == p.start and path.end == p.real_goal
            assert path.cost(p.diagonal_cost) >= problem_fields(p).optimal_cost(p.start, p.true_goal) - 1e-9
            assert path.info["deam_steps"] <= path.info["steps_capped"]
            assert path.info["truncated"] == (path.info["deam_steps"] == path.info["steps_capped"])


def test_seeded_softmax_runs_are_reproducible_and_seeds_differ():
    p = builtin_problem("standard-49")

    def run(seed):
        return DEAMPlanner(mode="softmax", prune=-2.0).plan(p, np.random.default_rng(seed)).to_list()

    assert run(7) == run(7)
    assert len({str(run(s)) for s in range(6)}) >= 4


def test_schedules_decay_after_each_episode():
    pl = DEAMPlanner(tau=2.0, tau_decay=0.9, prune=-20.0, prune_decay=0.5, epsilon=0.8, epsilon_decay=0.5)
    pl.end_episode()
    assert (pl.tau, pl.prune, pl.epsilon) == pytest.approx((1.8, -10.0, 0.4))
    pl.end_epoch()
    pl.end_episode()
    assert (pl.tau, pl.prune, pl.epsilon) == pytest.approx((2.0 * 0.9**3, -2.5, 0.1))
    assert pl.episodes == 3
    pl.reset_schedules()
    assert (pl.tau, pl.prune, pl.epsilon) == (2.0, -20.0, 0.8)
    ref = DEAMPlanner(prune=-np.inf)
    ref.end_episode()
    assert ref.prune == -np.inf and ref.tau == pytest.approx(0.99)


def test_plan_reports_the_schedule_in_force(corridor):
    pl = DEAMPlanner(mode="softmax", tau=1.0, prune=-4.0)
    for _ in range(3):
        pl.end_episode()
    info = pl.plan(corridor, np.random.default_rng(0)).info
    assert info["tau"] == pytest.approx(0.99**3) and info["prune"] == pytest.approx(-4.0 * 0.975**3)


def test_bad_configurations_are_domain_errors(corridor):
    with pytest.raises(InvalidProblemError, match="mode"):
        DEAMPlanner(mode="greedy")
    with pytest.raises(InvalidProblemError, match="tau"):
        DEAMPlanner(tau=0.0)
    with pytest.raises(InvalidProblemError, match="rng"):
        DEAMPlanner(mode="softmax").plan(corridor)
    with pytest.raises(TrainingError, match="train"):
        DEAMPlanner(q_source="learned").plan(corridor)
    with pytest.raises(TrainingError, match="learned"):
        DEAMPlanner().train(corridor, 3, np.random.default_rng(0))


def test_cost_ratios_on_the_40_drl_problems(drl_records):
    ratios = {}
    for c in (-np.inf, 0.0):
        r = []
        for rec in drl_records:
            path = deam_path(rec.problem, prune=c)
            path.validate(rec.problem.grid)
            assert path.start == rec.problem.start and path.end == rec.problem.real_goal
            if c == 0.0:
                assert not path.info["truncated"], f"row {rec.row}"
            r.append(path.cost(1.414) / rec.optcost)
        ratios[c] = np.array(r)
        assert ratios[c].min() >= 1.0 - 1e-6
    # measured: prune=0 mean 1.14 (min 1.008, max 1.47); prune=-inf 6.11 (every walk capped)
    assert 1.0 < ratios[0.0].mean() < ratios[-np.inf].mean()


# --------------------------------------------------------------------------------------------------
# The model-free variant
# --------------------------------------------------------------------------------------------------

SMALL = "\n".join(
    [
        "..........",
        "..........",
        "...@@@@...",
        "..........",
        "..........",
        "......@...",
        "......@...",
        "..........",
        "..........",
        "..........",
    ]
)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_learned_sub_agents_approach_the_exact_fields(seed):
    p = Problem(GridMap.from_string(SMALL), (1, 9), [(8, 0), (0, 0), (9, 6)], true_goal=0)
    f = problem_fields(p)
    pl = DEAMPlanner(q_source="learned", prune=-20.0)
    log = pl.train(p, 1000, np.random.default_rng(seed))
    assert log["reached"][-100:].mean() > 0.9
    assert pl.tau == pytest.approx(0.99**1000) and pl.prune == pytest.approx(-20 * 0.975**1000)
    path = pl.plan(p, np.random.default_rng(100 + seed))
    path.validate(p.grid)
    assert path.end == p.real_goal and not path.info["truncated"]
    visited = sorted(set(path.flat(p.grid)[:-1].tolist()))
    for g in range(p.n_goals):
        q_exact = f.q_values(g)
        q = pl.q_tables[g]
        cells = [s for s in visited if s != f.goal_cells[g]]
        optimal = [q_exact[s, np.argmax(q[s])] >= q_exact[s].max() - 1e-9 for s in cells]
        assert np.mean(optimal) >= 0.9, f"goal {g}"
        if g == p.true_goal:  # the real goal's table is exact along the path: V = 100 - cost-to-go
            assert all(optimal)
            np.testing.assert_allclose(q[cells].max(axis=1), 100.0 - f.dist[g, cells], atol=1e-9)


def test_learned_training_is_reproducible():
    p = builtin_problem("standard-49")
    a, b = DEAMPlanner(q_source="learned", prune=-20.0), DEAMPlanner(q_source="learned", prune=-20.0)
    la = a.train(p, 40, np.random.default_rng(5))
    lb = b.train(p, 40, np.random.default_rng(5))
    np.testing.assert_array_equal(la["steps"], lb["steps"])
    np.testing.assert_array_equal(a.q_tables, b.q_tables)
    assert a.plan(p, np.random.default_rng(1)).to_list() == b.plan(p, np.random.default_rng(1)).to_list()
