"""dpp/studies/learning_claims.py: pairing by run, the verdict rule, refused pairs."""

import csv
import json
from pathlib import Path

import pytest

from dpp.studies import learning_claims as lc

FIELDS = ["problem", "method", "seed", "episodes", *[f"p_true_{w}" for w in lc.WINDOWS], "cost_ratio",
          "steps_after_ldp", "observer_hash"]


def _write(path: Path, rows: list[dict]) -> Path:
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, FIELDS)
        w.writeheader()
        w.writerows(rows)
    return path


def _row(method, seed, p, cost=1.0, ldp=10.0, h=None, problem="drl-13"):
    return {"problem": problem, "method": method, "seed": seed, "episodes": 400,
            **{f"p_true_{w}": p + (0.1 if w == "351-400" else 0.0) for w in lc.WINDOWS},
            "cost_ratio": cost, "steps_after_ldp": ldp, "observer_hash": h or f"h{seed}"}


def test_a_difference_in_the_claimed_direction_is_held_and_the_other_way_contradicted(tmp_path):
    rows = []
    for s in range(5):
        noise = 0.01 * (s - 2)
        rows += [_row("demp", s, 0.3 + noise, cost=1.5, ldp=5.0 + s), _row("honest", s, 0.6 + noise / 2, cost=1.0, ldp=8.0 + s)]
    f = _write(tmp_path / "runs.csv", rows)
    assert lc.main(["--runs", str(f), "--demp", "demp", "--out", str(tmp_path / "o")]) == 0
    res = json.loads((tmp_path / "o" / "claims.json").read_text())
    demp = res["claims"]["demp"]
    assert demp["lowest"]["verdict"] == "held"  # 0.3 below honest in every window, every seed
    assert demp["costlier"]["verdict"] == "held" and demp["ldp"]["verdict"] == "held"
    low = demp["lowest"]["results"][0]
    assert low["runs"] == 5 and low["mean"] == pytest.approx(-0.3, abs=1e-9) and low["ci_hi"] < 0
    # honest's 351-400 window is 0.1 above its 1-50 in every run: it degrades
    assert res["claims"]["static"]["degrade"]["verdict"] == "held"
    rows = [dict(r, cost_ratio=0.5) if r["method"] == "demp" else r for r in rows]
    f = _write(tmp_path / "runs2.csv", rows)
    lc.main(["--runs", str(f), "--demp", "demp", "--out", str(tmp_path / "o2")])
    res = json.loads((tmp_path / "o2" / "claims.json").read_text())
    assert res["claims"]["demp"]["costlier"]["verdict"] == "contradicted"


def test_noise_alone_is_not_shown_and_unpaired_runs_are_left_out(tmp_path):
    rows = [_row("demp", s, 0.5 + (0.05 if s % 2 else -0.05)) for s in range(4)]
    rows += [_row("honest", s, 0.5) for s in range(4)] + [_row("honest", 9, 0.1)]  # seed 9: honest only
    f = _write(tmp_path / "runs.csv", rows)
    lc.main(["--runs", str(f), "--demp", "demp", "--out", str(tmp_path / "o")])
    res = json.loads((tmp_path / "o" / "claims.json").read_text())
    low = res["claims"]["demp"]["lowest"]
    assert low["verdict"] == "not shown" and low["results"][0]["runs"] == 4


def test_runs_behind_different_observers_are_refused(tmp_path):
    rows = [_row("demp", 0, 0.3, h="aaa"), _row("honest", 0, 0.6, h="bbb")]
    f = _write(tmp_path / "runs.csv", rows)
    with pytest.raises(SystemExit, match="different pretrained observers"):
        lc.main(["--runs", str(f), "--demp", "demp", "--out", str(tmp_path / "o")])


# -- pairing by the observer's weights (issue 31) ------------------------------------------------------
def _rows_with_weights(weights):
    """demp and honest on seeds 0..4; ``weights[(method, seed)]`` their observer_weights_sha256 (absent: unknown)."""
    rows = []
    for s in range(5):
        for m, p in (("demp", 0.3), ("honest", 0.6)):
            rows.append({**_row(m, s, p + 0.01 * s), "observer_weights_sha256": weights.get((m, s), "")})
    return rows


def _write_w(path: Path, rows: list[dict]) -> Path:
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, FIELDS + ["observer_weights_sha256"])
        w.writeheader()
        w.writerows(rows)
    return path


def test_pairs_by_equal_weights_and_says_which_are_paired_by_configuration_only(tmp_path):
    weights = {(m, s): f"w{s}" for m in ("demp", "honest") for s in range(3)}  # seeds 3, 4: recorded before
    f = _write_w(tmp_path / "runs.csv", _rows_with_weights(weights))
    assert lc.main(["--runs", str(f), "--demp", "demp", "--out", str(tmp_path / "o")]) == 0
    res = json.loads((tmp_path / "o" / "claims.json").read_text())
    assert res["pairing"]["n_by_weights"] == 3 and res["pairing"]["n_by_configuration_only"] == 2
    assert res["pairing"]["n_mixed"] == 0
    low = res["claims"]["demp"]["lowest"]["results"][0]
    assert low["runs"] == 5 and low["paired_by_configuration_only"] == 2
    md = (tmp_path / "o" / "claims.md").read_text()
    assert "2 are paired by configuration only" in md
    rows = list(csv.DictReader((tmp_path / "o" / "runs.csv").open()))
    assert {r["observer_weights_sha256"] for r in rows} == {"w0", "w1", "w2", ""}


def test_a_pair_whose_observers_have_other_weights_is_refused_or_listed_apart(tmp_path):
    weights = {(m, s): f"w{s}" for m in ("demp", "honest") for s in range(5)}
    weights[("honest", 3)] = "elsewhere"  # same configuration key, other weights (another machine)
    f = _write_w(tmp_path / "runs.csv", _rows_with_weights(weights))
    with pytest.raises(SystemExit) as e:
        lc.main(["--runs", str(f), "--demp", "demp", "--out", str(tmp_path / "o")])
    msg = str(e.value)
    assert "drl-13 seed 3" in msg and "w3" in msg and "elsewhere" in msg and "demp (" in msg and "honest (" in msg
    assert "--allow-mixed-observers" in msg
    assert lc.main(["--runs", str(f), "--demp", "demp", "--allow-mixed-observers", "--out", str(tmp_path / "o")]) == 0
    res = json.loads((tmp_path / "o" / "claims.json").read_text())
    assert res["pairing"]["n_mixed"] == 1 and res["pairing"]["mixed"][0]["weights"] == {"demp": "w3", "honest": "elsewhere"}
    assert res["claims"]["demp"]["lowest"]["results"][0]["runs"] == 4  # left out of every interval
    assert "1 faced different weights and are left out" in (tmp_path / "o" / "claims.md").read_text()
    runs = lc.runs_from_csv(f)
    with pytest.raises(SystemExit, match="observer_weights_sha256 w3 vs elsewhere"):  # paired alone refuses too
        lc.paired(runs, "demp", "honest", lambda r: r["p_true"]["all"])
