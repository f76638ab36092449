"""``python -m dpp study compare``: paired differences of any two methods, checked against hand
computation (scipy's t quantile), with the pairing by observer weights and the cost columns."""

import csv
import json

import numpy as np
import pytest
from scipy import stats

from dpp.errors import DPPError
from dpp.studies import compare as cmp
from dpp.studies.learning_claims import runs_from_csv

FIELDS = ["method", "problem", "seed", "episodes", "p_true_1-50", "p_true_151-200", "p_true_351-400", "p_true_all",
          "cost_ratio", "steps_after_ldp", "observer_hash", "observer_weights_sha256"]
# (problem, seed) -> (A's P(G*) over 351-400, B's, A's cost ratio, B's cost ratio)
DATA = {("p1", 0): (0.20, 0.30, 1.20, 1.00), ("p1", 1): (0.25, 0.31, 1.25, 1.00), ("p1", 2): (0.10, 0.28, 1.22, 1.01),
        ("p2", 0): (0.40, 0.41, 1.10, 1.00), ("p2", 1): (0.35, 0.45, 1.12, 1.00), ("p2", 2): (0.30, 0.44, 1.15, 1.02)}


def _write(tmp_path, weights_b=None):
    path = tmp_path / "runs.csv"
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=FIELDS)
        w.writeheader()
        for (p, s), (pa, pb, ca, cb) in DATA.items():
            for m, pv, cv in (("A", pa, ca), ("B", pb, cb)):
                wh = f"w-{p}-{s}"
                if m == "B" and weights_b and (p, s) in weights_b:
                    wh = weights_b[(p, s)]
                w.writerow({"method": m, "problem": p, "seed": s, "episodes": 400, "p_true_1-50": pv + 0.1,
                            "p_true_151-200": pv, "p_true_351-400": pv, "p_true_all": pv, "cost_ratio": cv,
                            "steps_after_ldp": 3, "observer_hash": f"cfg-{p}-{s}", "observer_weights_sha256": wh})
    return path


def _t(d):
    d = np.asarray(d, dtype=float)
    half = stats.t.ppf(0.975, len(d) - 1) * d.std(ddof=1) / np.sqrt(len(d))
    return d.mean(), d.mean() - half, d.mean() + half


def test_by_run_and_by_problem_match_hand_computation(tmp_path):
    runs = runs_from_csv(_write(tmp_path))
    res = cmp.compare(runs, [("A", "B")], ("351-400",))
    e = res["pairs"][0]["windows"]["351-400"]
    diffs = [pa - pb for pa, pb, _, _ in DATA.values()]
    mean, lo, hi = _t(diffs)
    r = e["p_true"]["by_run"]
    assert r["n"] == 6 and r["mean"] == pytest.approx(mean) and r["ci_lo"] == pytest.approx(lo)
    assert r["ci_hi"] == pytest.approx(hi)
    per = [np.mean([DATA[(p, s)][0] - DATA[(p, s)][1] for s in range(3)]) for p in ("p1", "p2")]
    mean_p, lo_p, hi_p = _t(per)
    rp = e["p_true"]["by_problem"]
    assert rp["n"] == 2 and rp["mean"] == pytest.approx(mean_p) and rp["ci_lo"] == pytest.approx(lo_p)
    assert rp["per_problem"]["p1"] == pytest.approx(per[0])
    # every difference is negative: below by run; two problems give a wide interval that contains 0
    assert hi < 0 and e["verdict"] == "below" and e["by_problem_too"] is bool(hi_p < 0)
    c_mean, _, _ = _t([ca - cb for _, _, ca, cb in DATA.values()])
    assert res["pairs"][0]["cost_ratio_all"]["by_run"]["mean"] == pytest.approx(c_mean)
    assert res["cost_ratio_by_problem"]["A"]["p1"] == pytest.approx(np.mean([1.20, 1.25, 1.22]))
    assert res["pairing"]["n_by_weights"] == 6


def test_reversed_pair_flips_the_sign_and_the_side(tmp_path):
    runs = runs_from_csv(_write(tmp_path))
    a = cmp.compare(runs, [("A", "B")], ("351-400",))["pairs"][0]["windows"]["351-400"]
    b = cmp.compare(runs, [("B", "A")], ("351-400",))["pairs"][0]["windows"]["351-400"]
    assert b["p_true"]["by_run"]["mean"] == pytest.approx(-a["p_true"]["by_run"]["mean"])
    assert b["verdict"] == "above"


def test_mixed_observer_weights_are_refused_or_left_out(tmp_path):
    runs = runs_from_csv(_write(tmp_path, weights_b={("p2", 1): "other-weights"}))
    with pytest.raises(SystemExit, match="different weights"):
        cmp.compare(runs, [("A", "B")], ("351-400",))
    res = cmp.compare(runs, [("A", "B")], ("351-400",), allow_mixed=True)
    assert res["pairing"]["n_mixed"] == 1
    assert res["pairs"][0]["windows"]["351-400"]["p_true"]["by_run"]["n"] == 5


def test_bad_names_and_windows_say_what_is_known(tmp_path):
    runs = runs_from_csv(_write(tmp_path))
    with pytest.raises(DPPError, match="has no finished run.*A, B"):
        cmp.compare(runs, [("A", "C")], ("351-400",))
    with pytest.raises(DPPError, match="window"):
        cmp.compare(runs, [("A", "B")], ("300-400",))


def test_window_cost_ratio_reads_the_records(tmp_path):
    path = tmp_path / "run.jsonl"
    lines = [json.dumps({"type": "header"})]
    lines += [json.dumps({"type": "episode", "episode": k, "cost_ratio": 1.0 + k / 10}) for k in range(6)]
    path.write_text("\n".join(lines) + "\n")
    run = {"file": str(path), "cost_ratio": 9.9}
    assert cmp.window_cost_ratio(run, "2-3") == pytest.approx(np.mean([1.1, 1.2]))
    assert cmp.window_cost_ratio(run, "all") == 9.9
    assert cmp.window_cost_ratio(run, "5-7") is None
    assert cmp.window_cost_ratio({"file": None}, "1-2") is None


def test_cli_writes_markdown_and_json(tmp_path, capsys):
    src = _write(tmp_path)
    out = tmp_path / "out"
    assert cmp.main(["--runs", str(src), "--pair", "A,B", "--windows", "1-50,351-400", "--out", str(out)]) == 0
    text = (out / "compare.md").read_text()
    assert "| A | B | 351-400 |" in text and "below" in text
    data = json.loads((out / "compare.json").read_text())
    assert set(data["pairs"][0]["windows"]) == {"1-50", "351-400"}
    with pytest.raises(SystemExit):
        cmp.main(["--runs", str(src), "--pair", "A"])
