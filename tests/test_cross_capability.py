"""The study ``cross_capability`` (issue 31 item 4, formerly shell and Python scripts in
``results/reproducibility/``): the commands and variables of every condition, the resume rule, the runs in processes
of their own, the deterministic entry point, and the summary of real runs."""

from __future__ import annotations

import csv
import json
import os
import re
import shlex
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from dpp.cli import main as dpp_main
from dpp.studies import cross_capability as cc

ROOT = Path(__file__).resolve().parents[1]
COMMITTED = ROOT / "results" / "reproducibility"
DEMP = "demp:profile=adaptive:meta_query=next"

# The commands of the former scripts, written out from them (pretrain, measure and cost, with PY=python;
# their deterministic script is now the module's entry point): VARIABLES, the command.
_EXP = ("experiment --suite drl-49 --problems drl-22 --methods {methods} --seeds 1 --episodes {episodes} --workers 0 "
        "--quiet --json{observers} --out {out}/{name} > {out}/{name}.json")
_DPP, _DET = "python -m dpp", "python -m dpp.studies.cross_capability --deterministic-entry"
_AVX2, _DEFAULT = "ATEN_CPU_CAPABILITY=avx2 MKL_CBWR=AVX2 ", "ATEN_CPU_CAPABILITY=default "


def _line(env, entry, name, methods, episodes, observers, out):
    obs = f" --observers-from {observers}" if observers else ""
    return f"{env}nice -n 10 {entry} " + _EXP.format(methods=methods, episodes=episodes, observers=obs, out=out, name=name)


def _expected(what: str, out: str, observers: str | None = None) -> list[str]:
    observers = observers or f"{out}/pre"
    if what == "pretrain":
        return [_line("", _DPP, "pre", "am", 1, None, out), _line(_AVX2, _DPP, "pre-avx2", "am", 400, None, out),
                _line(_DEFAULT, _DPP, "pre-default", "am", 400, None, out)]
    if what == "measure":
        m = f"am,frozen,{DEMP}"
        return [_line("", _DPP, "a1", m, 400, observers, out), _line("", _DPP, "a2", m, 400, observers, out),
                _line(_AVX2, _DPP, "avx2", m, 400, observers, out), _line(_DEFAULT, _DPP, "default", m, 400, observers, out),
                _line("", _DET, "deterministic", m, 400, observers, out)]
    return [_line(env, entry, f"cost-{s}-{r}", DEMP, 60, observers, out) for r in (1, 2)
            for s, env, entry in (("native", "", _DPP), ("avx2", _AVX2, _DPP), ("default", _DEFAULT, _DPP),
                                  ("deterministic", "", _DET))]


@pytest.mark.parametrize("what", ["pretrain", "measure", "cost"])
def test_dry_run_prints_the_commands_of_the_scripts(what, tmp_path, capsys):
    out = tmp_path / "repro"
    assert cc.main([what, str(out), "--python", "python", "--dry-run"]) == 0
    assert capsys.readouterr().out.splitlines() == _expected(what, str(out))
    assert not out.exists()  # a dry run makes nothing
    if what != "pretrain":  # the observer to rerun against: measure.sh's second argument
        bundle = "results/reproducibility/observer-drl-22-seed0.tar.xz"
        assert cc.main([what, str(out), "--observers", bundle, "--python", "python", "--dry-run"]) == 0
        assert capsys.readouterr().out.splitlines() == _expected(what, str(out), bundle)
    # the default interpreter is this one
    assert cc.main([what, str(out), "--dry-run"]) == 0
    assert capsys.readouterr().out.splitlines()[0].startswith(f"nice -n 10 {shlex.quote(sys.executable)} -m dpp")


