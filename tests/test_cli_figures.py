"""``python -m dpp figures``: the figures of an existing experiment folder or of record files."""

from __future__ import annotations

import json

import pytest

from dpp.cli import main
from dpp.game import figures as F
from dpp.game.experiment import ExperimentConfig, RunSpec, run_experiment, run_file


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    out = tmp_path_factory.mktemp("fig") / "exp"
    run_experiment("drl-13", ["honest", "am"], 2, 6, out, config=ExperimentConfig(observer="am"), workers=0)
    return out


def test_figures_of_an_experiment_folder(folder, capsys):
    assert main(["figures", str(folder)]) == 0
    figs = folder / "figures"
    names = sorted(p.name for p in figs.glob("*.png"))
    assert names == sorted([f"drl-13_{n}" for n in F.FIGURE5_FILES] + ["heatmap_visits.png"])
    assert all((figs / n).read_bytes()[:4] == b"\x89PNG" for n in names)
    captions = json.loads((figs / "captions.json").read_text())
    assert [c["file"] for c in captions["figures"]] == [f"drl-13_{n}" for n in F.FIGURE5_FILES] + ["heatmap_visits.png"]
    assert "every run a thin line" in captions["figures"][0]["bands"]  # 2 runs: each drawn, no t band
    assert "methods honest, am" in captions["figures"][0]["data"]
    out = capsys.readouterr().out
    assert "5 figure(s) in" in out


