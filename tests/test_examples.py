"""The main job runs end to end and writes its PNG."""

import importlib.util
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _load(name):
    spec = importlib.util.spec_from_file_location(name, ROOT / "examples" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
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
