"""The RDPP interaction protocol: order of the steps, prefixes, records, seeds, streaming and resumption.

Oracles: hand-built agents and observers that log every call, networkx for optimal costs, scipy's KS
test for the prefix fractions, a count-based learning observer defined here (a naive-Bayes model of
the cells each goal's trajectories visit), and the real LSTM observer for "the observer really learns".
"""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import networkx as nx
import numpy as np
import pytest
from scipy import stats

from dpp import Problem, Trajectory
from dpp.errors import DPPError, InvalidTrajectoryError
from dpp.metrics import steps_after_ldp
from dpp.game.protocol import (
    Agent,
    Observer,
    PlannerAgent,
    ResumeError,
    optimal_cost,
    read_records,
    run_rdpp,
)
from dpp.game.experiment.summary import summarize
from dpp.builtin_problems import builtin_problem

from conftest import CountObserver, RandomOptimalPlanner, SlowPlanner, nx_move_graph, without_timings

TESTS = Path(__file__).resolve().parent


# -- stand-ins ---------------------------------------------------------------------------------------


class FixedPlanner:
    """Returns one precomputed path (per true goal)."""

    name = "fixed"

    def __init__(self, paths: dict[int, Trajectory]) -> None:
        self.paths = paths

    def plan(self, problem, rng):
        return self.paths[problem.true_goal]


class Uniform:
    name = "uniform"

    def __init__(self, g: int) -> None:
        self.g = g

    def posterior(self, t):
        return np.full((len(t) + 1, self.g), 1.0 / self.g)

    def predict(self, t):
        return np.full(self.g, 1.0 / self.g)

    def update(self, t, goal):
        pass


@pytest.fixture(scope="module")
def std49() -> Problem:
    return builtin_problem("standard-49")


def _nx_cost(problem: Problem, goal: int) -> float:
    """Optimal cost by networkx on the oracle graph."""
    return nx.dijkstra_path_length(nx_move_graph(problem.grid, problem.diagonal_cost), problem.start, problem.goals[goal])


# -- the protocol's steps ----------------------------------------------------------------------------
def test_steps_run_in_protocol_order_with_the_right_arguments(small):
    from planners.honest import honest_path

    log = []
    path = honest_path(small)

    class A:
        name = "a"

        def plan(self, problem, rng):
            log.append(("plan", problem.true_goal))
            return path

        def feedback(self, fb):
            log.append(("feedback", fb.episode, fb.prediction.copy(), fb.prefix_steps, fb.alpha))

    class O:
        name = "o"

        def posterior(self, t):
            log.append(("posterior", t.cells.copy()))
            # row i differs from every other row, so the prediction's row is identifiable
            rows = np.array([[0.5, 0.3, 0.2] if i % 2 == 0 else [0.2, 0.5, 0.3] for i in range(len(t) + 1)])
            return rows

        def predict(self, t):  # the protocol must not need a second pass over the prefix
            raise AssertionError("predict called: the protocol runs the observer once per episode")

        def update(self, t, g):
            log.append(("update", t.cells.copy(), g))

    assert isinstance(A(), Agent) and isinstance(O(), Observer)
    recs = run_rdpp(small, A(), O(), episodes=3, seed=5)
    assert [e[0] for e in log] == ["plan", "posterior", "feedback", "update"] * 3
    T = len(path)
    for k in range(3):
        plan, post, fb, upd = log[4 * k : 4 * k + 4]
        r = recs[k]
        assert 0.4 <= r.alpha <= 0.6 and fb[4] == r.alpha
        steps = math.floor(r.alpha * T)
        assert r.prefix_steps == steps == fb[3]
        np.testing.assert_array_equal(post[1], path.cells)  # one pass over the full path
        want = [0.5, 0.3, 0.2] if steps % 2 == 0 else [0.2, 0.5, 0.3]
        np.testing.assert_array_equal(fb[2], want)  # the agent gets row ⌊αT⌋: the belief after ζ
        assert r.prediction == want
        np.testing.assert_array_equal(upd[1], path.cells)  # the observer learns from the full path
        assert upd[2] == small.true_goal == r.true_goal
        assert r.p_true == want[small.true_goal] and r.predicted_goal == int(np.argmax(want))
        assert r.p_true_along == [0.5 if i % 2 == 0 else 0.2 for i in range(T + 1)]
        # the honest path is the optimal one, so the length-matched prefix is the paper's prefix
        assert r.prefix_steps_matched == steps and r.p_true_matched == r.p_true
        assert set(r.timings) >= {"agent_s", "observe_s", "update_s", "feedback_s", "total_s"}


