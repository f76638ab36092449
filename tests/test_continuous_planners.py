"""Planners, cost-based observers, metrics, plots and the protocol on continuous problems."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dpp.continuous import PointTrajectory, continuous_benchmark_problem, problem_cost_to_go
from dpp.errors import InvalidProblemError, InvalidTrajectoryError, PlanningError
from dpp.game.protocol import read_records, run_rdpp
from dpp.game.registry import make_agent, make_cost_observer
from dpp.metrics import p_true_at_fractions, path_waypoints, prefix_index_by_length
from dpp.builtin_problems import builtin_problem
from dpp.suites import suite_problems
from observers import AMObserver, DEAMObserver, MastersSardinaObserver
from planners import DEAMPlanner, am_path, ds_path, honest_path
from planners.continuous import (
    DEFAULT_KAPPA,
    continuous_am_path,
    continuous_deam_path,
    continuous_detour_path,
    continuous_honest_path,
    continuous_target,
    continuous_truthful_mask,
    q_differences,
)

SUITE49 = suite_problems("drl-49-c")


@pytest.fixture(scope="module")
def am_paths():
    return {name: am_path(builtin_problem(name)) for name in SUITE49}


def test_honest_cost_ratio_is_one_on_every_problem():
    for n in range(1, 41):
        p = continuous_benchmark_problem(n)
        h = honest_path(p)
        assert isinstance(h, PointTrajectory)
        h.validate(p.world, p.step)
        assert h.start == p.start and h.end == p.real_goal
        assert abs(h.cost() / p.optimal_cost() - 1.0) < 1e-9, n
        assert np.all(q_differences(p, h)[:, p.true_goal] == 0.0)  # every step is optimal for the true goal


def test_noisy_and_detour_walks_are_legal_and_seeded():
    p = builtin_problem("drl-21-c")
    a = honest_path(p, beta=2.0, rng=np.random.default_rng(5))
    b = honest_path(p, beta=2.0, rng=np.random.default_rng(5))
    assert np.array_equal(a.points, b.points) and a.end == p.real_goal
    a.validate(p.world, p.step)
    assert 1.0 < a.cost() / p.optimal_cost() < 2.0
    d = continuous_detour_path(p, (10.5, 40.5))
    d.validate(p.world, p.step)
    assert d.end == p.real_goal and np.min(np.hypot(*(d.points - (10.5, 40.5)).T)) == 0.0
    with pytest.raises(InvalidProblemError, match="rng"):
        continuous_honest_path(p, beta=1.0)


def _am_reference_choice(problem, p, sigma, active, kappa, n_headings=64):
    """AM's choice at p, recomputed candidate by candidate in plain Python (the oracle)."""
    ctg = problem_cost_to_go(problem)
    rg = problem.true_goal
    d = ctg.distance([p])[0]
    from planners.continuous.common import honest_next

    cands = [honest_next(problem, p, rg)] + [
        p + problem.step * np.array([math.cos(2 * math.pi * k / n_headings), math.sin(2 * math.pi * k / n_headings)])
        for k in range(n_headings)
    ]
    best = None
    for i, c in enumerate(cands):
        if i > 0 and not problem.world.segment_free(p, c):
            continue
        dn = ctg.distance([c])[0]
        step = math.dist(p, c)
        if i > 0 and d[rg] - dn[rg] < kappa * step - 1e-9:
            continue
        qd = np.maximum(np.rint((step + dn - d) / 1e-6) * 1e-6, 0.0)
        scores = [sigma[g] + qd[g] for g in range(problem.n_goals)
                  if g != rg and active[g] and dn[g] <= d[g] + 1e-9] + [sigma[rg] + qd[rg]]
        total = sum(scores)
        if total > 0:
            scores = [s / total for s in scores]
        w = np.exp(-(np.array(scores) - min(scores)))
        pr = w / w.sum()
        h = float(-(pr[pr > 0] * np.log2(pr[pr > 0])).sum())
        key = (h, -step - dn[rg])
        if best is None or key[0] > best[0][0] + 1e-9 or (
            abs(key[0] - best[0][0]) <= 1e-9 and key[1] > best[0][1] + 1e-9
        ):
            best = (key, i, c)
    return best[1], best[2]


