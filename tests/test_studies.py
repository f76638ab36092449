"""The research studies of :mod:`dpp.studies`: ``python -m dpp study NAME`` lists and runs them, and no
script of ``examples/`` or study of ``dpp/studies/`` edits ``sys.path`` or loads another by file path
(the package is installed: ``pip install -e .``)."""

import json
import re
from pathlib import Path

import pytest

from dpp.cli import main
from dpp.studies import STUDIES, run_study, summary

ROOT = Path(__file__).resolve().parents[1]


def test_every_study_module_is_listed_and_has_a_main():
    import importlib

    modules = sorted(p.stem for p in (ROOT / "dpp" / "studies").glob("*.py") if p.stem != "__init__")
    assert sorted(STUDIES) == modules
    for name in STUDIES:
        assert callable(importlib.import_module(f"dpp.studies.{name}").main)
        assert summary(name) and "\n" not in summary(name)


def test_study_help_lists_every_study(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["study", "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert all(re.search(rf"^  {name}\s+\S", out, re.M) for name in STUDIES)


def test_study_dispatches_to_the_study_with_its_own_options(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["study", "m_ablation", "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: python -m dpp study m_ablation") and "--experiment" in out
    # a study's own bad input: its exit status 2 and one line, through the command
    assert main(["study", "learning_check", "--methods", "naive,demp", "--out", "unused"]) == 2
    assert "frozen control" in capsys.readouterr().err


def test_an_unknown_study_exits_2(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["study", "no_such_study"])
    assert exc.value.code == 2 and "invalid choice" in capsys.readouterr().err
    from dpp.errors import DPPError

    with pytest.raises(DPPError, match="unknown study"):
        run_study("no_such_study")


@pytest.mark.parametrize("folder", ["examples", "dpp/studies"])
def test_no_script_edits_sys_path_or_loads_another_by_file_path(folder):
    for path in sorted((ROOT / folder).glob("*.py")):
        text = path.read_text(encoding="utf-8")
        assert "sys.path" not in text.replace("Python puts the folder of the script it runs on sys.path", ""), path
        assert "spec_from_file_location" not in text and "runpy" not in text, path


def test_pirate_study_calibrates_every_rule(tmp_path, one_torch_thread):
    """The pirate study alone with the calibration: every rule in the table, the criterion's verdict,
    both figures, and a rerun that reads the studies back."""
    from dpp.game.pirate import PIRATE_RULES

    from dpp.studies import pirate_study as study

    out = tmp_path / "ps"
    argv = ["--quick", "--methods", "honest,am", "--seeds", "1", "--interactions", "0,2", "--trials", "4",
            "--workers", "0", "--out", str(out), "--quiet"]
    assert study.main(argv) == 0
    text = (out / "calibration.md").read_text()
    assert all(f"| {rule} | honest |" in text and f"| {rule} | am |" in text for rule in PIRATE_RULES)
    assert "Chosen: " in text and "r(capture, LDP step)" in text
    info = json.loads((out / "calibration.json").read_text())
    assert set(info["choice"]["rules"]) == set(PIRATE_RULES) and info["rule"] == "anywhere"
    assert all((out / "figures" / f).read_bytes()[:4] == b"\x89PNG" for f in ("pirate_capture.png", "pirate_calibration.png"))
    studies = {p: p.read_bytes() for p in (out / "pirates").glob("*-seed0.json")}
    assert len(studies) == 2 and study.main(argv) == 0
    assert {p: p.read_bytes() for p in studies} == studies  # finished studies are read back, not rerun
    assert study.main(argv[:-1] + ["--rule", "nowhere"]) == 2

