"""The calibration of the pirate rules (dpp.game.pirate_calibration): φ½, pooling, the criterion of
results/pirates/CRITERION.md and the correlation with the last deceptive point, by hand and against numpy."""

from __future__ import annotations

import numpy as np
import pytest

from dpp.errors import DPPError
from dpp.stats import wilson_interval
from dpp.game.pirate_calibration import (
    calibration_rows,
    choose_rule,
    format_calibration,
    format_ldp_correlation,
    ldp_correlation,
    paired_capture_difference,
    phi_half,
    pooled_capture,
)


def test_phi_half_by_hand():
    # r = (told - 0.2) / 0.8: 1, 0.75, 0.25, 0 at φ = 0, 0.25, 0.5, 1; r = ½ at φ = 0.25 + 0.25 · (0.25 / 0.5)
    assert phi_half({0.0: 1.0, 0.25: 0.8, 0.5: 0.4, 1.0: 0.2}, 1.0, 0.2) == pytest.approx(0.375)
    # the first crossing counts, not a later one
    assert phi_half({0.0: 1.0, 0.2: 0.2, 0.4: 1.0, 1.0: 0.2}, 1.0, 0.2) == pytest.approx(0.1)
    assert phi_half({0.0: 0.3, 1.0: 0.3}, 0.3, 0.3) is None  # no resolution
    assert phi_half({0.0: 0.5, 1.0: 0.5}, 1.0, 0.0) == 0.0  # already at ½ at φ = 0
    assert phi_half({0.0: 1.0, 1.0: 0.9}, 1.0, 0.0) == 1.0  # never falls to ½


def _result(trials, captured, omni, blind, told=None, per_trial=None):
    d = {"trials": trials, "captured": captured, "reference_captured": {"omniscient": omni, "blind": blind}}
    if told is not None:
        d["told_captured"] = told
    if per_trial is not None:
        d["per_trial"] = per_trial
    return d


def _pirates():
    """Two methods, two seeds, checkpoints 1 and 2, rules a (the studies' own) and b."""
    def study(seed, shift):
        pt = {"captured": "1100", "omniscient": "1111", "blind": "0100", "moves": [10, 10, 12, 12],
              "ldp": [1 + shift, 2, 8, 9], "steps_after_ldp": [9 - shift, 8, 4, 3]}
        res = {n: _result(4, 2, 4, 1, {"0": 4, "0.5": 2, "1": 1}, pt) for n in ("1", "2")}
        by_b = {n: {**_result(4, 1, 3, 0, {"0": 3, "0.5": 1, "1": 0}), "per_trial": {"captured": "0001"}}
                for n in ("1", "2")}
        return {"results": res, "pirate_rule": "a", "by_rule": {"a": res, "b": by_b}}
    return {"rule": "a", "interactions": [1, 2],
            "results": {"honest": {"0": study(0, 0), "1": study(1, 1)}, "am": {"0": study(0, 0)}}}


def test_calibration_rows_pool_seeds_and_checkpoints():
    rows = calibration_rows(_pirates(), rules=["a", "b"])
    h = next(r for r in rows if r["rule"] == "a" and r["method"] == "honest")
    assert h["trials"] == 16  # 2 seeds × 2 checkpoints × 4 trials
    assert h["observer"] == pytest.approx((0.5, *wilson_interval(8, 16)))
    assert h["omniscient"][0] == 1.0 and h["blind"][0] == 0.25
    assert h["told"] == {0.0: 1.0, 0.5: 0.5, 1.0: 0.25}
    # r = (told - 0.25) / 0.75: 1, 1/3, 0 at φ = 0, 0.5, 1; ½ at 0.5 · (1 - ½) / (1 - 1/3)
    assert h["phi_half"] == pytest.approx(0.375)
    b = next(r for r in rows if r["rule"] == "b" and r["method"] == "am")
    assert b["trials"] == 8 and b["omniscient"][0] == 0.75 and b["blind"][0] == 0.0
    pooled = pooled_capture(_pirates(), "b")
    assert pooled["am"][1]["observer"][0] == 0.25 and pooled["am"][2]["omniscient"][0] == 0.75
    with pytest.raises(DPPError, match="calibrate"):
        calibration_rows({"results": {"x": {"0": {"identity": {"method": "x"}}}}})


def _row(rule, method, omni, blind, phi):
    return {"rule": rule, "method": method, "trials": 100, "observer": (0.5, 0.4, 0.6), "omniscient": (omni, 0, 1),
            "blind": (blind, 0, 1), "told": {0.0: omni, 1.0: blind}, "phi_half": phi}