def test_a_condition_with_a_summary_is_done_before(tmp_path, capsys):
    out = tmp_path / "repro"
    for name in ("a1", "avx2"):
        (out / name).mkdir(parents=True)
        (out / name / "summary.json").write_text("{}")
    (out / "a2").mkdir()  # a folder without summary.json (a killed run) runs again
    assert cc.main(["measure", str(out), "--python", "python", "--dry-run"]) == 0
    lines = capsys.readouterr().out.splitlines()
    full = _expected("measure", str(out))
    assert lines == ["a1: done before", full[1], "avx2: done before", full[3], full[4]]
    # all done: nothing runs (the interpreter does not even exist)
    for name in cc.CONDITIONS:
        (out / name).mkdir(exist_ok=True)
        (out / name / "summary.json").write_text("{}")
    assert cc.main(["measure", str(out), "--python", str(tmp_path / "no-such-python")]) == 0
    assert capsys.readouterr().out.splitlines() == [f"{name}: done before" for name in cc.CONDITIONS]


_FAKE = """#!/bin/sh
# a stand-in interpreter: says how it was run, then makes the experiment folder of --out
out=""; prev=""
for a in "$@"; do [ "$prev" = "--out" ] && out="$a"; prev="$a"; done
echo "args: $*"
echo "ATEN_CPU_CAPABILITY=${ATEN_CPU_CAPABILITY-unset} MKL_CBWR=${MKL_CBWR-unset}"
echo "niceness: $(nice)"
[ -n "$FAIL_WHEN" ] && [ "${ATEN_CPU_CAPABILITY-}" = "$FAIL_WHEN" ] && exit 3
mkdir -p "$out"
echo '{"observers": {"k": {"observer_weights_sha256": "beef", "cpu_s": 1.5}}}' > "$out/index.json"
echo '{}' > "$out/summary.json"
"""


def test_each_condition_runs_in_a_niced_process_with_its_variables(tmp_path, monkeypatch, capsys):
    for var in ("ATEN_CPU_CAPABILITY", "MKL_CBWR", "FAIL_WHEN"):
        monkeypatch.delenv(var, raising=False)
    fake = tmp_path / "fakepython"
    fake.write_text(_FAKE)
    fake.chmod(fake.stat().st_mode | stat.S_IEXEC)
    out = tmp_path / "repro"
    niceness = min(os.nice(0) + 10, 19)
    assert cc.main(["cost", str(out), "--python", str(fake)]) == 0
    logged = capsys.readouterr().out.splitlines()
    assert [line.split(":")[0] for line in logged] == [c.name for c in cc.cost_conditions(out)]
    assert all(re.fullmatch(r"cost-[a-z0-9]+-[12]: \d+ s wall", line) for line in logged)
    for cond, line in zip(cc.cost_conditions(out), _expected("cost", "OUT")):
        said = (out / f"{cond.name}.json").read_text().splitlines()  # the run's stdout
        assert said[0] == "args: " + line.split("nice -n 10 python ", 1)[1].split(" > ")[0].replace("OUT", str(out))
        env = {k: "unset" for k in ("ATEN_CPU_CAPABILITY", "MKL_CBWR")} | cond.env
        assert said[1] == f"ATEN_CPU_CAPABILITY={env['ATEN_CPU_CAPABILITY']} MKL_CBWR={env['MKL_CBWR']}"
        assert said[2] == f"niceness: {niceness}"
    # rerun: everything done before
    assert cc.main(["cost", str(out), "--python", str(fake)]) == 0
    assert all(line.endswith("done before") for line in capsys.readouterr().out.splitlines())
    # pretrain prints each pretrained observer's weights and CPU seconds
    assert cc.main(["pretrain", str(out), "--python", str(fake)]) == 0
    assert capsys.readouterr().out.splitlines() == [f"{n}: beef cpu_s 1.5" for n in cc.PRETRAININGS]
    # the first failure stops the rest, with the run's exit status
    monkeypatch.setenv("FAIL_WHEN", "avx2")
    assert cc.main(["measure", str(out), "--python", str(fake)]) == 3
    captured = capsys.readouterr()
    assert [line.split(":")[0] for line in captured.out.splitlines()] == ["a1", "a2"]
    assert "avx2: the run exited with status 3" in captured.err and not (out / "default.json").exists()


