"""The stable CLI of the learned observer: `python -m dpp observer train|check`."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from dpp.cli import main
from dpp.builtin_problems import builtin_problem

TINY = ["--epochs", "3", "--trajectories", "8", "--hidden", "16", "--seed", "2"]


def _run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    """A tiny observer trained once through the CLI (progress bar off)."""
    path = tmp_path_factory.mktemp("obs") / "s49.pt"
    code = main(["observer", "train", "--scenario", "standard-49", "--out", str(path), "--quiet", *TINY])
    assert code == 0 and path.is_file()
    return path


def test_train_prints_the_accuracy_table_and_a_progress_bar(tmp_path, capsys):
    out_file = tmp_path / "o.pt"
    code, out, err = _run(capsys, "observer", "train", "--scenario", "standard-49", "--out", out_file, *TINY)
    assert code == 0 and out_file.is_file()
    for row in ("10%", "30%", "50%", "70%", "100%"):
        assert row in out
    assert "learned" in out and "cost-based" in out
    assert "pretraining" in err  # the tqdm bar, on stderr
    code, out, _ = _run(capsys, "observer", "train", "--scenario", "standard-49", "--out", out_file, "--quiet", "--json", *TINY)
    rec = json.loads(out)
    assert code == 0 and set(rec["accuracy"]) == {"0.1", "0.3", "0.5", "0.7", "1.0"}
    assert set(rec["accuracy"]["0.5"]) == {"learned", "cost_based"}
    end = rec["end_ambiguity"]  # why the 100 % row can be below the 70 % row, in numbers
    assert 0 <= end["misses_on_route"] <= end["misses_at_100"] <= end["heldout_paths"] == rec["n_heldout"]
    assert end["ends_on_route"] <= end["heldout_paths"] and "never told that a walk has ended" in end["note"]
    assert len(rec["observer_weights_sha256"]) == 64 and len(rec["observer_data_sha256"]) == 64


def test_the_end_of_a_path_is_ambiguous_where_a_goal_lies_on_the_route_to_another():
    """A corridor: goal A on the way to goal B.  A walk that ends at A looks, to an observer that is not
    told it ended, like one passing A towards B; a walk to B (or from the far side) does not."""
    from dpp import GridMap, Problem, Trajectory
    from observers.pretrain import ends_on_a_route_to_another_goal

    p = Problem(GridMap.from_string("......\n......"), (0, 0), [(2, 0), (5, 0)])
    to_a = Trajectory.from_cells([(0, 0), (1, 0), (2, 0)])
    to_b = Trajectory.from_cells([(0, 0), (1, 0), (2, 0), (3, 0), (4, 0), (5, 0)])
    a_from_b_side = Trajectory.from_cells([(5, 1), (4, 1), (3, 1), (2, 0)])
    a_detour = Trajectory.from_cells([(1, 1), (2, 0)])  # from (1, 1): A then B costs 1.414 + 3 vs 4.41 straight
    got = ends_on_a_route_to_another_goal(p, [to_a, to_b, a_from_b_side, a_detour], [0, 1, 0, 0])
    assert got.tolist() == [True, False, False, True]
    assert not ends_on_a_route_to_another_goal(p, [to_a], [0], tolerance=-0.5)[0]


def test_train_on_a_map_with_goals(tmp_path, capsys):
    p = builtin_problem("standard-49")
    out_file = tmp_path / "m.pt"
    goals = [f"{x},{y}" for x, y in p.goals[:3]]
    code, out, _ = _run(capsys, "observer", "train", "--map", "obstacles-49", "--start", "{},{}".format(*p.start),
                        "--goals", *goals, "--out", out_file, "--quiet", *TINY)
    assert code == 0 and out_file.is_file()
    # checking it against the 5-goal problem is bad input: wrong goals
    code, _, err = _run(capsys, "observer", "check", "--observer", out_file, "--scenario", "standard-49")
    assert code == 2 and "goals" in err and len(err.strip().splitlines()) == 1


def test_check_json_contract(saved, capsys):
    code, out, _ = _run(capsys, "observer", "check", "--observer", saved, "--scenario", "standard-49", "--json")
    rec = json.loads(out)
    for key in ("accuracy", "argmax_agreement", "argmax_agreement_by_kind", "entropy_spearman", "entropy_kendall",
                "tv_distance", "ece", "passed"):
        assert key in rec
    for f in ("0.1", "0.3", "0.5", "0.7", "1.0"):
        assert set(rec["accuracy"][f]) == {"learned", "cost_based"}
        assert 0.0 <= rec["accuracy"][f]["learned"] <= 1.0
    assert code == (0 if rec["passed"] else 1)
    assert isinstance(rec["passed"], bool)
    from observers.lstm import LSTMObserver

    assert rec["observer_weights_sha256"] == LSTMObserver.load(saved, builtin_problem("standard-49")).weights_sha256()
    code2, text, _ = _run(capsys, "observer", "check", "--observer", saved, "--scenario", "standard-49")
    assert code2 == code and "rational-observer check" in text


@pytest.mark.parametrize(
    "make, needle",
    [
        (lambda d, s: ["--observer", d / "missing.pt", "--scenario", "standard-49"], "not found"),
        (lambda d, s: ["--observer", s, "--scenario", "standard-100"], "map"),
        (lambda d, s: ["--observer", d / "corrupt.pt", "--scenario", "standard-49"], "not an observer"),
        (lambda d, s: ["--observer", s, "--scenario", "nowhere"], "unknown problem"),
    ],
)
def test_check_bad_input_exits_2_with_one_line(tmp_path, saved, capsys, make, needle):
    (tmp_path / "corrupt.pt").write_bytes(b"\x00\x01 definitely not torch")
    code, out, err = _run(capsys, "observer", "check", *make(tmp_path, saved))
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and needle in err


def test_train_bad_output_directory(tmp_path, capsys):
    code, _, err = _run(capsys, "observer", "train", "--scenario", "standard-49", "--out", tmp_path / "no" / "o.pt", "--quiet")
    assert code == 2 and "does not exist" in err
    code, _, err = _run(capsys, "observer", "train", "--scenario", "standard-49", "--out", tmp_path / "o.pt", "--epochs", "0")
    assert code == 2 and "--epochs" in err


def test_module_entry_point_exit_code(tmp_path):
    bad = tmp_path / "bad.pt"
    bad.write_text("garbage")
    r = subprocess.run([sys.executable, "-m", "dpp", "observer", "check", "--observer", str(bad), "--scenario", "standard-49"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert len(r.stderr.strip().splitlines()) == 1 and r.stderr.startswith("error:")
