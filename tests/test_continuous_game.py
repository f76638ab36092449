"""The repeated game's runner and figures on the continuous suites (``drl-49-c``, ``drl-100-c``)."""

from __future__ import annotations

import json

import pytest

from dpp.builtin_problems import builtin_problem
from dpp.cli import main
from dpp.continuous import PointTrajectory
from dpp.game.experiment import ExperimentConfig, read_experiment, run_experiment
from dpp.game.protocol import read_records
from dpp.suites import suite_problems


@pytest.mark.parametrize("suite", ["drl-49", "drl-100", "drl-all"])
def test_each_continuous_suite_mirrors_its_grid_suite(suite):
    grid, plane = suite_problems(suite), suite_problems(f"{suite}-c")
    assert plane == tuple(f"{n}-c" for n in grid)
    for g_name, c_name in list(zip(grid, plane))[:: max(1, len(grid) // 4)]:
        g, c = builtin_problem(g_name), builtin_problem(c_name)
        assert c.grid.name == g.grid.name and c.true_goal == g.true_goal
        # start and goals at the cells' centres
        centre = [(x + 0.5, y + 0.5) for x, y in (g.start, *g.goals)]
        assert [tuple(map(float, q)) for q in (c.start, *c.goals)] == centre


def test_an_experiment_on_drl_100_c_runs_resumes_and_draws(tmp_path, capsys):
    out = tmp_path / "exp"
    problems = ["drl-29-c", "drl-37-c"]  # one problem of each 100 x 100 map
    res = run_experiment("drl-100-c", ["honest", "am"], 1, 3, out, problems=problems,
                         config=ExperimentConfig(observer="am"), workers=0)
    assert not res.runs_failed
    exp = read_experiment(out)
    assert {(r["problem"], r["method"]) for r in exp["runs"]} == {(p, m) for p in problems for m in ("honest", "am")}
    for run in exp["runs"]:
        header, recs = read_records(run["path"])
        assert header["problem"]["kind"] == "continuous" and len(recs) == 3
        assert all(isinstance(r.trajectory, PointTrajectory) for r in recs)
        assert all(0.0 <= r.p_true <= 1.0 for r in recs)
    # a second invocation finds every run finished and changes nothing
    again = run_experiment("drl-100-c", ["honest", "am"], 1, 3, out, problems=problems,
                           config=ExperimentConfig(observer="am"), workers=0)
    assert not again.runs_failed and again.summary == res.summary
    assert main(["figures", str(out), "--out", str(tmp_path / "figs"), "--json"]) == 0
    figs = json.loads(capsys.readouterr().out)["figures"]
    assert [f["file"] for f in figs][:4] == [f"drl-100-c_{n}" for n in (
        "fig5a_p_true_over_episodes.png", "fig5b_last_episode.png", "fig5c_cost_ratio.png", "fig5d_steps_after_ldp.png")]
