"""dpp/studies/observer_agreement.py: two static observers replayed on an experiment's walks."""

import pytest

from dpp.studies import observer_agreement as agree


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    from dpp.cli import main as dpp_main

    out = tmp_path_factory.mktemp("agree") / "exp"
    rc = dpp_main(["experiment", "--suite", "drl-13", "--methods", "honest,am", "--observer", "am", "--seeds", "2",
                   "--episodes", "3", "--workers", "0", "--out", str(out), "--quiet"])
    assert rc == 0
    return out


def test_an_observer_agrees_with_itself_and_replays_the_recorded_metric(folder):
    from dpp.game.experiment import read_experiment
    from dpp.game.protocol import read_records

    res = agree.observer_agreement(folder, ("am", "am"), (1, 3))
    for m in ("honest", "am"):
        s = res["methods"][m]["all"]
        assert s["rows"] == 6 and s["mean_abs_diff"] == 0.0 and s["argmax_agreement"] == 1.0
    # the replayed P(G*) is the one the run recorded against the same observer
    recorded = [r.p_true for run in read_experiment(folder)["runs"] if run["method"] == "am"
                for r in read_records(run["path"])[1]]
    assert res["methods"]["am"]["all"]["p_true_a"] == pytest.approx(sum(recorded) / len(recorded), abs=1e-12)


def test_equal_and_different_observers_are_told_apart(folder):
    # DEAM's observer at T = 1 is AM's at beta = 1 (a proven identity): no difference at all
    same = agree.observer_agreement(folder, ("am", "deam"), (1, 3), ["am"])["methods"]["am"]["all"]
    assert same["mean_abs_diff"] < 1e-9 and same["argmax_agreement"] == 1.0
    # the memoryless Masters & Sardina observer judges AM's walk by its last point only: it differs
    other = agree.observer_agreement(folder, ("am", "ms-minimal:beta=1"), (1, 3), ["am"])["methods"]["am"]["all"]
    assert other["mean_abs_diff"] > 0.01


def test_the_command_line_writes_json_and_markdown_and_refuses_bad_input(folder, tmp_path, capsys):
    out = tmp_path / "a.json"
    assert agree.main(["--experiment", str(folder), "--observers", "am,ms-complex:beta=1", "--window", "1-3",
                       "--out", str(out)]) == 0
    assert out.is_file() and out.with_suffix(".md").read_text().startswith("# `am` against `ms-complex:beta=1`")
    with pytest.raises(SystemExit):
        agree.main(["--experiment", str(folder), "--observers", "am"])
    with pytest.raises(SystemExit):
        agree.main(["--experiment", str(folder), "--observers", "am,am", "--window", "5"])
    assert agree.main(["--experiment", str(folder), "--observers", "am,nope"]) == 2
    assert "nope" in capsys.readouterr().err
