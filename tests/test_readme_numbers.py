"""``dpp/studies/readme_numbers.py``: the reference numbers of ``docs/results.md`` from one study, with their commit.

The expensive sections run for hours at the page's settings; here a smoke run checks that a section
runs, records its commit and settings and refuses to write smoke numbers into the page, and the cheap
``paper-grid`` section is checked against the page's block it wrote.
"""

from __future__ import annotations

import json
import re

import pytest

from dpp.studies import readme_numbers as RN

README = RN.RESULTS_PAGE.read_text(encoding="utf-8")  # the page of the numbers (docs/results.md)


def _block(name: str) -> str:
    m = re.search(rf"<!-- numbers:{re.escape(name)} -->\n(.*?)\n<!-- /numbers:{re.escape(name)} -->", README, re.S)
    assert m, f"docs/results.md has no block {name!r}"
    return m.group(1)


def test_the_readme_has_a_block_for_every_section_and_each_names_its_commit():
    for name in RN.SECTIONS:
        body = _block(name)
        stamp = body.rsplit("<sub>", 1)[-1]
        assert re.search(r"at commit [0-9a-f]{10}|not regenerated", stamp), (name, stamp)


def test_the_paper_grid_block_is_what_results_paper_holds():
    body = _block("paper-grid").rsplit("\n\n<sub>", 1)[0]
    assert body == RN.paper_grid_md(RN.paper_grid())


def test_update_readme_replaces_only_the_named_blocks(tmp_path):
    readme = tmp_path / "README.md"
    readme.write_text("a\n<!-- numbers:x -->\nold\n<!-- /numbers:x -->\nb\n<!-- numbers:y -->\nkeep\n<!-- /numbers:y -->\n")
    assert RN.update_readme({"x": "new 1.000", "z": "absent"}, "made at commit abc", readme) == ["x"]
    text = readme.read_text()
    assert "new 1.000\n\n<sub>made at commit abc</sub>\n<!-- /numbers:x -->" in text and "keep" in text and "old" not in text


def test_a_smoke_run_records_its_commit_and_is_never_written_into_the_readme(tmp_path, capsys):
    out = tmp_path / "n"
    argv = ["--sections", "paper-grid,rehearsal-0", "--seeds", "1", "--episodes", "3", "--observer", "lstm-quick",
            "--out", str(out), "--workers", "0", "--quiet"]
    assert RN.main(argv) == 0
    numbers = json.loads((out / "numbers.json").read_text())
    assert set(numbers) == {"paper-grid", "rehearsal-0"}
    r0 = numbers["rehearsal-0"]
    assert r0["smoke"] is True and (r0["commit"] is None or re.fullmatch(r"[0-9a-f]{40}", r0["commit"]))
    assert set(r0["numbers"]["rows"]) == {"honest", "am", "deam", "ds4"} and r0["numbers"]["settings"]["episodes"] == 3
    assert "literal update" in (out / "numbers.md").read_text()
    capsys.readouterr()
    assert RN.main(argv + ["--update-readme"]) == 2
    assert "--update-readme takes the page's own settings" in capsys.readouterr().err
    assert RN.main(["--readme-from", str(out / "numbers.json")]) == 2
    assert "holds smoke runs" in capsys.readouterr().err
    assert RN.RESULTS_PAGE.read_text(encoding="utf-8") == README  # untouched


@pytest.mark.parametrize("argv, message", [(["--sections", "nope"], "unknown section")])
def test_bad_input_exits_2(tmp_path, capsys, argv, message):
    assert RN.main(argv + ["--out", str(tmp_path / "o")]) == 2
    assert message in capsys.readouterr().err
