"""An experiment folder holds one experiment: another grid is refused (naming the difference) unless
extended on purpose, which keeps the summary consistent; no lock files are left behind; progress is
shown; Ctrl-C stops cleanly."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from dpp.cli import main
from dpp.game.experiment import ExperimentConfig, ExperimentError, RunSpec, read_experiment, run_experiment, run_file
from dpp.game.protocol import read_records

SUITE = "drl-13"
AM = ExperimentConfig(observer="am")  # a cost-based observer: no pretraining, runs in a blink


def _episodes(out: Path) -> dict[str, int]:
    return {str(p.relative_to(out)): len(read_records(p)[1]) for p in sorted((out / "runs").rglob("*.jsonl"))}


@pytest.fixture()
def exp49(tmp_path) -> Path:
    """The issue's folder: honest, AM and DEAM for a few episodes (as the README's CLI example made it)."""
    out = tmp_path / "exp49"
    r = run_experiment(SUITE, ["honest", "am", "deam"], 2, 3, out, config=AM, workers=0)
    assert r.runs == 6
    return out


def test_another_grid_is_refused_naming_the_difference_and_nothing_changes(exp49):
    before = {p: p.read_bytes() for p in exp49.rglob("*") if p.is_file()}
    with pytest.raises(ExperimentError) as e:  # the README's Dask example, into the same folder
        run_experiment(SUITE, ["honest", "am"], 2, 5, exp49, config=AM, workers=0)
    msg = str(e.value)
    assert "holds another grid" in msg and "3 episodes per run, not 5" in msg
    assert "methods honest, am, deam; this run leaves out deam" in msg and "--extend" in msg
    with pytest.raises(ExperimentError, match="seeds 0, 1; this run adds 2"):
        run_experiment(SUITE, ["honest", "am", "deam"], 3, 3, exp49, config=AM, workers=0)
    assert {p: p.read_bytes() for p in exp49.rglob("*") if p.is_file()} == before


def test_extending_on_purpose_runs_and_summarises_the_union(exp49):
    r = run_experiment(SUITE, ["honest", "am", "ds4"], [1, 2], 5, exp49, config=AM, workers=0, extend=True)
    # the union: methods honest, am, deam, ds4; seeds 0, 1, 2; 5 episodes; every run of it
    assert set(_episodes(exp49).values()) == {5} and len(_episodes(exp49)) == 4 * 3
    assert r.runs == 12 and r.runs_skipped == 0
    s = json.loads((exp49 / "summary.json").read_text())
    assert s["method_order"] == ["honest", "am", "deam", "ds4"] and s["seeds"] == [0, 1, 2] and s["episodes"] == 5
    assert all(s["methods"][m]["runs"] == 3 for m in s["method_order"]) and not s.get("missing")
    grid = json.loads((exp49 / "experiment.json").read_text())["invocation"]
    assert (grid["methods"], grid["seeds"], grid["episodes"]) == (["honest", "am", "deam", "ds4"], [0, 1, 2], 5)
    assert len(read_experiment(exp49)["runs"]) == 12
    # now the folder's own grid: the same command again, or the whole grid, resumes without --extend
    r = run_experiment(SUITE, ["honest", "am", "deam", "ds4"], 3, 5, exp49, config=AM, workers=0)
    assert (r.runs, r.runs_skipped) == (0, 12)


def test_another_observer_or_suite_is_refused_even_when_extending(exp49):
    with pytest.raises(ExperimentError, match="other settings \\(observer 'am' -> 'deam'\\)"):
        run_experiment(SUITE, ["honest"], 2, 3, exp49, config=ExperimentConfig(observer="deam"), workers=0, extend=True)
    with pytest.raises(ExperimentError, match="suite 'drl-13', not 'drl-14'"):
        run_experiment("drl-14", ["honest"], 2, 3, exp49, config=AM, workers=0, extend=True)


def test_no_lock_file_is_left_behind(exp49):
    assert not list(exp49.rglob("*.lock"))


def test_a_lock_file_left_by_a_killed_run_is_taken_over_and_removed(tmp_path):
    out = tmp_path / "e"
    path = run_file(out, RunSpec(SUITE, "honest", 0))
    path.parent.mkdir(parents=True)
    Path(str(path) + ".lock").write_text("host:123\n")  # its holder died: the lock is free, the file stays
    r = run_experiment(SUITE, ["honest"], 1, 2, out, config=AM, workers=0)
    assert r.runs == 1 and not list(out.rglob("*.lock"))


def test_cli_refuses_another_grid_in_one_line_and_extends_with_the_flag(tmp_path, capsys):
    out = tmp_path / "e"
    base = ["experiment", "--suite", SUITE, "--seeds", "1", "--observer", "am", "--workers", "0", "--out", str(out)]
    assert main(base + ["--methods", "honest,am", "--episodes", "2", "--quiet"]) == 0
    capsys.readouterr()
    assert main(base + ["--methods", "honest", "--episodes", "4", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "leaves out am" in err and "--extend" in err
    assert main(base + ["--methods", "honest", "--episodes", "4", "--extend"]) == 0
    cap = capsys.readouterr()
    assert "2 of 2 run(s) to do" in cap.err and "experiment" in cap.err  # the first line and the bar
    assert "honest" in cap.out and "am " in cap.out  # the summary covers the whole folder
    assert set(_episodes(out).values()) == {4}


def test_the_first_line_names_the_observers_to_pretrain(tmp_path, capsys):
    out = tmp_path / "q"
    assert main(["experiment", "--suite", SUITE, "--methods", "honest", "--seeds", "1", "--episodes", "1",
                 "--observer", "lstm-quick", "--workers", "0", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "1 of 1 run(s) to do (0 finished before); 1 observer(s) to pretrain and check first" in err
    assert "pretrained observer" in err and "experiment: 100%" in err.replace("\r", "\n")


def _interrupt_when(proc: subprocess.Popen, ready, timeout: float = 180.0) -> str:
    """Wait until ``ready()``, then Ctrl-C the process group (as a terminal does: the runner and its
    workers); returns stderr."""
    t0 = time.monotonic()
    while not ready():
        assert proc.poll() is None and time.monotonic() - t0 < timeout, proc.communicate()
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    return err


@pytest.mark.slow
@pytest.mark.skipif(os.name != "posix", reason="SIGINT")
def test_ctrl_c_stops_an_experiment_on_a_pool_cleanly_and_a_rerun_resumes(tmp_path):
    out = tmp_path / "e"
    argv = [sys.executable, "-m", "dpp", "experiment", "--suite", SUITE, "--methods", "honest", "--seeds", "2",
            "--episodes", "100000", "--observer", "am", "--workers", "1", "--out", str(out)]
    first = run_file(out, RunSpec(SUITE, "honest", 0))

    def start():
        return subprocess.Popen(argv, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL), start_new_session=True)

    proc = start()
    err = _interrupt_when(proc, lambda: first.exists() and first.read_bytes().count(b"\n") > 5)
    assert proc.returncode == 130 and "Traceback" not in err, err
    last = err.strip().replace("\r", "\n").splitlines()[-1]
    assert last == f"interrupted after 0 of 2 runs (kept in {out}); rerun the same command to resume"
    time.sleep(0.5)
    data = first.read_bytes()
    kept = len(read_records(first)[1])
    assert kept > 0 and first.stat().st_size == len(data)  # the worker is stopped: the file does not grow
    # the same command again resumes the run from its records (the replay is checked against them)
    proc = start()
    err = _interrupt_when(proc, lambda: first.read_bytes().count(b"\n") > kept + 4)
    assert proc.returncode == 130 and "Traceback" not in err, err
    assert "2 of 2 run(s) to do (0 finished before; 1 of those to do resume from their records)" in err
    assert first.read_bytes()[:len(data.rsplit(b"\n", 1)[0])] == data.rsplit(b"\n", 1)[0]
    assert len(read_records(first)[1]) > kept