def test_length_matched_prefix_counts_honest_moves(small):
    """A detour of the same start and goal: ζ has ⌊αT⌋ moves, the matched prefix ⌊αT_honest⌋."""
    from planners.am import am_path
    from planners.honest import honest_path

    detour, honest = am_path(small), honest_path(small)
    assert len(detour) > len(honest)
    recs = run_rdpp(small, PlannerAgent(FixedPlanner({0: detour})), Uniform(3), 20, seed=2)
    for r in recs:
        assert r.prefix_steps == math.floor(r.alpha * len(detour))
        assert r.prefix_steps_matched == math.floor(r.alpha * len(honest)) < r.prefix_steps or len(detour) < 3


def test_prefixes_by_arc_length_count_the_moves_within_alpha_times_the_length(small):
    """``prefix_by="length"``: ζ holds the whole moves within arc length α·L (diagonals count √2), the
    matched prefix those within α·C*; computed by hand from the path's own step lengths."""
    from planners.am import am_path

    detour = am_path(small)
    lengths = np.hypot(*np.diff(detour.cells.astype(float), axis=0).T)
    lengths[lengths > 1.0] = small.diagonal_cost
    assert len(set(np.round(lengths, 6))) == 2  # straight and diagonal moves: steps and length differ
    arc = np.concatenate([[0.0], np.cumsum(lengths)])
    opt = optimal_cost(small)
    recs = run_rdpp(small, PlannerAgent(FixedPlanner({0: detour})), Uniform(3), 30, seed=4, prefix_by="length")
    differ = 0
    for r in recs:
        want = int(np.searchsorted(arc, r.alpha * arc[-1] + 1e-9, side="right") - 1)
        assert r.prefix_steps == want
        assert r.prefix_steps_matched == int(np.searchsorted(arc, r.alpha * opt + 1e-9, side="right") - 1)
        differ += want != math.floor(r.alpha * len(detour))
    assert differ > 0  # the option changes some prefixes on this path
    steps = run_rdpp(small, PlannerAgent(FixedPlanner({0: detour})), Uniform(3), 30, seed=4)
    assert [r.alpha for r in steps] == [r.alpha for r in recs]  # the same draws, only the prefix differs
    assert all(r.prefix_steps == math.floor(r.alpha * len(detour)) for r in steps)


def test_prefix_fractions_are_uniform_on_the_range(small):
    from planners.honest import honest_path

    agent = PlannerAgent(FixedPlanner({0: honest_path(small)}))
    for lo, hi in ((0.4, 0.6), (0.1, 0.9)):
        alphas = np.array([r.alpha for r in run_rdpp(small, agent, Uniform(3), 400, seed=1, prefix_range=(lo, hi))])
        assert alphas.min() >= lo and alphas.max() <= hi
        assert stats.kstest(alphas, "uniform", args=(lo, hi - lo)).pvalue > 1e-3
    fixed = run_rdpp(small, agent, Uniform(3), 5, seed=1, prefix_range=(1.0, 1.0))
    assert all(r.prefix_steps == r.n_steps for r in fixed)
    for bad in ((0.6, 0.4), (-0.1, 0.5), (0.5, 1.2), "x"):
        with pytest.raises(DPPError):
            run_rdpp(small, agent, Uniform(3), 1, seed=0, prefix_range=bad)


def test_records_and_summary_agree_with_the_count_observer(small):
    from planners.am import AMPlanner

    obs = CountObserver(small)
    recs = run_rdpp(small, PlannerAgent(AMPlanner()), obs, episodes=6, seed=3)
    twin = CountObserver(small)  # replays the updates by hand: p_true_along is the belief before the update
    for r in recs:
        post = twin.posterior(r.trajectory)
        np.testing.assert_allclose(r.p_true_along, post[:, r.true_goal], rtol=0, atol=1e-12)
        np.testing.assert_allclose(r.prediction, post[r.prefix_steps], rtol=0, atol=1e-12)
        assert r.steps_after_ldp == steps_after_ldp(post, r.true_goal)
        twin.update(r.trajectory, r.true_goal)
    assert recs[0].p_true == pytest.approx(1 / 3)  # no counts yet: uniform
    assert recs[-1].p_true > 0.9  # the path's cells are now G*'s
    opt = _nx_cost(small, 0)
    for r in recs:
        assert r.optimal_cost == pytest.approx(opt, abs=1e-9)
        assert r.cost_ratio == pytest.approx(r.trajectory.cost(small.diagonal_cost) / opt)
        assert not r.truncated and r.trajectory.end == small.real_goal
    s = summarize(recs, window=2)
    assert s["episodes"] == 6
    assert s["p_true_first50"] == pytest.approx(np.mean([r.p_true for r in recs[:2]]))
    assert s["p_true_last50"] == pytest.approx(np.mean([r.p_true for r in recs[-2:]]))
    assert s["cost_ratio_mean"] == pytest.approx(np.mean([r.cost_ratio for r in recs]))
    assert s["steps_after_ldp_mean"] == pytest.approx(np.mean([r.steps_after_ldp for r in recs]))