# slow (5-7 s, a subprocess): out of the default run to keep it under 5 minutes; CI runs it with -m slow
@pytest.mark.slow
def test_the_deterministic_entry_sets_the_switch_before_dpp_runs(monkeypatch):
    import torch

    import dpp.cli

    seen = []
    monkeypatch.setattr(dpp.cli, "main", lambda argv: seen.append((torch.are_deterministic_algorithms_enabled(), argv)) or 7)
    before = torch.are_deterministic_algorithms_enabled()
    try:
        assert cc.deterministic_entry(["experiment", "--help"]) == 7
    finally:
        torch.use_deterministic_algorithms(before)
    assert seen == [(True, ["experiment", "--help"])]
    # and as a module, the way the conditions run it
    res = subprocess.run([sys.executable, "-m", "dpp.studies.cross_capability", "--deterministic-entry", "--version"],
                         capture_output=True, text=True, cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert res.returncode == 0 and res.stdout.startswith("dpp "), res.stderr


def _experiment(out: Path, observer: str) -> None:
    """A tiny real run: AM against a cost-based observer, 2 episodes, in this process."""
    assert dpp_main(["experiment", "--suite", "drl-49", "--problems", "drl-22", "--methods", "am", "--seeds", "1",
                     "--episodes", "2", "--observer", observer, "--workers", "0", "--quiet", "--out", str(out)]) == 0


@pytest.fixture(scope="module")
def tiny_out(tmp_path_factory):
    """A measurement folder of tiny real runs: a1 and a2 the same run twice; avx2 against another observer
    (AM with β = 2: other posteriors from episode 1, the same paths), standing in for another capability."""
    out = tmp_path_factory.mktemp("repro")
    _experiment(out / "a1", "am")
    _experiment(out / "a2", "am")
    _experiment(out / "avx2", "am:beta=2")
    return out


def _p_true(folder: Path) -> list[float]:
    """Per episode P(G*|ζ), read from the run file's JSON lines (not through the study's reader)."""
    lines = [json.loads(x) for x in (folder / "runs" / "drl-22" / "am-seed0.jsonl").read_text().splitlines()]
    return [x["p_true"] for x in lines if x["type"] == "episode"]


def test_summarize_tiny_real_runs(tiny_out, tmp_path, capsys):
    write = tmp_path / "w"
    argv = ["summarize", str(tiny_out), "--methods", "am", "--episodes", "2", "--windows", "1-1,2-2", "--write", str(write)]
    assert dpp_main(["study", "cross_capability", *argv]) == 0
    assert "bit_identical_to_a1" in capsys.readouterr().out
    with open(write / "runs.csv") as fh:
        rows = list(csv.DictReader(fh))
    summary = json.loads((write / "summary.json").read_text())
    # the committed files' columns and keys, the windows aside
    with open(COMMITTED / "runs.csv") as fh:
        committed_header = next(csv.reader(fh))
    committed = json.loads((COMMITTED / "summary.json").read_text())
    assert cc.run_columns() == committed_header == list(committed["runs"][0])
    mine_header = list(rows[0])
    assert mine_header == cc.run_columns(((1, 1), (2, 2))) == list(summary["runs"][0])
    assert list(summary) == list(committed)
    assert list(summary["spread_across_capabilities"]["am"]) == \
        ["p_true_1-1", "p_true_2-2"] + list(committed["spread_across_capabilities"]["am"])[3:]
    assert list(summary["cost_of_the_400_episode_runs"]["am"]["a1"]) == \
        list(committed["cost_of_the_400_episode_runs"]["am"]["a1"])
    assert list(summary["cost_benchmark"]) == list(committed["cost_benchmark"])
    assert summary["cost_benchmark"]["settings"] == {} and summary["pretrainings"] == {}
    # the numbers, against the run files and the experiments' own index
    by = {r["condition"]: r for r in summary["runs"]}
    assert [r["condition"] for r in rows] == ["a1", "a2", "avx2"]
    for cond, row in by.items():
        p = _p_true(tiny_out / cond)
        metrics = json.loads((tiny_out / cond / "index.json").read_text())["runs"]["drl-22|am|0"]
        assert row["p_true_1-1"] == p[0] and row["p_true_2-2"] == p[1]
        assert row["p_true_all"] == pytest.approx(metrics["metrics"]["p_true"]["all"], abs=1e-15)
        assert row["cost_ratio"] == pytest.approx(metrics["metrics"]["cost_ratio"], abs=1e-15)
        assert row["cpu_s"] == metrics["cpu_s"] and row["observer_weights_sha256"] == ""  # a cost-based observer
    # identical reruns: bit for bit equal; the other observer: posteriors from episode 1, the same paths
    assert by["a1"]["bit_identical_to_a1"] and by["a2"]["bit_identical_to_a1"]
    assert by["a2"]["records_sha256"] == by["a1"]["records_sha256"] and by["a2"]["max_abs_dp_true_vs_a1"] == 0.0
    assert rows[1]["bit_identical_to_a1"] == "True" and rows[1]["first_differing_episode"] == ""
    avx2, a1 = _p_true(tiny_out / "avx2"), _p_true(tiny_out / "a1")
    assert not by["avx2"]["bit_identical_to_a1"] and by["avx2"]["records_sha256"] != by["a1"]["records_sha256"]
    assert by["avx2"]["first_differing_episode"] == 1 and by["avx2"]["first_differing_path"] == ""
    assert by["avx2"]["dp_true_episode1_vs_a1"] == abs(avx2[0] - a1[0]) > 0
    assert by["avx2"]["max_abs_dp_true_vs_a1"] == max(abs(x - y) for x, y in zip(avx2, a1))
    spread = summary["spread_across_capabilities"]["am"]
    assert spread["runs"] == ["a1", "avx2"]  # a2 is a rerun of a1's capability
    assert spread["p_true_2-2"] == abs(avx2[1] - a1[1]) and spread["cost_ratio"] == 0.0
    assert summary["cost_of_the_400_episode_runs"]["am"]["a1"]["cpu_vs_a1"] == 1.0
    assert np.isclose(summary["cost_of_the_400_episode_runs"]["am"]["a2"]["cpu_vs_a1"],
                      by["a2"]["cpu_s"] / by["a1"]["cpu_s"])


def test_summarize_bad_input_exits_2(tiny_out, tmp_path, capsys):
    assert cc.main(["summarize", str(tmp_path)]) == 2
    assert "no finished run" in capsys.readouterr().err
    # the default 400 episodes: the tiny runs are not finished
    assert cc.main(["summarize", str(tiny_out), "--methods", "am"]) == 2
    assert cc.main(["summarize", str(tiny_out), "--methods", "am", "--episodes", "2"]) == 2  # windows beyond 2
    assert "not within episodes 1..2" in capsys.readouterr().err
    assert cc.main(["summarize", str(tiny_out), "--windows", "1-x"]) == 2
    assert "bad --windows" in capsys.readouterr().err


@pytest.mark.slow
def test_am_against_the_committed_bundle_gives_the_committed_row(tmp_path):
    """Run a1's AM again against the committed observer (400 episodes, about 5 CPU s): on a machine whose
    environment is the committed run's, the summary's row is the committed one bit for bit."""
    with open(COMMITTED / "runs.csv") as fh:
        committed = next(r for r in csv.DictReader(fh) if r["condition"] == "a1" and r["method"] == "am")
    import torch

    from dpp.environment import environment

    assert torch.__version__  # loaded: environment() reads the capability of a loaded torch only
    env = environment()
    if (env["torch_cpu_capability"], env["torch"], env.get("cpu_generation")) != \
            (committed["torch_cpu_capability"], committed["torch"], committed["cpu_generation"]):
        pytest.skip("another machine or torch: the records agree only to about 1e-4 (docs/reproducibility.md)")
    out = tmp_path / "repro"
    out.mkdir()
    assert dpp_main(["experiment", "--suite", "drl-49", "--problems", "drl-22", "--methods", "am", "--seeds", "1",
                     "--episodes", "400", "--workers", "0", "--quiet", "--observers-from",
                     str(COMMITTED / "observer-drl-22-seed0.tar.xz"), "--out", str(out / "a1")]) == 0
    assert cc.main(["summarize", str(out), "--methods", "am", "--write", str(tmp_path / "w")]) == 0
    with open(tmp_path / "w" / "runs.csv") as fh:
        (mine,) = list(csv.DictReader(fh))
    timings = ("cpu_s", "wall_s")
    assert {k: v for k, v in mine.items() if k not in timings} == {k: v for k, v in committed.items() if k not in timings}
