"""The command line beyond the first hour: ``--version``, help without a command, Ctrl-C, unwritable
outputs, options that do not apply, one spelling of one flag."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from dpp.cli import main
from dpp.cli.common import CLIError, parse_seeds
from dpp.errors import Interrupted
from dpp.game.protocol import PlannerAgent, read_records, run_rdpp
from dpp.builtin_problems import builtin_problem

ROOT = Path(__file__).resolve().parents[1]


def _unwritable_folder() -> Path | None:
    """An existing folder no file can be created in (a read-only one for a normal user; /sys for root)."""
    d = Path(tempfile.mkdtemp(prefix="dpp-ro-"))
    d.chmod(0o555)
    for folder in (d, Path("/sys"), Path("/proc")):
        try:
            with tempfile.NamedTemporaryFile(dir=folder):
                pass
        except OSError:
            return folder
    return None


READ_ONLY = _unwritable_folder()
needs_read_only = pytest.mark.skipif(READ_ONLY is None, reason="no unwritable folder on this machine")


# -- version and help ------------------------------------------------------------------------------
def test_version(capsys):
    from dpp import __version__

    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0 and capsys.readouterr().out.strip() == f"dpp {__version__}"


def test_no_command_prints_help_on_stderr_and_exits_2_like_a_command_without_subcommand(capsys):
    assert main([]) == 2
    cap = capsys.readouterr()
    assert cap.out == "" and "usage: python -m dpp" in cap.err and "rdpp" in cap.err
    assert main(["observer"]) == 2
    cap = capsys.readouterr()
    assert cap.out == "" and "usage: python -m dpp observer" in cap.err


# -- options that do not apply ----------------------------------------------------------------------
_RDPP = ["rdpp", "--problem", "standard-49", "--episodes", "1"]


@pytest.mark.parametrize("args, named", [
    (["--method", "am", "--budget", "1.2"], ["--budget", "--method am"]),
    (["--method", "honest", "--dynamics", "exact", "--future", "repeat"], ["--dynamics", "--future", "--method honest"]),
    (["--method", "am", "--horizon", "3"], ["--horizon"]),
    (["--method", "am", "--candidates", "3"], ["--candidates"]),
    (["--method", "ds4", "--surrogate", "quick"], ["--surrogate"]),
    (["--method", "am", "--meta-episodes", "2"], ["--meta-episodes"]),
    (["--method", "anticipate", "--meta-episodes", "2"], ["--meta-episodes"]),
    (["--method", "anticipate", "--first-order"], ["--first-order"]),
    (["--method", "naive", "--beta", "1e-3"], ["--beta", "naive"]),
    (["--method", "am", "--deam-warmup", "3"], ["--deam-warmup", "--method deam"]),
    (["--method", "am", "--observer", "am", "--cache-dir", "somewhere"], ["--cache-dir", "--observer am"]),
    (["--method", "am", "--observer", "am", "--no-cache"], ["--no-cache"]),
])
def test_rdpp_refuses_options_that_do_not_apply(tmp_path, capsys, args, named):
    rc = main(_RDPP + ["--out", str(tmp_path / "r.jsonl")] + args)
    err = capsys.readouterr().err
    assert rc == 2 and err.startswith("error: ") and len(err.strip().splitlines()) == 1, err
    for word in named:
        assert word in err
    assert "does not apply" in err or "do not apply" in err
    assert not (tmp_path / "r.jsonl").exists() and not (tmp_path / "somewhere").exists()


def test_pirate_refuses_options_that_do_not_apply_too(capsys):
    assert main(["pirate", "--method", "am", "--horizon", "2", "--trials", "1", "--interactions", "0"]) == 2
    assert "--horizon does not apply to --method am" in capsys.readouterr().err


def test_options_that_apply_are_taken(tmp_path, capsys):
    out = tmp_path / "d.jsonl"
    assert main(_RDPP + ["--method", "deam", "--deam-warmup", "0", "--observer", "am", "--out", str(out), "--quiet"]) == 0
    assert read_records(out)[0]["agent_settings"]  # ran
    assert main(_RDPP + ["--method", "am", "--observer", "lstm-quick", "--cache-dir", str(tmp_path / "c"),
                         "--out", str(tmp_path / "q.jsonl"), "--quiet"]) == 0
    assert list((tmp_path / "c").rglob("*.pt"))


def test_experiment_refuses_deam_warmup_without_deam_and_a_cache_for_a_cost_based_observer(tmp_path, capsys):
    base = ["experiment", "--suite", "drl-13", "--seeds", "1", "--episodes", "1", "--workers", "0"]
    assert main(base + ["--methods", "honest,am", "--deam-warmup", "2", "--observer", "am", "--out", str(tmp_path / "e")]) == 2
    assert "--deam-warmup does not apply" in capsys.readouterr().err
    assert main(base + ["--methods", "am", "--observer", "am", "--cache-dir", str(tmp_path / "c"),
                        "--out", str(tmp_path / "e")]) == 2
    assert "--cache-dir does not apply" in capsys.readouterr().err
    assert not (tmp_path / "e").exists() and not (tmp_path / "c").exists()
    assert main(base + ["--methods", "am", "--observer", "am", "--fixed-observer", "--out", str(tmp_path / "e")]) == 2
    assert "never learns" in capsys.readouterr().err
    assert main(base + ["--methods", "am", "--fixed-observer", "--update-lr", "0.01", "--out", str(tmp_path / "e")]) == 2
    assert "no online updates" in capsys.readouterr().err
    assert not (tmp_path / "e").exists()


def test_the_run_is_named_as_its_header_names_it(tmp_path, capsys):
    """``--method demp --first-order`` runs demp-fo: the text says so, as the header does."""
    out = tmp_path / "fo.jsonl"
    rc = main(_RDPP + ["--method", "demp", "--first-order", "--bc-steps", "5", "--bc-starts", "1", "--warm-steps", "5",
                       "--observer", "am", "--out", str(out), "--quiet"])
    assert rc == 0
    header, _ = read_records(out)
    text = capsys.readouterr().out
    assert header["agent"] == "demp-fo" and text.startswith("standard-49: demp-fo for 1 episodes")


# -- seeds: one form everywhere ----------------------------------------------------------------------
def test_parse_seeds_counts_lists_and_ranges():
    assert parse_seeds("3") == [0, 1, 2]
    assert parse_seeds(2) == [0, 1]
    assert parse_seeds("0,1") == [0, 1] and parse_seeds("4,") == [4]
    assert parse_seeds("2-4") == [2, 3, 4] and parse_seeds("0-1,7") == [0, 1, 7] and parse_seeds("5-5") == [5]
    for bad in ("0", "-1", "a", "3-1", "1,1", ",", "1-2-3"):
        with pytest.raises(CLIError):
            parse_seeds(bad)


def test_experiment_takes_a_seed_list(tmp_path, capsys):
    out = tmp_path / "e"
    rc = main(["experiment", "--suite", "drl-13", "--methods", "honest", "--seeds", "3,5", "--episodes", "1",
               "--workers", "0", "--observer", "am", "--out", str(out), "--quiet"])
    assert rc == 0
    assert sorted(p.name for p in (out / "runs" / "drl-13").glob("*.jsonl")) == ["honest-seed3.jsonl", "honest-seed5.jsonl"]


# -- unwritable outputs: refused before any work ----------------------------------------------------
@needs_read_only
@pytest.mark.parametrize("argv", [
    ["observer", "train", "--problem", "standard-49", "--out", "{ro}/obs.pt"],
    ["plan", "--problem", "standard-49", "--method", "am", "--plot", "{ro}/p.png"],
    ["rdpp", "--problem", "standard-49", "--method", "am", "--out", "{ro}/r.jsonl"],
    ["rdpp", "--problem", "standard-49", "--method", "am", "--cache-dir", "{ro}/cache", "--out", "{tmp}/r.jsonl"],
    ["pirate", "--method", "am", "--out", "{ro}/r.jsonl"],
    ["experiment", "--suite", "drl-13", "--methods", "am", "--seeds", "1", "--episodes", "1", "--out", "{ro}"],
    ["experiment", "--suite", "drl-13", "--methods", "am", "--seeds", "1", "--episodes", "1", "--out", "{ro}/new"],
    ["experiment", "--suite", "drl-13", "--methods", "am", "--seeds", "1", "--episodes", "1", "--out", "{tmp}/e",
     "--cache-dir", "{ro}"],
])
def test_unwritable_outputs_are_refused_before_any_work(tmp_path, capsys, monkeypatch, argv):
    import observers.pretrain

    def no_training(*a, **k):
        raise AssertionError("trained before checking the output")

    monkeypatch.setattr(observers.pretrain, "pretrain", no_training)
    argv = [a.format(ro=READ_ONLY, tmp=tmp_path) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "not writable" in err and str(READ_ONLY) in err
    assert len(err.strip().splitlines()) == 1


@needs_read_only
def test_the_default_observer_cache_is_checked_before_pretraining(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("DPP_CACHE_DIR", str(READ_ONLY / "dpp-cache"))
    rc = main(_RDPP + ["--method", "am", "--observer", "lstm-quick", "--out", str(tmp_path / "r.jsonl")])
    err = capsys.readouterr().err
    assert rc == 2 and "observer cache" in err and "--no-cache" in err


@pytest.mark.slow
@needs_read_only
def test_compare_refuses_an_unwritable_out_in_one_line(tmp_path):
    cp = subprocess.run([sys.executable, "examples/compare.py", "--out", str(READ_ONLY / "cmp")], cwd=ROOT,
                        capture_output=True, text=True, timeout=120)
    assert cp.returncode == 2 and "Traceback" not in cp.stderr and "not writable" in cp.stderr


# -- Ctrl-C -----------------------------------------------------------------------------------------
def test_run_rdpp_interrupted_reports_the_episodes_its_file_keeps(tmp_path):
    from observers import AMObserver
    from planners import AMPlanner

    p = builtin_problem("standard-49")
    out = tmp_path / "r.jsonl"

    def stop(rec, agent, observer):
        if rec.episode == 3:
            raise KeyboardInterrupt

    with pytest.raises(Interrupted) as e:
        run_rdpp(p, PlannerAgent(AMPlanner()), AMObserver(p), 10, 0, out_path=out, on_episode=stop)
    assert (e.value.done, e.value.total, e.value.where) == (4, 10, str(out))
    assert len(read_records(out)[1]) == 4 and isinstance(e.value, KeyboardInterrupt)
    import pickle

    assert str(pickle.loads(pickle.dumps(e.value))) == str(e.value)


def test_resume_says_what_was_recovered_and_starts_the_bar_there(tmp_path, capsys):
    from observers import AMObserver
    from planners import AMPlanner

    p = builtin_problem("standard-49")
    out = tmp_path / "r.jsonl"
    run_rdpp(p, PlannerAgent(AMPlanner()), AMObserver(p), 3, 0, out_path=out)
    capsys.readouterr()
    run_rdpp(p, PlannerAgent(AMPlanner()), AMObserver(p), 5, 0, out_path=out, progress=True)
    err = capsys.readouterr().err
    assert "3 of 5 episodes recovered" in err and "replaying" in err
    run_bar = [seg for seg in err.replace("\r", "\n").splitlines() if seg.startswith("rdpp ")]
    assert run_bar and "3/5" in run_bar[0] and not any("0/5" in seg for seg in run_bar)


def _wait_for_lines(path: Path, n: int, proc: subprocess.Popen, timeout: float = 120.0) -> None:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if path.exists() and path.read_bytes().count(b"\n") >= n:
            return
        if proc.poll() is not None:
            raise AssertionError(f"ended early: {proc.communicate()}")
        time.sleep(0.1)
    raise AssertionError("no progress")


@pytest.mark.slow
@pytest.mark.skipif(os.name != "posix", reason="SIGINT")
def test_ctrl_c_in_rdpp_stops_cleanly_and_a_rerun_resumes(tmp_path):
    out = tmp_path / "r.jsonl"
    argv = [sys.executable, "-m", "dpp", "rdpp", "--problem", "standard-49", "--method", "am", "--observer", "am",
            "--episodes", "100000", "--out", str(out)]
    proc = subprocess.Popen(argv, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    _wait_for_lines(out, 6, proc)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    last = err.strip().replace("\r", "\n").splitlines()[-1]
    assert proc.returncode == 130 and "Traceback" not in err, err
    kept = len(read_records(out)[1])
    assert last == f"interrupted after {kept} of 100000 episodes (kept in {out}); rerun the same command to resume"
    argv[argv.index("100000")] = str(kept + 2)
    cp = subprocess.run(argv, cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert cp.returncode == 0 and f"{kept} of {kept + 2} episodes recovered" in cp.stderr
    assert len(read_records(out)[1]) == kept + 2


def test_the_anticipating_agents_preparation_is_not_silent(tmp_path, capsys):
    # a cold cache: its observer model is pretrained with an epoch bar, then the preparation's seconds
    rc = main(_RDPP + ["--method", "anticipate-h0", "--surrogate", "quick", "--observer", "am",
                       "--cache-dir", str(tmp_path / "cache"), "--out", str(tmp_path / "a.jsonl")])
    err = capsys.readouterr().err
    assert rc == 0 and "anticipating agent: its own observer model" in err and "done in" in err
    bar = [line for line in err.replace("\r", "\n").splitlines() if "pretraining its observer model" in line]
    assert bar and any("epoch" in line and "%" in line for line in bar), err
    assert main(_RDPP + ["--method", "anticipate-h0", "--surrogate", "quick", "--observer", "am", "--quiet",
                         "--out", str(tmp_path / "b.jsonl")]) == 0
    assert capsys.readouterr().err == ""