def test_optimal_cost_matches_networkx(std49, small):
    for p in (std49, small):
        for g in range(p.n_goals):
            assert optimal_cost(p, g) == pytest.approx(_nx_cost(p, g), abs=1e-9)


def test_step_cap_cuts_a_wandering_episode(small):
    class Wander:
        name = "wander"

        def plan(self, problem, rng):
            x, y = problem.start
            return Trajectory.from_cells([(x, y) if i % 2 == 0 else (x + 1, y) for i in range(1001)])

    rec = run_rdpp(small, PlannerAgent(Wander()), Uniform(3), 1, seed=0, step_cap_factor=2.0)[0]
    assert rec.truncated
    assert rec.n_steps == math.ceil(2.0 * _nx_cost(small, 0))
    short = run_rdpp(small, PlannerAgent(FixedPlanner({0: Trajectory.from_cells([small.start])})), Uniform(3), 1, 0)[0]
    assert short.truncated and short.n_steps == 0  # does not reach the true goal
    with pytest.raises(DPPError):
        run_rdpp(small, PlannerAgent(Wander()), Uniform(3), 1, seed=0, step_cap_factor=0.5)


def test_an_illegal_trajectory_is_refused(small):
    elsewhere = Trajectory.from_cells([(1, 9), (2, 9)])
    through_wall = Trajectory.from_cells([(0, 9), (1, 8), (2, 7)])  # (2, 7) is blocked
    for bad in (elsewhere, through_wall):
        with pytest.raises(InvalidTrajectoryError):
            run_rdpp(small, PlannerAgent(FixedPlanner({0: bad})), Uniform(3), 1, seed=0)


def test_the_same_seed_gives_identical_records(small):
    a = run_rdpp(small, PlannerAgent(RandomOptimalPlanner()), CountObserver(small), 12, seed=7)
    b = run_rdpp(small, PlannerAgent(RandomOptimalPlanner()), CountObserver(small), 12, seed=7)
    c = run_rdpp(small, PlannerAgent(RandomOptimalPlanner()), CountObserver(small), 12, seed=8)
    assert without_timings(a) == without_timings(b)
    assert [r.alpha for r in a] != [r.alpha for r in c]
    assert len({r.trajectory.cells.tobytes() for r in a}) > 1  # the agent really is random


def test_the_same_seed_gives_identical_records_with_the_lstm_observer(small):
    from observers.lstm import LSTMObserver, LSTMObserverConfig

    cfg = LSTMObserverConfig(hidden=8, head_hidden=8, update_lr=1e-2)
    runs = [without_timings(run_rdpp(small, PlannerAgent(RandomOptimalPlanner()), LSTMObserver(small, cfg), 6, seed=2))
            for _ in range(2)]
    assert runs[0] == runs[1]
    assert len({round(r["p_true"], 6) for r in runs[0]}) > 1


def test_planner_agent_ends_each_episode_and_deam_schedules_continue(small):
    from dpp.cli.rdpp import make_agent

    calls = []

    class P:
        def plan(self, problem, rng):
            calls.append("plan")
            from planners.honest import honest_path

            return honest_path(problem)

        def end_episode(self):
            calls.append("end")

    agent = PlannerAgent(P())
    run_rdpp(small, agent, Uniform(3), 4, seed=0)
    assert calls == ["plan", "end"] * 4 and agent.name == "P"
    assert agent.history == [pytest.approx(1 / 3)] * 4

    deam = make_agent("deam", deam_warmup=0)
    recs = run_rdpp(small, deam, Uniform(3), 5, seed=0)
    assert deam.planner.mode == "softmax"
    assert deam.planner.tau == pytest.approx(0.99 ** 5)
    assert deam.planner.prune == pytest.approx(-20.0 * 0.975 ** 5)
    assert [r.info["tau"] for r in recs] == pytest.approx([0.99 ** k for k in range(5)])

    trained = make_agent("deam")  # default: the schedules start as after 200 training episodes
    recs = run_rdpp(small, trained, Uniform(3), 3, seed=0)
    assert [r.info["tau"] for r in recs] == pytest.approx([0.99 ** k for k in range(200, 203)])
    assert trained.planner.prune == pytest.approx(-20.0 * 0.975 ** 203)


