"""The stable CLI of the classical core: `python -m dpp maps` and `python -m dpp plan`."""

import json
import subprocess
import sys

import pytest

from dpp.cli import main


def _run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_problem_and_its_older_name_scenario_plan_the_same(capsys):
    """``--problem`` names a built-in problem; ``--scenario`` (the older form) stays an alias of it."""
    _, new, _ = _run(capsys, "plan", "--problem", "drl-13/g2", "--method", "am", "--json")
    _, old, _ = _run(capsys, "plan", "--scenario", "drl-13/g2", "--method", "am", "--json")
    new, old = json.loads(new), json.loads(old)
    del new["planning_time_ms"], old["planning_time_ms"]
    assert new["problem"] == "drl-13/g2" and new == old

def test_plan_json_contract(capsys):
    code, out, _ = _run(capsys, "plan", "--scenario", "standard-49", "--method", "am", "--json")
    assert code == 0
    rec = json.loads(out)
    for key in ("path", "cost", "optimal_cost", "cost_ratio", "p_true", "steps_after_ldp"):
        assert key in rec
    from dpp import builtin_problem

    p = builtin_problem("standard-49")
    assert rec["path"][0] == list(p.start) and rec["path"][-1] == list(p.real_goal)
    assert len(rec["p_true"]) == len(rec["path"])
    assert rec["cost_ratio"] == pytest.approx(rec["cost"] / rec["optimal_cost"])
    assert rec["cost_ratio"] >= 1.0


def test_plan_on_a_map_file_with_goals(capsys, drl_dir, reference_sample):
    ref = reference_sample[1]  # row 9, 49_low
    goals = [ref["real_goal"]] + ref["fake_goals"]
    argv = ["plan", "--map", str(drl_dir / f"{ref['map']}.map"), "--start", "{},{}".format(*ref["start"]),
            "--goals", *("{},{}".format(*g) for g in goals), "--method", "am", "--diagonal-cost", "1.414", "--json"]
    code, out, _ = _run(capsys, *argv)
    assert code == 0
    rec = json.loads(out)
    assert rec["path"] == ref["am_path"]
    assert rec["optimal_cost"] == pytest.approx(ref["optcost"], abs=1e-3)


def test_plan_problems_file_one_line_per_problem_in_order(capsys, drl_dir, drl_records):
    code, out, _ = _run(capsys, "plan", "--problems", str(drl_dir / "drl.GR"), "--method", "am", "--json")
    assert code == 0
    lines = [json.loads(l) for l in out.splitlines()]
    assert len(lines) == len(drl_records) == 40
    for rec, ref in zip(lines, drl_records):
        assert rec["path"][0] == list(ref.problem.start)
        assert rec["optimal_cost"] == pytest.approx(ref.optcost, abs=1e-3)


def test_plan_plot_writes_png(capsys, tmp_path):
    png = tmp_path / "p.png"
    code, out, _ = _run(capsys, "plan", "--scenario", "pirate-49", "--method", "honest", "--plot", str(png))
    assert code == 0 and "honest path" in out
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(
    "argv, message",
    [
        (["plan", "--map", "nope.map", "--start", "1,1", "--goals", "2,2", "3,3", "--method", "am"], "not found"),
        (["plan", "--scenario", "nope", "--method", "am"], "unknown problem"),
        (["plan", "--scenario", "standard-49", "--method", "am", "--true-goal", "9"], "true_goal"),
        (["plan", "--map", "obstacles-49", "--start", "0,0", "--goals", "5,5", "6,6", "--method", "am"], "blocked"),
        (["plan", "--map", "obstacles-49", "--start", "x", "--goals", "5,5", "6,6", "--method", "am"], "X,Y"),
        (["plan", "--method", "am"], "--problem"),
        (["plan", "--scenario", "standard-49", "--method", "am", "--diagonal-cost", "-1"], "diagonal-cost"),
    ],
)
def test_bad_input_exit_code_2_and_one_line(capsys, argv, message):
    code, out, err = _run(capsys, *argv)
    assert code == 2
    assert message in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_maps_lists_the_generated_problems(capsys):
    code, out, _ = _run(capsys, "maps", "--json")
    names = {json.loads(l)["name"] for l in out.splitlines()}
    assert code == 0 and {"standard-49", "standard-100", "pirate-49"} <= names


def test_module_entry_point_help_and_error():
    r = subprocess.run([sys.executable, "-m", "dpp", "--help"], capture_output=True, text=True)
    assert r.returncode == 0 and "plan" in r.stdout
    r = subprocess.run([sys.executable, "-m", "dpp", "plan", "--scenario", "x", "--method", "am"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "Traceback" not in r.stderr and r.stderr.startswith("error:")


def _posterior_of(observer, problem, cells):
    from dpp.trajectory import Trajectory

    return observer(problem).posterior(Trajectory.from_cells(cells))


def test_plan_json_p_true_is_the_true_goals_column(capsys):
    from dpp import builtin_problem
    from observers.cost_based import AMObserver

    p = builtin_problem("standard-49").with_true_goal(2)
    code, out, _ = _run(capsys, "plan", "--scenario", "standard-49", "--true-goal", "2", "--method", "honest",
                        "--json")
    assert code == 0
    rec = json.loads(out)
    assert rec["true_goal"] == 2 and rec["path"][-1] == list(p.goals[2])
    post = _posterior_of(AMObserver, p, rec["path"])
    assert rec["p_true"] == pytest.approx(post[:, 2].tolist(), abs=1e-12)
    assert rec["p_true"][-1] > 0.9 and post[-1, 0] < 0.1  # goal 0's column would look nothing like it


@pytest.mark.parametrize("form", ["simple", "minimal"])
def test_plan_observer_option_picks_the_observer(capsys, form):
    # (the deam observer equals am's belief here: both are softmax(-Q-difference sums) with T = 1)
    from dpp import builtin_problem
    from observers.cost_based import AMObserver
    from observers.masters_sardina import MastersSardinaObserver

    p = builtin_problem("standard-49")
    observer = f"ms-{form}"

    def make(q):
        return MastersSardinaObserver(q, form)

    argv = ["plan", "--scenario", "standard-49", "--method", "am", "--json"]
    code, out, _ = _run(capsys, *argv, "--observer", observer)
    assert code == 0
    rec = json.loads(out)
    assert rec["observer"] == observer
    post = _posterior_of(make, p, rec["path"])
    assert rec["p_true"] == pytest.approx(post[:, p.true_goal].tolist(), abs=1e-12)
    am = _posterior_of(AMObserver, p, rec["path"])[:, p.true_goal]
    assert max(abs(a - b) for a, b in zip(rec["p_true"], am)) > 0.05  # not the default observer's numbers
