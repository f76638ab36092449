"""The main job runs end to end and writes its outputs under one folder (``--out DIR``)."""

import importlib.util
import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _load(name):
    spec = importlib.util.spec_from_file_location(name, ROOT / "examples" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod  # dataclasses look their module up there
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.slow
def test_compare_runs_every_planner_and_writes_png(tmp_path, capsys):
    compare = _load("compare")
    out = tmp_path / "o"  # created (its parent exists)
    assert compare.main(["--out", str(out), "--json"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["compare.json", "compare.png"]
    rows = json.loads((out / "compare.json").read_text())
    assert [r["method"] for r in rows] == ["honest", "am", "deam", "ds1", "ds2", "ds3", "ds4"]
    assert abs(rows[0]["cost_ratio"] - 1.0) < 1e-12
    assert all(r["cost_ratio"] >= 1.0 - 1e-12 for r in rows)
    assert (out / "compare.png").read_bytes()[:4] == b"\x89PNG"
    printed = capsys.readouterr().out
    assert "ds4" in printed and "P@50%" in printed
    assert f"wrote {out / 'compare.png'}" in printed


_TINY = ["--map", "empty", "--start", "1,1", "--goals", "6,6", "1,6"]  # a small map: the outputs, not the planners


def test_compare_keeps_the_older_file_forms(tmp_path, monkeypatch):
    compare = _load("compare")
    monkeypatch.chdir(tmp_path)
    png, table = tmp_path / "c.png", tmp_path / "t" / "c.json"
    table.parent.mkdir()
    assert compare.main(_TINY + ["--out", str(png), "--json", str(table)]) == 0
    assert png.read_bytes()[:4] == b"\x89PNG" and json.loads(table.read_text())[0]["method"] == "honest"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.png", "t"]  # nothing else, no out/
    # the default folder is ./out, created in the working directory
    assert compare.main(_TINY) == 0
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["compare.png"]


@pytest.mark.parametrize("argv, message", [
    (["--out", "{tmp}/missing/o"], "folder '{tmp}/missing' does not exist"),
    (["--out", "{tmp}/missing/c.png"], "folder '{tmp}/missing' does not exist"),
    (["--json", "{tmp}/missing/c.json", "--out", "{tmp}/o"], "--json '{tmp}/missing/c.json'"),
    (["--out", "{tmp}/file"], "is a file; give a folder"),
])
def test_compare_refuses_output_paths_by_the_one_rule(tmp_path, capsys, argv, message):
    compare = _load("compare")
    (tmp_path / "file").write_text("x")
    argv = [a.format(tmp=tmp_path) for a in argv]
    assert compare.main(_TINY + argv) == 2
    assert message.format(tmp=tmp_path) in capsys.readouterr().err
    assert not (tmp_path / "missing").exists()


@pytest.mark.slow
def test_compare_repeated_writes_figure5_and_reads_finished_runs_back(tmp_path, capsys, monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT / "examples"))  # as when Python runs the script: its folder first
    compare = _load("compare")
    out = tmp_path / "o" / "repeated"  # under --out DIR by default
    argv = ["--out", str(tmp_path / "o"), "--repeated", "--episodes", "4", "--seeds", "1",
            "--methods", "honest,am", "--learned-observer", "lstm-quick"]
    assert compare.main(argv) == 0
    assert sorted(p.name for p in (tmp_path / "o").iterdir()) == ["compare.png", "repeated"]
    pngs = sorted(p.name for p in out.glob("fig5*.png"))
    assert pngs == ["fig5a_p_true_over_episodes.png", "fig5b_last_episode.png", "fig5c_cost_ratio.png",
                    "fig5d_steps_after_ldp.png"]
    summary = json.loads((out / "summary.json").read_text())
    assert [r["method"] for r in summary["rows"]] == ["honest", "am"]
    assert summary["update"]["rehearsal_ratio"] == 4.0
    capsys.readouterr()
    assert compare.main(argv) == 0  # same settings: the finished runs are read back
    assert "read back" in capsys.readouterr().out
    # other settings: never mistaken for the old runs, and the first run's figures not replaced in silence
    before = (out / "honest-seed0.jsonl").read_bytes()
    figure = (out / "fig5a_p_true_over_episodes.png").read_bytes()
    assert compare.main(argv + ["--rehearsal", "0"]) == 2
    err = capsys.readouterr().err
    assert "holds a comparison of other settings" in err and "update" in err and "--replace" in err
    assert (out / "honest-seed0.jsonl").read_bytes() == before
    assert (out / "fig5a_p_true_over_episodes.png").read_bytes() == figure
    assert compare.main(argv[:-4] + ["--methods", "honest", "--learned-observer", "lstm-quick"]) == 2
    assert "methods ['honest', 'am'] -> ['honest']" in capsys.readouterr().err
    # on purpose: a different method set drawn over the folder, said so
    assert compare.main(argv[:-4] + ["--methods", "honest", "--learned-observer", "lstm-quick", "--replace"]) == 0
    assert "replacing the figures and summary of the earlier comparison" in capsys.readouterr().err
    assert [r["method"] for r in json.loads((out / "summary.json").read_text())["rows"]] == ["honest"]
    # one spelling of one flag: the older ones still work
    assert compare.main(argv[:-4] + ["--methods", "honest", "--learned-observer", "lstm-quick", "--jobs", "1",
                                     "--no-progress"]) == 0


def test_rdpp_compare_writes_under_out_by_default_and_takes_out_as_an_alias(tmp_path, capsys, monkeypatch):
    rdpp_compare = _load("rdpp_compare")
    run = ["--episodes", "1", "--seeds", "1", "--methods", "honest", "--observer", "lstm-quick"]
    missing = tmp_path / "missing" / "r"
    assert rdpp_compare.main(["--out-dir", str(missing)] + run) == 2  # refused before any work
    assert f"--out '{missing}'" in capsys.readouterr().err
    assert not missing.parent.exists()
    monkeypatch.chdir(tmp_path)
    assert rdpp_compare.main(run) == 0  # ./out/rdpp_compare, ./out made too
    assert (tmp_path / "out" / "rdpp_compare" / "summary.json").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


#: Learned agents with tiny networks and almost no imitation (a smoke run, not a result).
_CHEAP = "hidden=8:bc_steps=2:bc_starts=0:bc_start_copies=1:warm_episodes=1:warm_steps=1:critic_updates=1"


@pytest.mark.slow
def test_reproduce_runs_the_road_suite(tmp_path, capsys, one_torch_thread):
    """``examples/reproduce.py --suites roads`` (issue 28): the graph domain through the whole pipeline, its
    figures drawn; the visit heatmap (a grid figure) left out with a note that names the road figure."""
    reproduce = _load("reproduce")
    out = tmp_path / "repro"
    argv = ["--quick", "--suites", "roads", "--out", str(out), "--workers", "0", "--observer", "am", "--max-problems", "1",
            "--seeds", "1", "--episodes", "4", "--methods", "honest,am,naive,demp", "--ablation-m", "1",
            "--pirate-interactions", "2", "--pirate-trials", "2", "--learner-settings", _CHEAP, "--quiet"]
    assert reproduce.main(argv) == 0
    pngs = {p.name for p in (out / "figures").glob("*.png")}
    assert {f"roads_{n}" for n in ("fig5a_p_true_over_episodes.png", "fig5b_last_episode.png", "fig5c_cost_ratio.png",
                                   "fig5d_steps_after_ldp.png")} | {"tsne_paths.png"} <= pngs
    assert "heatmap_visits.png" not in pngs
    assert "no raster map (graph domain)" in (out / "figures" / "README.md").read_text()


@pytest.mark.slow
def test_reproduce_makes_every_figure_and_resumes(tmp_path, capsys, one_torch_thread):
    """A tiny dry run of the paper grid (both suites, one problem each, one seed, 4 episodes, a cost-based
    observer, tiny learned agents): every figure and its caption; the rerun reuses every run."""
    reproduce = _load("reproduce")
    out = tmp_path / "repro"
    argv = ["--paper", "--out", str(out), "--workers", "0", "--observer", "am", "--max-problems", "1", "--seeds", "1",
            "--episodes", "4", "--pirate-interactions", "1,4", "--pirate-trials", "5", "--pirate-seeds", "2",
            "--learner-settings", _CHEAP,
            "--quiet"]
    assert reproduce.main(argv) == 0
    expected = {f"{suite}_{name}" for suite in ("drl-49", "drl-100") for name in
                ("fig5a_p_true_over_episodes.png", "fig5b_last_episode.png", "fig5c_cost_ratio.png",
                 "fig5d_steps_after_ldp.png")} | {"heatmap_visits.png", "tsne_paths.png", "pirate_capture.png",
                                                  "ablation_M.png"}
    pngs = {p.name for p in (out / "figures").glob("*.png")}
    assert pngs == expected
    assert all((out / "figures" / p).read_bytes()[:4] == b"\x89PNG" for p in pngs)
    info = json.loads((out / "figures" / "captions.json").read_text())
    assert {c["file"] for c in info["figures"]} == expected
    assert all(c["shows"] and c["bands"] and c["data"] for c in info["figures"])
    assert any("95 % Wilson" in c["bands"] for c in info["figures"])
    # 8 Figure 5 panels, the M ablation, and the pirates (2 seeds: the t interval over the seeds)
    assert sum("Student-t" in c["bands"] or "one run" in c["bands"] for c in info["figures"]) == 10
    assert all(c["bands"].startswith(("bands: ", "error bars: ")) for c in info["figures"])
    readme = (out / "figures" / "README.md").read_text()
    assert all(f"`{p}`" in readme for p in expected) and "no rational-observer check" in readme
    # the M ablation ran as methods of one experiment, its run files named safely
    ablation = sorted(p.name for p in (out / "experiments" / "ablation-M" / "runs" / "drl-13").glob("*.jsonl"))
    assert [n.split("_hidden")[0] for n in ablation] == ["demp_M=1", "demp_M=4", "demp_M=8"]  # M = 2: the suite's
    ab = next(c for c in info["figures"] if c["file"] == "ablation_M.png")
    assert "M = 1, 2, 4, 8" in ab["shows"] and "suite's DeMP runs" in ab["shows"]
    assert (out / "pirates" / "pirates.json").is_file()
    # tables.md: each suite's table and initial condition, the ablation (every M) and the pirates
    tables = (out / "tables.md").read_text()
    for suite in ("drl-49", "drl-100"):
        summary = json.loads((out / "experiments" / suite / "summary.json").read_text())
        am = summary["methods"]["am"]["cost_ratio"]
        row = next(line for line in tables.split(f"## Suite {suite}")[1].splitlines() if line.startswith("am "))
        assert f"{am['mean']:.3f} [{am['ci_lo']:.3f}, {am['ci_hi']:.3f}]" in row
    # DeMP paired with each method by run: the difference recomputed from runs.csv
    import csv

    rows = {r["method"].split(":")[0]: r for r in csv.DictReader((out / "experiments" / "drl-49" / "runs.csv").open())}
    d = float(rows["demp"]["p_true_all"]) - float(rows["honest"]["p_true_all"])
    paired = next(line for line in tables.split("## Suite drl-49")[1].splitlines() if line.startswith("| honest | 1 |"))
    assert paired.endswith(f"| {d:+.3f} [{d:+.3f}, {d:+.3f}] |")
    # the path diversity per method: AM's fixed route has no spread, every path the same
    div = [line for line in tables.split("Path diversity on drl-49")[1].split("## Suite drl-100")[0].splitlines()
           if line.startswith("| am |")]
    assert div == ["| am | 1 | 0.000 [0.000, 0.000] | 0.000 [0.000, 0.000] | 0.250 [0.250, 0.250] |"]
    ablation_part = tables.split("## DeMP's meta-episodes M")[1].split("## Pirates")[0]
    assert all(f"M = {m} " in ablation_part for m in (1, 2, 4, 8))
    pirate_rows = [line for line in tables.split("## Pirates")[1].splitlines() if line.startswith("| ")]
    assert "over 10 trials" in tables.split("## Pirates")[1]  # 5 trials x 2 seeds, pooled
    assert pirate_rows[0] == "| method | after 1 | after 4 |" and len(pirate_rows) == 1 + 6  # frozen too
    assert [r.split(" | ")[0] for r in pirate_rows[1:]] == ["| honest", "| am", "| deam", "| frozen", "| naive", "| demp"]
    assert all("(omniscient " in r and ", blind " in r for r in pirate_rows[1:])  # the reference pirates beside
    runs = {p: p.read_bytes() for p in out.rglob("*.jsonl")}
    capsys.readouterr()
    assert reproduce.main(argv) == 0  # everything finished: read back, figures drawn again
    assert {p: p.read_bytes() for p in runs} == runs
    assert "12 figures" in capsys.readouterr().out


def test_reproduce_with_the_adaptive_learners_ablates_their_demp(tmp_path, capsys, one_torch_thread):
    """``--learners adaptive``: the baselines, frozen, the adaptive naive adapter, DeMP as tuned and its
    beta = 0 control; the M ablation varies that DeMP (its own settings kept), not the paper's."""
    reproduce = _load("reproduce")
    out = tmp_path / "r"
    argv = ["--out", str(out), "--workers", "0", "--observer", "am", "--max-problems", "1", "--seeds", "1",
            "--episodes", "2", "--learners", "adaptive", "--ablation-m", "1,2", "--pirate-interactions", "",
            "--learner-settings", _CHEAP, "--quiet"]
    assert reproduce.main(argv + ["--methods", "honest"]) == 2
    assert "either it or --methods" in capsys.readouterr().err
    assert reproduce.main(argv) == 0
    runs = sorted(p.name.split("_hidden")[0].split("-seed")[0] for p in (out / "experiments" / "drl-49" / "runs" / "drl-13").glob("*.jsonl"))
    assert runs == ["am", "deam", "demp_profile=adaptive_meta_query=next", "demp_profile=adaptive_meta_query=next_beta=0",
                    "frozen", "honest", "naive_profile=adaptive"]
    ablation = [p.name for p in (out / "experiments" / "ablation-M" / "runs" / "drl-13").glob("*.jsonl")]
    assert len(ablation) == 1 and ablation[0].startswith("demp_profile=adaptive_meta_query=next_M=1")  # M = 2: the suite's


def test_reproduce_leaves_out_what_does_not_exist_with_a_note(tmp_path, capsys):
    reproduce = _load("reproduce")
    out = tmp_path / "r"
    argv = ["--out", str(out), "--workers", "0", "--observer", "am", "--max-problems", "1", "--seeds", "1",
            "--episodes", "2", "--methods", "honest,future-agent", "--ablation-m", "", "--pirate-interactions", "",
            "--quiet"]
    assert reproduce.main(argv) == 0
    text = capsys.readouterr().out
    assert "note: method 'future-agent' is left out: unknown method 'future-agent'" in text
    assert "t-SNE figure is left out" in text and "no pirate checkpoints asked for" in text
    pngs = sorted(p.name for p in (out / "figures").glob("*.png"))
    assert pngs == ["drl-49_fig5a_p_true_over_episodes.png", "drl-49_fig5b_last_episode.png", "drl-49_fig5c_cost_ratio.png",
                    "drl-49_fig5d_steps_after_ldp.png", "heatmap_visits.png"]
    notes = json.loads((out / "figures" / "captions.json").read_text())["notes"]
    assert any("future-agent" in n for n in notes)
    assert reproduce.main(["--out", str(tmp_path / "missing" / "r"), "--quiet"]) == 2  # the output-path rule
    assert "does not exist" in capsys.readouterr().err


def test_reproduce_runs_the_continuous_suites(tmp_path, capsys):
    """``--suites drl-49-c,drl-100-c``: the same figures for the continuous suites, point paths in the heatmaps."""
    reproduce = _load("reproduce")
    out = tmp_path / "rc"
    argv = ["--out", str(out), "--workers", "0", "--observer", "am", "--max-problems", "1", "--seeds", "1",
            "--episodes", "2", "--suites", "drl-49-c,drl-100-c", "--methods", "honest,am", "--ablation-m", "",
            "--pirate-interactions", "", "--quiet"]
    assert reproduce.main(argv) == 0
    pngs = sorted(p.name for p in (out / "figures").glob("*.png"))
    assert pngs == sorted([f"{s}_{n}" for s in ("drl-49-c", "drl-100-c") for n in (
        "fig5a_p_true_over_episodes.png", "fig5b_last_episode.png", "fig5c_cost_ratio.png",
        "fig5d_steps_after_ldp.png")] + ["heatmap_visits.png"])
    summary = json.loads((out / "experiments" / "drl-100-c" / "summary.json").read_text())
    assert summary["methods"]["honest"]["cost_ratio"]["mean"] == pytest.approx(1.0, abs=1e-6)
    assert summary["methods"]["am"]["cost_ratio"]["mean"] > 1.0