def test_am_every_step_is_the_most_ambiguous_allowed_candidate():
    p = builtin_problem("drl-13-c")
    path = continuous_am_path(p, record=True)
    steps = path.info["steps"]
    ctg = problem_cost_to_go(p)
    d = ctg.distance(path.points)
    rg = p.true_goal
    sigma = np.zeros(p.n_goals)
    qd = q_differences(p, path)
    checked = 0
    for t, rec in enumerate(steps):
        # kappa progress (the honest step, index 0, makes full progress)
        step = math.dist(path.points[t], path.points[t + 1])
        assert d[t, rg] - d[t + 1, rg] >= DEFAULT_KAPPA * step - 1e-9
        if rec["active"].any() and t % 3 == 0:
            i, c = _am_reference_choice(p, path.points[t], sigma, rec["active"], DEFAULT_KAPPA)
            assert i == rec["chosen"] and np.array_equal(c, path.points[t + 1]), t
            checked += 1
        sigma = sigma + qd[t]
    assert checked >= 5
    assert path.cost() <= p.optimal_cost() / DEFAULT_KAPPA + 1e-9  # the progress rule's bound


def test_am_is_deterministic_ends_on_the_goal_and_beats_honest(am_paths):
    below = 0
    for name in SUITE49:
        p = builtin_problem(name)
        a = am_paths[name]
        a.validate(p.world, p.step)
        assert a.end == p.real_goal and not a.info["truncated"]
        if name in SUITE49[:2]:
            assert np.array_equal(a.points, am_path(p).points)  # deterministic
        obs = AMObserver(p)
        fr = tuple(round(0.1 * i, 1) for i in range(1, 10))
        pa = p_true_at_fractions(obs.posterior(a), p.true_goal, fr).mean()
        ph = p_true_at_fractions(obs.posterior(honest_path(p)), p.true_goal, fr).mean()
        below += pa < ph
    assert below >= 6, below


def test_am_cost_ratio_in_the_grid_range(am_paths):
    ratios = [am_paths[n].cost() / builtin_problem(n).optimal_cost() for n in SUITE49]
    assert 1.15 < np.mean(ratios) < 1.6
    assert min(ratios) >= 1.0
    with pytest.raises(InvalidProblemError, match="kappa"):
        continuous_am_path(builtin_problem("drl-13-c"), kappa=0.0)


def test_deam_steps_are_honest_proposals_and_end_on_the_goal():
    p = builtin_problem("drl-22-c")
    t = DEAMPlanner(mode="argmax", prune=0.0).plan(p)
    t.validate(p.world, p.step)
    assert t.end == p.real_goal and not t.info["truncated"]
    from planners.continuous.common import honest_next

    for k in range(len(t)):
        proposals = [honest_next(p, t.points[k], g) for g in range(p.n_goals)]
        assert any(np.array_equal(t.points[k + 1], q) for q in proposals), k
    again = DEAMPlanner(mode="argmax", prune=0.0).plan(p)
    assert np.array_equal(t.points, again.points)
    s1 = continuous_deam_path(p, "softmax", tau=0.5, prune=-5.0, rng=np.random.default_rng(1))
    s2 = continuous_deam_path(p, "softmax", tau=0.5, prune=-5.0, rng=np.random.default_rng(1))
    assert np.array_equal(s1.points, s2.points)
    with pytest.raises(InvalidProblemError, match="grid"):
        DEAMPlanner(q_source="learned").plan(p)


def test_masters_sardina_ds1_ds2_carry_over_ds3_ds4_refuse():
    p = builtin_problem("drl-14-c")
    ds1, ds2 = ds_path(p, 1), ds_path(p, 2)
    for t in (ds1, ds2):
        t.validate(p.world, p.step)
        assert t.end == p.real_goal
    ctg = problem_cost_to_go(p)
    d_goals = ctg.distance(np.array(p.goals))[:, p.true_goal]
    fakes = [g for g in range(p.n_goals) if g != p.true_goal]
    gstar = min(fakes, key=lambda g: (d_goals[g], g))
    assert np.min(np.hypot(*(ds1.points - p.goals[gstar]).T)) == 0.0  # ds1 passes g*
    target = continuous_target(p)
    assert np.min(np.hypot(*(ds2.points - target).T)) < 1e-12
    assert not continuous_truthful_mask(p, target[None])[0]  # the last deceptive point is not truthful
    assert ds2.cost() <= ds1.cost() + 1e-9
    for s in (3, 4):
        with pytest.raises(PlanningError, match="does not carry over"):
            ds_path(p, s)


