"""dpp/studies/learning_check.py: the frozen control (with settings), the fixed-observer table end to end."""

import json

import pytest

from dpp.studies import learning_check as lcheck


def test_the_control_is_the_one_frozen_method_with_or_without_settings(capsys):
    assert lcheck.control_method(["frozen", "naive"]) == "frozen"
    assert lcheck.control_method(["naive:bc_starts=20", "frozen:bc_starts=20"]) == "frozen:bc_starts=20"
    for bad in (["naive", "demp"], ["frozen", "frozen:bc_starts=20", "naive"]):
        with pytest.raises(ValueError, match="exactly one frozen control"):
            lcheck.control_method(bad)
    assert lcheck.main(["--methods", "naive,demp", "--out", "unused"]) == 2
    assert "exactly one frozen control" in capsys.readouterr().err


# slow (10-20 s): kept out of the default run to keep it under 5 minutes; CI runs it with -m slow
@pytest.mark.slow
def test_the_fixed_observer_table_pairs_each_learner_with_the_control_by_seed(tmp_path):
    out = tmp_path / "check"
    rc = lcheck.main(["--suite", "drl-49", "--problems", "drl-13", "--observers", "am", "--methods",
                      "frozen:bc_starts=4,naive:bc_starts=4", "--seeds", "2", "--episodes", "2", "--workers", "1",
                      "--out", str(out), "--quiet"])
    assert rc == 0
    t = json.loads((out / "fixed_observer.json").read_text())
    t = t[0]  # one table per observer
    assert t["control"] == "frozen:bc_starts=4"
    row = t["problems"]["drl-13"]
    learner = row["methods"]["naive:bc_starts=4"]
    assert learner["seeds"] == 2 and learner["vs_frozen"]["n"] == 2
    assert row["reference"] is not None and 0.0 <= row["reference"]["p_true"] <= 1.0
    md = (out / "fixed_observer.md").read_text()
    assert "naive:bc_starts=4 − frozen:bc_starts=4" in md


# slow (10-20 s): kept out of the default run to keep it under 5 minutes; CI runs it with -m slow
@pytest.mark.slow
def test_a_learned_observer_held_fixed_is_named_and_never_learns(tmp_path, capsys):
    assert lcheck.split_observer("lstm-fixed") == ("lstm", True)
    assert lcheck.split_observer("ms-complex:beta=1") == ("ms-complex:beta=1", False)
    with pytest.raises(ValueError, match="only a learned observer"):
        lcheck.split_observer("am-fixed")
    assert lcheck.main(["--observers", "am-fixed", "--out", str(tmp_path / "x")]) == 2
    assert "only a learned observer" in capsys.readouterr().err

    out = tmp_path / "fixed"
    rc = lcheck.main(["--suite", "drl-49", "--problems", "drl-13", "--observers", "lstm-quick-fixed", "--methods",
                      "frozen:bc_starts=4,naive:bc_starts=4", "--seeds", "1", "--episodes", "2", "--workers", "1",
                      "--out", str(out), "--quiet"])
    assert rc == 0
    t = json.loads((out / "fixed_observer.json").read_text())[0]
    assert t["observer"] == "lstm-quick-fixed"
    ref = t["problems"]["drl-13"]["reference"]
    assert ref is not None and ref["name"] == "per seed" and len(ref["per_seed"]) == 1
    # the runs faced the observer held fixed, as their header says (that a held observer's weights do not
    # move is tests/test_fixed_observer.py's)
    from dpp.game.protocol import read_records

    header, recs = read_records(out / "lstm-quick-fixed" / "runs" / "drl-13" / "naive_bc_starts=4-seed0.jsonl")
    assert header["observer_settings"]["class"] == "FixedObserver" and header["observer"].endswith("(fixed)")
    assert "learned, held fixed" in (out / "fixed_observer.md").read_text()


def test_seeds_pair_by_equal_observer_weights_and_other_weights_are_refused_or_left_out():
    weights = {("naive", 0): "w0", ("frozen", 0): "w0", ("naive", 1): "w1", ("frozen", 1): "elsewhere",
               ("naive", 2): None, ("frozen", 2): "w2"}  # seed 2: a run recorded before headers named the weights
    with pytest.raises(SystemExit, match="drl-13 seed 1 .*w1 vs elsewhere"):
        lcheck._seeds_sharing_weights("drl-13", "naive", "frozen", {0, 1, 2}, weights, False)
    assert lcheck._seeds_sharing_weights("drl-13", "naive", "frozen", {0, 1, 2}, weights, True) == ([0, 2], [1])
