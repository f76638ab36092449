"""``python -m dpp study pairing_audit`` (issue 31 item 5): the committed pairs classified by where their
runs come from, the weight fingerprints, and the re-paired effects, against the committed analyses."""

import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def rc():
    from dpp.studies import pairing_audit

    return pairing_audit


@pytest.fixture(scope="module")
def effects(rc):
    return rc.effects()


def test_folder_names_and_classes(rc):
    assert rc.folder_of("EVAL_A (out/eval400/lstm)") == "eval400"
    assert rc.folder_of("/work/scratch/m8_100_d3/lstm") == "m8_100_d3"
    assert rc.folder_of("results/paper/experiments/drl-49/runs.csv") == "results/paper/experiments/drl-49"
    assert rc.pair_class("eval400b", "eval400b") == "b"
    assert rc.pair_class("eval400c", "eval400b") == "b-copy"  # C's cache a copy of B's
    assert rc.pair_class("m8_100_d1", "m8_100_d4") == "b-copy"  # both copies of eval100's
    assert rc.pair_class("eval400", "eval400b") == "c"
    assert rc.pair_class("results/paper/experiments/drl-49", "eval400") == "c"


def _row(rows, a, b, metric):
    (r,) = [r for r in rows if r["a"] == a and r["b"] == b and r["metric"] == metric]
    return r


def test_the_evaluation_pairs_learners_in_one_folder_and_the_paper_grid_across(rc, effects):
    claims = json.loads((ROOT / "results/learning/eval/claims.json").read_text())
    committed = [r for r in claims["claims"][rc.DEMP]["lowest"]["results"] if r["b"] == rc.NAIVE and r["window"] == "351-400"][0]
    r = _row(effects["drl-49"], rc.DEMP, rc.NAIVE, "P(G*) 351-400")
    assert r["classes"] == {"b": 40, "b-copy": 0, "c": 0}
    assert r["committed"]["mean"] == pytest.approx(committed["mean"], abs=1e-12)
    assert r["one_folder"]["ci_lo"] == pytest.approx(committed["ci_lo"], abs=1e-12)
    for other in ("honest", "am", "deam", "naive"):
        r = _row(effects["drl-49"], rc.DEMP, other, "P(G*) 351-400")
        assert r["classes"] == {"b": 0, "b-copy": 0, "c": 40} and r["one_folder"] is None
    assert _row(effects["drl-100"], "demp", "naive", "P(G*) all")["classes"]["b"] == 40  # the paper grid among itself


def test_the_m_ablation_re_paired(effects):
    abl = json.loads((ROOT / "results/learning/ablation-M/ablation.json").read_text())
    m = effects["m_ablation"]
    r = m["comparisons"]["M2 - M1"]
    assert r["classes"] == {"b": 35, "b-copy": 5, "c": 0}  # drl-24: M1 in folder C, M2 in folder B
    assert r["committed"]["mean"] == pytest.approx(abl["claims"]["larger_m_better"]["results"]["M=2"]["mean"], abs=1e-12)
    assert r["one_folder"]["n"] == 35 and r["one_folder"]["ci_lo"] < 0 < r["one_folder"]["ci_hi"]
    assert m["comparisons"]["M8 - M4"]["classes"]["b"] == 40  # both in folder C on drl-24
    assert m["verdicts"]["committed"]["2. larger M maintains or improves"] == abl["claims"]["larger_m_better"]["verdict"] == "held"
    assert m["verdicts"]["one_folder"]["2. larger M maintains or improves"] == "not shown"


def test_m8_pairs_only_through_copied_caches(rc, effects):
    m8 = json.loads((ROOT / "results/learning/m8-drl100-5seeds/m8.json").read_text())
    r = effects["m8_second"]
    assert r["H1"]["result"]["mean"] == pytest.approx(m8["H1"]["result"]["mean"], abs=1e-12)
    assert r["classes"][f"{rc.M8} vs {rc.DEMP}"] == {"b": 0, "b-copy": 40, "c": 0}


def test_the_fingerprints(rc):
    fp = rc.fingerprints()
    assert fp["check_v2_vs_v3"] == {"cells": 10, "argmax_and_ece_equal": 10}
    assert fp["paper_drl49_vs_paper_ablationM"]["all_figures_equal"] == 40
    assert fp["paper_drl49_vs_lstm_fixed"]["ece_differs"] == 40  # the paper grid's observers are other weights
    assert fp["lstm_vs_eval_first_200"]["equal"] == fp["lstm_vs_eval_first_200"]["runs"] == 30
    assert fp["paper_pirates"]["seeds_with_one_observer"] == fp["paper_pirates"]["seeds"] == 5


def test_combined_without_a_rerun_is_the_class_b_reading(rc):
    # no rerun: the combined reading of claim 2 is the committed class-b one (35 pairs), to the digit
    m1 = rc.m_ablation.m_method(rc.DEMP, 1)
    res = rc.combined({}, m1, rc.DEMP)
    one_folder = rc.effects()["m_ablation"]["comparisons"]["M2 - M1"]["one_folder"]
    assert res["pairs_committed_class_b"] == 35 and res["pairs_rerun"] == 0
    assert res["M2 - M1"]["n"] == one_folder["n"] == 35
    assert res["M2 - M1"]["mean"] == pytest.approx(one_folder["mean"], abs=1e-12)
    assert res["2. larger M maintains or improves"] == "not shown"