def test_the_criterion_by_hand():
    rows = [
        _row("weak", "honest", 0.80, 0.20, 0.50), _row("weak", "am", 1.0, 0.20, 0.6),            # A1 fails
        _row("placed", "honest", 1.0, 0.20, 0.50), _row("placed", "am", 1.0, 0.30, 0.6),          # A2 fails (0.30 > 0.25)
        _row("late", "honest", 1.0, 0.20, 0.70), _row("late", "am", 1.0, 0.20, 0.8),              # A3 fails
        _row("reach-75", "honest", 1.0, 0.20, 0.56), _row("reach-75", "am", 1.0, 0.20, 0.7),
        _row("reach-50-r1", "honest", 1.0, 0.25, 0.50), _row("reach-50-r1", "am", 1.0, 0.2, 0.6),
        _row("reach-25", "honest", 1.0, 0.20, 0.40), _row("reach-25", "am", 1.0, 0.2, 0.6),
    ]
    c = choose_rule(rows, n_goals=5)
    v = c["rules"]
    assert (v["weak"]["A1"], v["placed"]["A2"], v["late"]["A3"]) == (False, False, False)
    assert not any(v[r]["admissible"] for r in ("weak", "placed", "late"))
    assert v["placed"]["max_blind"] == (0.30, "am") and v["weak"]["min_omniscient"] == (0.80, "honest")
    # best |φ½ - ½|: reach-50-r1 (0); tied within 0.05: reach-75 (0.06 is not within 0.05 of 0: out)
    assert c["chosen"] == "reach-50-r1" and c["tied"] == ["reach-50-r1"]
    rows2 = [r if r["rule"] != "reach-75" else {**r, "phi_half": 0.54 if r["method"] == "honest" else 0.7} for r in rows
             if r["rule"] not in ("weak", "placed", "late")]
    c = choose_rule(rows2, n_goals=5)
    # now reach-75 (0.04) ties with reach-50-r1 (0.00): no radius beats a radius
    assert set(c["tied"]) == {"reach-50-r1", "reach-75"} and c["chosen"] == "reach-75"
    assert c["rules"]["reach-25"]["admissible"]  # admissible, but φ½ 0.40 is 0.1 from ½
    bad = choose_rule([_row("anywhere", "honest", 0.8, 0.2, 0.5), _row("en-route", "honest", 1.0, 0.5, 0.5),
                       _row("no-closer", "honest", 1.0, 0.2, 0.9)], n_goals=5)
    assert bad["chosen"] is None and "no-head-start" in bad["reason"]
    v = bad["rules"]
    assert (v["anywhere"]["A1"], v["anywhere"]["A2"], v["anywhere"]["A3"]) == (False, True, True)
    assert (v["en-route"]["A1"], v["en-route"]["A2"]) == (True, False)
    assert v["no-closer"]["A3"] is False and v["no-closer"]["min_omniscient"] == (1.0, "honest")
    md = format_calibration(rows2, c)
    assert "| reach-75 | honest |" in md and "Chosen: reach-75" in md


def test_ldp_correlation_matches_numpy():
    p = _pirates()
    corr = ldp_correlation(p, n_resamples=200)
    cap = np.array([1, 1, 0, 0] * 4, dtype=float)
    ldp = np.array([1, 2, 8, 9] * 2 + [2, 2, 8, 9] * 2, dtype=float)
    r, lo, hi = corr["honest"]["ldp_step"]
    assert r == pytest.approx(np.corrcoef(cap, ldp)[0, 1]) and lo <= r <= hi
    assert corr["honest"]["trials"] == 16 and corr["honest"]["mean_moves"] == 11.0
    # rule b's captures come from the calibration: "0001" against the same walks
    cb = ldp_correlation(p, "b", n_resamples=50)
    assert cb["am"]["steps_after_ldp"][0] == pytest.approx(np.corrcoef([0, 0, 0, 1] * 2, [9, 8, 4, 3] * 2)[0, 1])
    assert "| am | 8 |" in format_ldp_correlation(cb)


def test_paired_capture_difference_by_hand():
    from scipy import stats

    p = _pirates()
    # the same studies for both methods: every pair differs by 0
    assert paired_capture_difference(p, "honest", "honest") == {1: (0.0, 0.0, 0.0, 8), 2: (0.0, 0.0, 0.0, 8)}
    # am has seed 0 only: paired with honest's seed 0; under rule b after 1 interaction am captures
    # "0111" where honest captures "0001"
    import copy

    p = copy.deepcopy(p)
    p["results"]["am"]["0"]["by_rule"]["b"]["1"]["per_trial"]["captured"] = "0111"
    d = paired_capture_difference(p, "am", "honest", rule="b")
    diff = np.array([0, 1, 1, 1]) - np.array([0, 0, 0, 1])
    half = stats.t.ppf(0.975, 3) * diff.std(ddof=1) / 2
    assert d[1] == pytest.approx((diff.mean(), diff.mean() - half, diff.mean() + half, 4))