def test_figures_of_record_files_one_curve_per_agent(tmp_path, capsys):
    files = []
    for m in ("honest", "am"):
        files.append(tmp_path / f"{m}.jsonl")
        assert main(["rdpp", "--problem", "standard-49", "--method", m, "--observer", "am", "--episodes", "4",
                     "--out", str(files[-1]), "--quiet"]) == 0
    capsys.readouterr()
    assert main(["figures", *map(str, files), "--out", str(tmp_path / "f"), "--json", "--window", "2"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert [c["file"] for c in res["figures"]] == list(F.FIGURE5_FILES) + ["heatmap_visits.png"]
    assert "agents honest, am" in res["figures"][0]["data"] and "bands: none (one run)" == res["figures"][0]["bands"]
    assert "episodes 1-2 (top) and 3-4" in res["figures"][-1]["shows"]


def test_unfinished_runs_are_left_out_with_a_note(folder, tmp_path, capsys):
    import shutil

    out = tmp_path / "exp"
    shutil.copytree(folder, out)
    path = run_file(out, RunSpec("drl-13", "am", 1))
    lines = path.read_text().splitlines(keepends=True)
    path.write_text("".join(lines[:3]))  # a run cut short
    assert main(["figures", str(out), "--out", str(tmp_path / "f")]) == 0
    text = capsys.readouterr().out
    assert "note: 1 unfinished run(s) left out: drl-13|am|1" in text


@pytest.mark.parametrize("make, message", [
    (lambda d: [str(d)], "holds no experiment.json"),
    (lambda d: [str(d / "nope.jsonl")], "no such folder or record file"),
    (lambda d: [str((d / "x.jsonl").write_text("{}\n") and d / "x.jsonl")], "not an RDPP record file"),
    (lambda d: [str(d), str(d)], "given twice"),
    (lambda d: [str(d), str((d / "x.jsonl").write_text("{}\n") and d / "x.jsonl")], "not both"),
])
def test_bad_sources_exit_2_with_one_line(tmp_path, capsys, make, message):
    assert main(["figures", *make(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1


def test_two_folders_of_one_grid_are_pooled_run_by_run(folder, tmp_path, capsys):
    """A grid split over two runners: the second folder's seeds join the first's; the pooled figures hold
    every run once, and a run finished in both folders is counted once (from the first) with a note."""
    second = tmp_path / "second"
    run_experiment("drl-13", ["honest", "am"], 3, 6, second, config=ExperimentConfig(observer="am"), workers=0)
    out = tmp_path / "f"
    assert main(["figures", str(folder), str(second), "--out", str(out), "--json",
                 "--methods", "am,honest", "--label", "am=AM (Masters & Sardina)"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert "methods am, honest" in res["figures"][0]["data"] and "pooled from" in res["figures"][0]["data"]
    # seeds 0-1 of the first folder, 0-2 of the second: 3 runs per method, 2 of them in both folders
    assert "1 problem(s) × 3 seed(s)" in res["figures"][0]["bands"]
    assert res["notes"] == ["4 run(s) finished in more than one folder: each taken from the first folder given"]
    # only the drawn methods' runs are counted
    assert main(["figures", str(folder), str(second), "--out", str(out), "--json", "--methods", "am"]) == 0
    assert json.loads(capsys.readouterr().out)["notes"] == [
        "2 run(s) finished in more than one folder: each taken from the first folder given"]


def test_pooled_folders_must_be_of_one_grid(folder, tmp_path, capsys):
    other = tmp_path / "other"
    run_experiment("drl-13", ["honest"], 1, 4, other, config=ExperimentConfig(observer="am"), workers=0)
    assert main(["figures", str(folder), str(other), "--out", str(tmp_path / "f")]) == 2
    assert "differ in their episodes (6, 4)" in capsys.readouterr().err


@pytest.mark.parametrize("extra, message", [
    (["--methods", "deam"], "no finished run of deam; the folder(s) hold honest, am"),
    (["--label", "demp=DeMP"], "a label for demp, which is not drawn"),
    (["--label", "am="], "write METHOD=TEXT"),
    (["--methods", ","], "--methods is empty"),
])
def test_bad_methods_or_labels_exit_2(folder, tmp_path, capsys, extra, message):
    assert main(["figures", str(folder), "--out", str(tmp_path / "f"), *extra]) == 2
    assert message in capsys.readouterr().err


def test_labels_reach_the_legends(folder, tmp_path, monkeypatch):
    seen = {}
    real = F.plot_figure5

    def spy(series, out_dir, **kw):
        seen.update(kw["labels"])
        return real(series, out_dir, **kw)

    monkeypatch.setattr(F, "plot_figure5", spy)
    assert main(["figures", str(folder), "--out", str(tmp_path / "f"), "--label", "am=the AM agent: a = b"]) == 0
    assert seen == {"honest": "honest", "am": "the AM agent: a = b"}


def test_a_label_follows_the_method_and_its_settings(folder, tmp_path, capsys):
    """Methods hold '=' in their settings: the method of 'demp:M=4:beta=0=DeMP, β = 0' is 'demp:M=4:beta=0'
    (not drawn here, so refused by that name)."""
    assert main(["figures", str(folder), "--out", str(tmp_path / "f"), "--label", "demp:M=4:beta=0=DeMP, β = 0"]) == 2
    assert "a label for demp:M=4:beta=0, which is not drawn" in capsys.readouterr().err


def test_the_tsne_pairs_the_first_naive_and_demp_not_the_beta0_control(tmp_path, capsys):
    """Methods carry settings in their names; the t-SNE takes the first naive adapter and the first DeMP
    drawn, skipping DeMP's beta = 0 control."""
    cheap = "hidden=8:bc_steps=2:bc_starts=0:bc_start_copies=1:warm_episodes=1:warm_steps=1:critic_updates=1"
    methods = [f"demp:beta=0:{cheap}", f"naive:{cheap}", f"demp:{cheap}"]
    out = tmp_path / "exp"
    run_experiment("drl-13", methods, 1, 3, out, config=ExperimentConfig(observer="am"), workers=0)
    assert main(["figures", str(out), "--out", str(tmp_path / "f"), "--json", "--window", "1"]) == 0
    tsne = json.loads(capsys.readouterr().out)["figures"][-1]
    assert tsne["file"] == "tsne_paths.png"
    assert f"naive agent (naive:{cheap}) and of DeMP (demp:{cheap})" in tsne["shows"]
