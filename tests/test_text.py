"""Text tables fold to the terminal's width (``dpp.text``) instead of wrapping mid-cell."""

from __future__ import annotations

import json
from pathlib import Path

from dpp.text import text_table

ROOT = Path(__file__).resolve().parents[1]


def test_a_table_that_fits_is_one_block():
    lines = text_table(["method", "x"], [["am", "1.0"], ["anticipate-h2", "0.5"]], width=80)
    assert lines == ["method         x", "am             1.0", "anticipate-h2  0.5"]


def test_a_wide_table_folds_into_blocks_that_repeat_the_key_column():
    head = ["method"] + [f"column {i}" for i in range(8)]
    rows = [["demp:M=4:beta=1e-3"] + [f"0.{i}00 [0.{i}10, 0.{i}90]" for i in range(8)]]
    lines = text_table(head, rows, width=80)
    assert max(len(ln) for ln in lines) <= 80
    blocks = [b for b in "\n".join(lines).split("\n\n")]
    assert len(blocks) > 1 and all(b.startswith("method") for b in blocks)
    cells = [c for b in blocks for c in b.splitlines()[1].split("  ") if c.strip()]
    assert cells.count("demp:M=4:beta=1e-3") == len(blocks)  # the key in every block
    assert [c for c in cells if c != "demp:M=4:beta=1e-3"] == rows[0][1:]  # every cell once, in order


def test_the_experiment_tables_of_a_400_episode_summary_fit_100_columns(monkeypatch):
    from dpp.game.experiment.tables import format_tables

    monkeypatch.setenv("COLUMNS", "100")
    summary = json.loads((ROOT / "results" / "paper" / "experiments" / "drl-49" / "summary.json").read_text())
    text = format_tables(summary)
    assert max(len(ln) for ln in text.splitlines()) <= 100
    assert "P(G*|ζ) 351-400" in text and "matched 351-400" in text and "steps after LDP" in text
