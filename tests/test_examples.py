"""The main job runs end to end and writes its PNG."""

import importlib.util
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _load(name):
    spec = importlib.util.spec_from_file_location(name, ROOT / "examples" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod  # dataclasses look their module up there
    spec.loader.exec_module(mod)
    return mod


def test_compare_runs_every_planner_and_writes_png(tmp_path, capsys):
    compare = _load("compare")
    png, table = tmp_path / "c.png", tmp_path / "c.json"
    assert compare.main(["--out", str(png), "--json", str(table)]) == 0
    rows = json.loads(table.read_text())
    assert [r["method"] for r in rows] == ["honest", "am", "deam", "ds1", "ds2", "ds3", "ds4"]
    assert abs(rows[0]["cost_ratio"] - 1.0) < 1e-12
    assert all(r["cost_ratio"] >= 1.0 - 1e-12 for r in rows)
    assert png.read_bytes()[:4] == b"\x89PNG"
    out = capsys.readouterr().out
    assert "ds4" in out and "P@50%" in out


def test_compare_repeated_writes_figure5_and_reads_finished_runs_back(tmp_path, capsys):
    compare = _load("compare")
    out = tmp_path / "rq"
    argv = ["--out", str(tmp_path / "c.png"), "--repeated", "--episodes", "4", "--seeds", "0",
            "--methods", "honest,am", "--learned-observer", "lstm-quick", "--out-dir", str(out)]
    assert compare.main(argv) == 0
    pngs = sorted(p.name for p in out.glob("fig5*.png"))
    assert pngs == ["fig5a_p_true_over_episodes.png", "fig5b_last_episode.png", "fig5c_cost_ratio.png",
                    "fig5d_steps_after_ldp.png"]
    summary = json.loads((out / "summary.json").read_text())
    assert [r["method"] for r in summary["rows"]] == ["honest", "am"]
    assert summary["update"]["rehearsal_ratio"] == 4.0
    capsys.readouterr()
    assert compare.main(argv) == 0  # same settings: the finished runs are read back
    assert "read back" in capsys.readouterr().out
    # other settings: never mistaken for the old runs (refused, nothing overwritten)
    before = (out / "honest-seed0.jsonl").read_bytes()
    assert compare.main(argv + ["--rehearsal", "0"]) == 2
    assert "different observer_settings" in capsys.readouterr().err
    assert (out / "honest-seed0.jsonl").read_bytes() == before


#: Learned agents with tiny networks and almost no imitation (a smoke run, not a result).
_CHEAP = "hidden=8:bc_steps=2:bc_starts=0:bc_start_copies=1:warm_episodes=1:warm_steps=1:critic_updates=1"


def test_reproduce_makes_every_figure_and_resumes(tmp_path, capsys, one_torch_thread):
    """A tiny dry run of the paper grid (both suites, one problem each, one seed, 4 episodes, a cost-based
    observer, tiny learned agents): every figure and its caption; the rerun reuses every run."""
    reproduce = _load("reproduce")
    out = tmp_path / "repro"
    argv = ["--paper", "--out", str(out), "--workers", "0", "--observer", "am", "--max-problems", "1", "--seeds", "1",
            "--episodes", "4", "--pirate-interactions", "1,4", "--pirate-trials", "5", "--learner-settings", _CHEAP,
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
    assert sum("Student-t" in c["bands"] or "one run" in c["bands"] for c in info["figures"]) == 9
    assert all(c["bands"].startswith(("bands: ", "error bars: ")) for c in info["figures"])
    readme = (out / "figures" / "README.md").read_text()
    assert all(f"`{p}`" in readme for p in expected) and "no rational-observer check" in readme
    # the M ablation ran as methods of one experiment, its run files named safely
    ablation = sorted(p.name for p in (out / "experiments" / "ablation-M" / "runs" / "drl-13").glob("*.jsonl"))
    assert [n.split("_hidden")[0] for n in ablation] == ["demp_M=1", "demp_M=4", "demp_M=8"]  # M = 2: the suite's
    ab = next(c for c in info["figures"] if c["file"] == "ablation_M.png")
    assert "M = 1, 2, 4, 8" in ab["shows"] and "suite's DeMP runs" in ab["shows"]
    assert (out / "pirates" / "pirates.json").is_file()
    runs = {p: p.read_bytes() for p in out.rglob("*.jsonl")}
    capsys.readouterr()
    assert reproduce.main(argv) == 0  # everything finished: read back, figures drawn again
    assert {p: p.read_bytes() for p in runs} == runs
    assert "12 figures" in capsys.readouterr().out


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
