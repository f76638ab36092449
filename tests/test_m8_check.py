"""dpp/studies/m8_check.py: the verdicts of the M = 8 hypotheses on hand-made runs and records."""

import json
from pathlib import Path

import pytest

from dpp.studies import m8_check as m8

BASE = "demp:profile=adaptive:meta_query=next"
LARGE = BASE + ":M=8"


def _records(path: Path, cycle: int, p_theta0: float, p_adapted: float, jitter: float) -> None:
    # a stand-in record file: the tests patch m8.read_records with _fake_read, which expands it per episode
    path.write_text(json.dumps({"cycle": cycle, "p0": p_theta0, "pa": p_adapted, "j": jitter}))


class _Rec:
    def __init__(self, p):
        self.p_true = p


def _fake_read(path):
    d = json.loads(Path(path).read_text())
    return None, [_Rec((d["p0"] if e % d["cycle"] == 0 else d["pa"]) + d["j"]) for e in range(400)]


def _runs(tmp_path, late, p0, pa, seeds=5):
    runs = {}
    for s in range(seeds):
        j = 0.01 * ((s % 3) - 1)
        for m, v in late.items():
            f = None
            if m in (BASE, LARGE):
                f = tmp_path / f"{m.replace(':', '_')}-{s}.json"
                _records(f, 9 if m == LARGE else 3, p0[m], pa[m], j * (2 if m == LARGE else 1))
            runs[(m, "drl-29", s)] = {"p_true": {"1-50": v + j, "151-200": v + j, "351-400": v + j * (1 + len(m) % 3)},
                                      "cost_ratio": 1.5, "observer_hash": "h", "file": str(f) if f else None}
    return runs


def test_the_hypotheses_held_when_the_runs_say_so(tmp_path, monkeypatch):
    monkeypatch.setattr(m8, "read_records", _fake_read)
    late = {"frozen": 0.94, "naive:profile=adaptive": 0.85, BASE: 0.80, LARGE: 0.76}
    res = m8.check(_runs(tmp_path, late, {BASE: 0.90, LARGE: 0.85}, {BASE: 0.75, LARGE: 0.75}),
                   LARGE, BASE, "naive:profile=adaptive", "frozen")
    assert res["n_pairs"] == 5
    assert res["H1"]["verdict"] == "held" and res["H2"]["verdict"] == "held"
    assert res["H3"]["adapted_verdict"] == "held" and res["H3"]["theta0_verdict"] == "held"
    assert res["H3"]["adapted"]["mean"] == pytest.approx(0.0, abs=0.02)


def test_the_hypotheses_contradicted_when_the_runs_say_the_opposite(tmp_path, monkeypatch):
    monkeypatch.setattr(m8, "read_records", _fake_read)
    late = {"frozen": 0.94, "naive:profile=adaptive": 0.70, BASE: 0.75, LARGE: 0.85}
    res = m8.check(_runs(tmp_path, late, {BASE: 0.70, LARGE: 0.80}, {BASE: 0.75, LARGE: 0.90}),
                   LARGE, BASE, "naive:profile=adaptive", "frozen")
    assert res["H1"]["verdict"] == "contradicted" and res["H2"]["verdict"] == "contradicted"
    assert res["H3"]["adapted_verdict"] == "contradicted"        # adapted episodes 0.15 apart
    assert res["H3"]["theta0_verdict"] == "contradicted"         # θ(0) episodes recognised less


def test_a_pair_without_every_method_is_left_out(tmp_path, monkeypatch):
    monkeypatch.setattr(m8, "read_records", _fake_read)
    late = {"frozen": 0.94, "naive:profile=adaptive": 0.85, BASE: 0.80, LARGE: 0.76}
    runs = _runs(tmp_path, late, {BASE: 0.9, LARGE: 0.85}, {BASE: 0.75, LARGE: 0.75})
    del runs[(LARGE, "drl-29", 0)]
    assert m8.check(runs, LARGE, BASE, "naive:profile=adaptive", "frozen")["n_pairs"] == 4


def test_pairs_of_other_weights_are_refused_by_the_hypotheses_and_left_out_by_pair_by_observer(tmp_path, monkeypatch):
    from dpp.studies.learning_claims import pair_by_observer

    monkeypatch.setattr(m8, "read_records", _fake_read)
    late = {"frozen": 0.94, "naive:profile=adaptive": 0.85, BASE: 0.80, LARGE: 0.76}
    runs = _runs(tmp_path, late, {BASE: 0.9, LARGE: 0.85}, {BASE: 0.75, LARGE: 0.75})
    for (m, p, s), r in runs.items():
        r["observer_weights_sha256"] = "elsewhere" if (m, s) == (LARGE, 1) else f"w{s}"
        r["source"] = "folder-b" if (m, s) == (LARGE, 1) else "folder-a"
    with pytest.raises(SystemExit, match="different weights"):
        m8.check(runs, LARGE, BASE, "naive:profile=adaptive", "frozen")
    with pytest.raises(SystemExit, match=r"drl-29 seed 1 .*elsewhere in .*folder-b"):
        pair_by_observer(runs)
    kept, pairing = pair_by_observer(runs, allow_mixed=True)
    assert pairing["n_mixed"] == 1 and pairing["mixed"][0]["seed"] == 1
    res = m8.check(kept, LARGE, BASE, "naive:profile=adaptive", "frozen")
    assert res["n_pairs"] == 4 and res["H3"]["pairs"] == 4