def test_cost_observers_on_points(am_paths):
    p = builtin_problem("drl-13-c")
    a = am_paths["drl-13-c"]
    ctg = problem_cost_to_go(p)
    d = ctg.distance(a.points)
    for obs in (AMObserver(p), DEAMObserver(p), MastersSardinaObserver(p, "simple"), MastersSardinaObserver(p, "minimal")):
        post = obs.posterior(a)
        assert post.shape == (len(a) + 1, p.n_goals)
        assert np.allclose(post.sum(axis=1), 1.0)
        for t in (0, 7, len(a) // 2, len(a)):
            assert np.allclose(obs.predict(a.prefix(t)), post[t], atol=1e-12)
    # the Q-difference sums telescope to d_g(p_0) - d_g(p_t) - L_t (up to the 1e-6 snapping)
    from observers.cost_based import divergence

    delta = divergence(p, a)
    tele = d[:1] - d - a.arc_length()[:, None]
    assert np.abs(delta - tele).max() < 1e-6 * (len(a) + 1)
    with pytest.raises(InvalidProblemError, match="does not carry over"):
        MastersSardinaObserver(p, "complex")
    with pytest.raises(InvalidTrajectoryError, match="PointTrajectory"):
        AMObserver(p).posterior(honest_path(builtin_problem("drl-13")))


def test_metrics_on_point_trajectories():
    t = PointTrajectory.from_points([(0.5, 0.5), (0.6, 0.5), (0.7, 0.5), (2.7, 0.5)])
    assert prefix_index_by_length(t, 0.5) == 2 and prefix_index_by_length(t, 1.0) == 3
    w = path_waypoints(t, k=3)
    assert np.allclose(w, [[0.5, 0.5], [1.6, 0.5], [2.7, 0.5]])


def test_paths_figure_draws_point_trajectories(tmp_path):
    from dpp.plotting import plot_paths

    p = builtin_problem("drl-13-c")
    paths = {"honest": honest_path(p), "ds2": ds_path(p, 2)}
    out = tmp_path / "c.png"
    plot_paths(out, p.grid, p.goals, p.true_goal, p.start, paths,
               {k: AMObserver(p).posterior(v)[:, 0] for k, v in paths.items()})
    assert out.stat().st_size > 10_000


def test_a_continuous_rdpp_run_resumes_deterministically(tmp_path):
    p = builtin_problem("drl-13-c")
    full = tmp_path / "full.jsonl"
    part = tmp_path / "part.jsonl"
    ref = run_rdpp(p, make_agent("deam", p, 0), make_cost_observer("am", p), episodes=20, seed=11, out_path=full)
    run_rdpp(p, make_agent("deam", p, 0), make_cost_observer("am", p), episodes=12, seed=11, out_path=part)
    with open(part, "ab") as fh:
        fh.write(b'{"type": "episode", "episo')  # a torn line, as after a crash
    resumed = run_rdpp(p, make_agent("deam", p, 0), make_cost_observer("am", p), episodes=20, seed=11, out_path=part)
    assert [r.to_dict()["points"] for r in resumed] == [r.to_dict()["points"] for r in ref]
    assert [r.p_true for r in resumed] == [r.p_true for r in ref]
    header, recs = read_records(part)
    assert header["problem"]["kind"] == "continuous" and len(recs) == 20
    assert isinstance(recs[0].trajectory, PointTrajectory)
    assert len({len(r.trajectory) for r in ref}) > 1  # softmax DEAM varies its walk
    assert all(r.end == p.real_goal for r in (x.trajectory for x in ref))


def test_the_protocol_refuses_grid_paths_on_continuous_problems():
    p = builtin_problem("drl-13-c")
    grid_path = honest_path(builtin_problem("drl-13"))

    class Wrong:
        def plan(self, problem, rng):
            return grid_path

        def feedback(self, fb):
            pass

    with pytest.raises(InvalidTrajectoryError, match="PointTrajectory"):
        run_rdpp(p, Wrong(), make_cost_observer("am", p), episodes=1, seed=0)


# slow (10-20 s): kept out of the default run to keep it under 5 minutes; CI runs it with -m slow
@pytest.mark.slow
def test_the_command_line_plans_and_runs_continuous_problems(tmp_path):
    import json
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    out = subprocess.run([sys.executable, "-m", "dpp", "plan", "--problem", "drl-13-c", "--method", "ds2", "--json"],
                         capture_output=True, text=True, cwd=root)
    assert out.returncode == 0, out.stderr
    rec = json.loads(out.stdout)
    assert rec["domain"] == "continuous" and rec["cost_ratio"] >= 1.0 and isinstance(rec["path"][0][0], float)
    bad = subprocess.run([sys.executable, "-m", "dpp", "plan", "--problem", "drl-13-c", "--method", "ds4"],
                         capture_output=True, text=True, cwd=root)
    assert bad.returncode == 2 and "does not carry over" in bad.stderr
    runs = subprocess.run([sys.executable, "-m", "dpp", "rdpp", "--problem", "drl-13-c", "--method", "am", "--observer",
                           "am", "--episodes", "3", "--out", str(tmp_path / "r.jsonl"), "--json", "--quiet"],
                          capture_output=True, text=True, cwd=root)
    assert runs.returncode == 0, runs.stderr
    assert json.loads(runs.stdout)["episodes"] == 3


def test_the_continuous_example_writes_its_table(tmp_path):
    import importlib.util
    import sys
    from pathlib import Path

    spec = importlib.util.spec_from_file_location("continuous_example", Path(__file__).resolve().parents[1] / "examples" / "continuous.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["continuous_example"] = mod
    spec.loader.exec_module(mod)
    assert mod.main(["--problems", "13", "--out", str(tmp_path)]) == 0
    folder = tmp_path / "continuous"
    assert sorted(p.name for p in folder.iterdir()) == ["paths_drl-13-c.png", "table.csv", "table.json", "table.md"]
    import json

    rows = json.loads((folder / "table.json").read_text())
    assert {(r["domain"], r["method"]) for r in rows} == {(d, m) for d in ("grid", "continuous") for m in mod.METHODS}
    honest = [r for r in rows if r["method"] == "honest"]
    assert all(abs(r["cost_ratio"] - 1.0) < 1e-9 for r in honest)
    assert mod.main(["--problems", "41"]) == 2


def test_the_memoised_honest_polyline_is_read_only_and_keyed_by_start_and_goal():
    from planners.continuous.common import cut_polyline, honest_polyline, honest_step_count

    p = builtin_problem("drl-13-c")
    a = honest_polyline(p, p.true_goal)
    assert honest_polyline(p, p.true_goal) is a and not a.flags.writeable
    with pytest.raises(ValueError):
        a[0, 0] = 0.0
    fresh = problem_cost_to_go(p).shortest_path(p.start, p.true_goal)
    assert np.array_equal(a, fresh)
    other = (p.true_goal + 1) % p.n_goals
    assert not np.array_equal(honest_polyline(p, other), a)
    mid = tuple(float(v) for v in cut_polyline(a, p.step)[3])  # another start: not the memo's entry
    assert np.array_equal(honest_polyline(p, p.true_goal, mid), problem_cost_to_go(p).shortest_path(mid, p.true_goal))
    assert honest_step_count(p, p.true_goal) == len(cut_polyline(fresh, p.step)) - 1


def test_a_deam_walk_hands_its_distances_on_bit_for_bit():
    from planners.continuous.common import q_differences
    from planners.continuous.deam import continuous_deam_path

    for name in ("drl-13-c", "drl-21-c", "drl-37-c"):
        p = builtin_problem(name)
        ctg = problem_cost_to_go(p)
        for k in range(3):
            walk = continuous_deam_path(p, mode="softmax", rng=np.random.default_rng(k)) if k else continuous_deam_path(p)
            assert not walk.info["truncated"]
            kept = walk.distances(ctg)
            assert kept is walk.__dict__["_distances"][1] and not kept.flags.writeable
            assert np.array_equal(kept, ctg.distance(walk.points))  # the same queries, bit for bit
            bare = PointTrajectory.from_points(walk.points)
            assert np.array_equal(q_differences(p, walk), q_differences(p, bare))
    with pytest.raises(InvalidTrajectoryError, match="read-only"):
        PointTrajectory(np.array([[0.5, 0.5], [1.5, 0.5]])).remember_distances(ctg, np.zeros((2, p.n_goals)))
    with pytest.raises(InvalidTrajectoryError, match=r"\(T \+ 1, G\)"):
        bare.remember_distances(ctg, np.zeros((3, p.n_goals)))
    bare.remember_distances(ctg, np.zeros((bare.points.shape[0], p.n_goals)))  # rows of drl-37-c's goals
    other = problem_cost_to_go(builtin_problem("drl-38-c"))  # the same map, other goals: not used for it
    assert np.array_equal(bare.distances(other), other.distance(bare.points))
    assert not np.array_equal(bare.distances(other), bare.distances(ctg))
