"""The second hour, tried as a new user would (issue 27, item 6): each mistake exits 2 with one line and
nothing is lost; what is rebuilt or skipped is said; coinciding curves are named in the figure."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from dpp.cli import build_parser, main
from dpp.cli.common import MAX_EPISODES, MAX_SEEDS
from dpp.errors import DPPError
from dpp.game.records import read_records

RDPP = ["rdpp", "--problem", "drl-1", "--method", "am", "--observer", "am", "--quiet"]
EXPERIMENT = ["experiment", "--suite", "drl-1", "--methods", "honest", "--seeds", "1", "--episodes", "2",
              "--observer", "am", "--workers", "0", "--quiet"]


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:"), err
    return err[0]


def test_an_absurd_episode_count_is_refused_naming_the_bound(tmp_path, capsys):
    out = tmp_path / "big.jsonl"
    assert main(RDPP + ["--episodes", "99999999999999999999999", "--out", str(out)]) == 2
    assert f"{MAX_EPISODES}" in _one_error_line(capsys) and not out.exists()
    assert main(["pirate", "--method", "am", "--observer", "am", "--interactions", f"5,{MAX_EPISODES + 1}"]) == 2
    assert "--interactions" in _one_error_line(capsys)


def test_a_run_that_would_not_fit_on_the_disk_is_refused(tmp_path, capsys, monkeypatch):
    real = shutil.disk_usage
    monkeypatch.setattr(shutil, "disk_usage", lambda p: real(p)._replace(free=10_000))
    out = tmp_path / "r.jsonl"
    assert main(RDPP + ["--episodes", "400", "--out", str(out)]) == 2
    line = _one_error_line(capsys)
    assert "MB free" in line and "400 episodes" in line and not out.exists()


@pytest.mark.parametrize("seeds", ["99999999999", "0-99999999999"])
def test_an_absurd_seed_count_is_refused_before_any_memory_or_folder(tmp_path, capsys, seeds):
    out = tmp_path / "exp"
    args = list(EXPERIMENT)
    args[args.index("--seeds") + 1] = seeds
    assert main(args + ["--out", str(out)]) == 2
    assert f"{MAX_SEEDS:,}" in _one_error_line(capsys) and not out.exists()


def test_a_file_that_is_not_a_record_file_is_named_and_left_alone(tmp_path, capsys):
    png = tmp_path / "compare.png"
    data = b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\xff\xfe\n\x00"
    png.write_bytes(data)
    assert main(RDPP + ["--episodes", "2", "--out", str(png)]) == 2
    assert "not an RDPP record file" in _one_error_line(capsys)
    assert main(["figures", str(png), "--out", str(tmp_path / "figs")]) == 2
    assert "not an RDPP record file" in _one_error_line(capsys)
    assert png.read_bytes() == data
    with pytest.raises(DPPError, match="not an RDPP record file"):
        read_records(png)


def test_figures_name_the_folders_that_do_not_exist(tmp_path, capsys):
    a, b = tmp_path / "eval-a", tmp_path / "eval-b"
    assert main(["figures", str(a), str(b), "--methods", "frozen,naive"]) == 2
    line = _one_error_line(capsys)
    assert str(a) in line and str(b) in line and "--methods" not in line


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc")
def test_a_folder_that_allows_no_files_is_said_so(capsys):
    assert main(RDPP + ["--episodes", "2", "--out", "/proc/x.jsonl"]) == 2
    line = _one_error_line(capsys)
    # the folder exists: "No such file or directory" (what the system answers) would be untrue
    assert "not writable" in line and "No such file" not in line


def test_the_help_examples_write_under_out(capsys):
    """Every example of every command's --help writes its outputs under out/ (the README's rule)."""
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    seen = 0
    for name, p in sub.choices.items():
        nested = [a for a in p._actions if getattr(a, "choices", None) and isinstance(a.choices, dict)]
        for q in [p] + [c for a in nested for c in a.choices.values()]:
            for m in re.finditer(r"--(?:out|plot) (\S+)", q.epilog or ""):
                seen += 1
                assert m.group(1).startswith(("out/", "DIR")), f"{q.prog}: --out {m.group(1)}"
    assert seen >= 6  # observer train's two, rdpp's two, experiment's three, ...


def test_a_finished_run_is_summarised_at_once_not_replayed(tmp_path, capsys, monkeypatch):
    out = tmp_path / "r.jsonl"
    base = ["rdpp", "--problem", "drl-1", "--method", "am", "--observer", "am", "--out", str(out), "--json"]
    args = base + ["--episodes", "3"]
    assert main(args + ["--quiet"]) == 0
    first = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    before = out.read_bytes()

    def no_replay(*a, **k):
        raise AssertionError("a finished run was replayed")

    monkeypatch.setattr("dpp.cli.rdpp.run_rdpp", no_replay)
    assert main(args) == 0
    cap = capsys.readouterr()
    again = json.loads(cap.out.strip().splitlines()[-1])
    assert "the run is complete (3 episodes)" in cap.err
    assert {k: v for k, v in again.items() if k != "wall_s"} == {k: v for k, v in first.items() if k != "wall_s"}
    assert out.read_bytes() == before
    # fewer episodes than the file holds: its first ones, at once; more: the protocol resumes it
    assert main(base + ["--episodes", "2", "--quiet"]) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["episodes"] == 2
    monkeypatch.undo()
    assert main(base + ["--episodes", "4", "--quiet"]) == 0
    assert len(read_records(out)[1]) == 4


def test_a_corrupt_experiment_or_index_file_is_rebuilt_and_said_so(tmp_path, capsys):
    out = tmp_path / "exp"
    assert main(EXPERIMENT + ["--out", str(out)]) == 0
    capsys.readouterr()
    (out / "index.json").write_text("{ torn")
    (out / "experiment.json").write_bytes(b"\x89PNG")
    assert main(EXPERIMENT + ["--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert re.search(r"warning: .*index\.json is corrupt .*rebuilding it from the run files", err)
    assert re.search(r"warning: .*experiment\.json is corrupt .*writing it anew", err)
    assert json.loads((out / "index.json").read_text())["runs"] and json.loads((out / "experiment.json").read_text())
    (out / "index.json").write_text("[]")
    assert main(["figures", str(out), "--out", str(tmp_path / "figs")]) == 0
    assert "index.json is corrupt" in capsys.readouterr().err


def test_coinciding_curves_are_named_in_the_figure(tmp_path, monkeypatch):
    from dpp.game import figures as F

    titles = []

    def keep_title(fig, path):
        import matplotlib.pyplot as plt

        legend = fig.axes[0].get_legend()
        titles.append(legend.get_title().get_text() if legend is not None else "")
        plt.close(fig)
        return Path(path)

    monkeypatch.setattr(F, "_save", keep_title)

    def run(seed, shift=0.0):
        rng = np.random.default_rng(seed)
        return F.RunSeries(rng.random(30) * 0.3 + 0.3 + shift, np.linspace(0.2, 0.9, 12) + shift, np.ones(30), np.ones(30))

    same = {s: run(s) for s in range(3)}
    results = {"frozen": same, "naive": dict(same), "demp": {s: run(s, 2e-4) for s in range(3)},
               "am": {s: run(s + 7, 0.1) for s in range(3)}}
    F.plot_figure5(results, tmp_path)
    assert all("frozen = naive = demp" in t for t in titles[:2]) and all("am" not in t for t in titles[:2])
    titles.clear()
    F.plot_p_true_over_episodes({"am": results["am"], "honest": {s: run(s + 20, -0.2) for s in range(3)}}, tmp_path / "x.png")
    assert "coincide" not in titles[0]