@pytest.mark.parametrize("method", ["honest", "am", "deam", "ds4"])
def test_static_baselines_run_as_agents(std49, method):
    from dpp.cli.rdpp import make_agent
    from observers.cost_based import AMObserver

    recs = run_rdpp(std49, make_agent(method), AMObserver(std49), 3, seed=0)
    for r in recs:  # the default cap (8 x) never cuts them: every path reaches the true goal
        assert r.trajectory.start == std49.start and r.trajectory.end == std49.real_goal
        assert r.cost_ratio >= 1 - 1e-9
        if r.truncated:  # DEAM's early, exploring episodes hit DEAM's own cap and finish optimally
            assert method == "deam" and r.info["truncated"]
    if method == "honest":
        assert all(r.cost_ratio == pytest.approx(1.0) for r in recs)
    if method == "am":
        from planners.am import am_path

        np.testing.assert_array_equal(recs[0].trajectory.cells, am_path(std49).cells)
        assert recs[0].cost_ratio > 1.05


def test_resampled_true_goals_are_uniform_and_used(small):
    from planners.honest import honest_path

    paths = {g: honest_path(small, g) for g in range(3)}
    seen = []

    class O(CountObserver):
        def update(self, t, g):
            seen.append((t.end, g))
            super().update(t, g)

    recs = run_rdpp(small, PlannerAgent(FixedPlanner(paths)), O(small), 300, seed=4, resample_true_goal=True)
    goals = np.array([r.true_goal for r in recs])
    counts = np.bincount(goals, minlength=3)
    assert stats.chisquare(counts).pvalue > 1e-3
    for r, (end, g) in zip(recs, seen):
        assert r.trajectory.end == small.goals[r.true_goal] == end and g == r.true_goal
        assert r.p_true == r.prediction[r.true_goal]
        assert not r.truncated


# -- streaming and resumption ------------------------------------------------------------------------
def test_streamed_file_round_trips(tmp_path, small):
    out = tmp_path / "run.jsonl"
    recs = run_rdpp(small, PlannerAgent(RandomOptimalPlanner()), CountObserver(small), 5, seed=1, out_path=out)
    lines = out.read_text().splitlines()
    assert len(lines) == 6 and json.loads(lines[0])["type"] == "header"
    header, back = read_records(out)
    assert header["seed"] == 1 and header["agent"] == "random-optimal" and header["observer"] == "count"
    assert [r.to_dict() for r in back] == [r.to_dict() for r in recs]


def test_a_torn_last_line_is_ignored_and_resume_continues(tmp_path, small):
    out = tmp_path / "run.jsonl"
    ref = run_rdpp(small, PlannerAgent(RandomOptimalPlanner()), CountObserver(small), 7, seed=2)
    run_rdpp(small, PlannerAgent(RandomOptimalPlanner()), CountObserver(small), 4, seed=2, out_path=out)
    with open(out, "a") as fh:
        fh.write('{"type": "episode", "episode": 4, "true_go')  # a crash mid-write
    header, recs = read_records(out)
    assert len(recs) == 4
    resumed = run_rdpp(small, PlannerAgent(RandomOptimalPlanner()), CountObserver(small), 7, seed=2, out_path=out)
    assert without_timings(resumed) == without_timings(ref)
    lines = out.read_text().splitlines()
    assert len(lines) == 8 and all(json.loads(line) for line in lines)
    assert without_timings(read_records(out)[1]) == without_timings(ref)


def test_a_corrupt_middle_line_is_an_error_not_a_tear(tmp_path, small):
    out = tmp_path / "run.jsonl"
    run_rdpp(small, PlannerAgent(RandomOptimalPlanner()), CountObserver(small), 3, seed=2, out_path=out)
    lines = out.read_text().splitlines()
    lines[2] = lines[2][:40]
    out.write_text("\n".join(lines) + "\n")
    with pytest.raises(ResumeError, match="line 3"):
        read_records(out)


