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