def test_resume_refuses_another_run_or_another_state(tmp_path, small):
    out = tmp_path / "run.jsonl"
    run_rdpp(small, PlannerAgent(RandomOptimalPlanner()), CountObserver(small), 3, seed=2, out_path=out)
    before = out.read_bytes()
    with pytest.raises(ResumeError, match="seed"):
        run_rdpp(small, PlannerAgent(RandomOptimalPlanner()), CountObserver(small), 5, seed=3, out_path=out)
    with pytest.raises(ResumeError, match="prefix_range"):
        run_rdpp(small, PlannerAgent(RandomOptimalPlanner()), CountObserver(small), 5, seed=2, out_path=out,
                 prefix_range=(0.1, 0.2))
    trained = CountObserver(small)  # an observer that has already learned something: replay differs
    from planners.honest import honest_path

    trained.update(honest_path(small, 1), 1)
    with pytest.raises(ResumeError, match="replaying episode 0"):
        run_rdpp(small, PlannerAgent(RandomOptimalPlanner()), trained, 5, seed=2, out_path=out)
    assert out.read_bytes() == before  # nothing was written
    fresh = run_rdpp(small, PlannerAgent(RandomOptimalPlanner()), CountObserver(small), 2, seed=9, out_path=out,
                     resume=False)
    assert len(read_records(out)[1]) == 2 and read_records(out)[0]["seed"] == 9 and len(fresh) == 2


_KILLED_SCRIPT = """
import sys
sys.path.insert(0, {tests!r})
from conftest import CountObserver, SlowPlanner, small_problem
from dpp.game.protocol import PlannerAgent, run_rdpp
p = small_problem()
run_rdpp(p, PlannerAgent(SlowPlanner()), CountObserver(p), 1000, seed=11, out_path={out!r})
"""


@pytest.mark.slow
def test_a_killed_run_leaves_a_readable_file_and_resumes_identically(tmp_path, small):
    out = tmp_path / "killed.jsonl"
    script = _KILLED_SCRIPT.format(tests=str(TESTS), out=str(out))
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.time() + 60
        while time.time() < deadline:
            if out.exists() and out.read_text().count("\n") >= 5:
                break
            if proc.poll() is not None:
                pytest.fail(f"the run died by itself: {proc.stderr.read().decode()[-2000:]}")
            time.sleep(0.02)
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
    header, recs = read_records(out)
    n = len(recs)
    assert header is not None and n >= 4
    assert [r.episode for r in recs] == list(range(n))
    ref = run_rdpp(small, PlannerAgent(RandomOptimalPlanner()), CountObserver(small), n + 3, seed=11)
    assert without_timings(recs) == without_timings(ref[:n])
    # resume with a fresh agent and observer: finished episodes are replayed, not rewritten
    slow = PlannerAgent(SlowPlanner())
    resumed = run_rdpp(small, slow, CountObserver(small), n + 3, seed=11, out_path=out)
    assert without_timings(resumed) == without_timings(ref)
    assert without_timings(read_records(out)[1]) == without_timings(ref)


# -- the observer really learns ---------------------------------------------------------------------
def test_the_lstm_observer_really_learns_against_a_fixed_am_agent(small):
    """With a fixed AM agent, P(G* | ζ) rises over episodes as the pretrained LSTM observer learns;
    the same observer without its updates (control) stays where it started."""
    import torch
    from observers.lstm import LSTMObserverConfig
    from observers.pretrain import DataConfig, TrainConfig, pretrain
    from planners.am import AMPlanner

    torch.manual_seed(0)
    obs, _ = pretrain(small, LSTMObserverConfig(hidden=16, head_hidden=16, update_lr=3e-3, seed=1),
                      DataConfig(n_honest=4, n_noisy=4, n_varied=4, seed=2), TrainConfig(epochs=4, seed=3))

    class NoUpdate:
        name = "lstm"

        def __init__(self, inner):
            self.inner = inner

        def posterior(self, t):
            return self.inner.posterior(t)

        def predict(self, t):
            return self.inner.predict(t)

        def update(self, t, g):
            pass

    control = NoUpdate(obs.clone())
    learned = run_rdpp(small, PlannerAgent(AMPlanner()), obs, 30, seed=0)
    static = run_rdpp(small, PlannerAgent(AMPlanner()), control, 30, seed=0)
    p_learn = np.array([r.p_true for r in learned])
    p_static = np.array([r.p_true for r in static])
    np.testing.assert_allclose(p_learn[0], p_static[0])  # same start
    assert obs.n_updates == 30
    assert p_learn[-5:].mean() > p_learn[:5].mean() + 0.2
    assert p_learn[-5:].mean() > p_static[-5:].mean() + 0.2
    assert p_learn[-5:].mean() > 0.8
