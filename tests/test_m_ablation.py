"""dpp/studies/m_ablation.py: the verdicts of the M ablation's rule on hand-made runs."""

import pytest

from dpp.studies import m_ablation as mab

BASE = mab.BASE


def _run(late, early=0.5, cpu=100.0):
    return {"p_true": {"1-50": early, "151-200": late, "351-400": late, "all": (late + early) / 2},
            "cost_ratio": 1.5, "steps_after_ldp": 30.0, "episodes": 400, "observer_hash": "h", "cpu_s": cpu,
            "file": None}


def _grid(late_by_method, cpu_by_method=None, seeds=5, early=0.5):
    runs = {}
    for s in range(seeds):
        jitter = 0.01 * ((s % 3) - 1)  # paired differences that vary a little between seeds
        for m, late in late_by_method.items():
            cpu = (cpu_by_method or {}).get(m, 100.0) + s
            runs[(m, "drl-13", s)] = _run(late + (jitter if m != "frozen" else 0.0) * (1 + len(m) % 3), early, cpu)
    return runs


def test_the_papers_claims_are_held_when_the_runs_say_so():
    late = {"frozen": 0.9, "naive:profile=adaptive": 0.8, BASE + ":M=1": 0.8, BASE: 0.6, BASE + ":M=4": 0.5,
            BASE + ":M=8": 0.7}
    cpu = {BASE + ":M=8": 300.0, BASE: 150.0}
    res = mab.ablation(_grid(late, cpu), BASE, [1, 2, 4, 8], "naive:profile=adaptive", "frozen")
    c = res["claims"]
    assert res["n_pairs"] == 5
    assert c["m1_naive"]["verdict"] == "held"                 # M1 - naive ~ 0, within +-0.05
    assert c["m1_degrades"]["verdict"] == "held"              # 0.8 late against 0.5 early
    assert c["larger_m_better"]["verdict"] == "held"          # 0.6, 0.5, 0.7 all below 0.8
    assert c["largest_deteriorates"]["best_intermediate"] == 4
    assert c["largest_deteriorates"]["verdict"] == "held"     # 0.7 above 0.5
    assert c["costlier"]["verdict"] == "held"
    assert res["means"]["M=4"]["351-400"] == pytest.approx(0.5, abs=0.02)
    md = mab.markdown(res, ["folder"])
    assert "*M = 1 approximates naive*" in md and md.count("**held**") == 5 and "| drl-13 |" in md


def test_the_claims_are_contradicted_when_the_runs_say_the_opposite():
    late = {"frozen": 0.9, "naive:profile=adaptive": 0.5, BASE + ":M=1": 0.8, BASE: 0.85, BASE + ":M=4": 0.9,
            BASE + ":M=8": 0.82}
    res = mab.ablation(_grid(late, {BASE + ":M=8": 50.0, BASE: 150.0}, early=0.9), BASE, [1, 2, 4, 8],
                       "naive:profile=adaptive", "frozen")
    c = res["claims"]
    assert c["m1_naive"]["verdict"] == "contradicted"         # 0.3 above naive, wholly outside the margin
    assert c["m1_degrades"]["verdict"] == "contradicted"      # 0.8 late below 0.9 early
    assert c["larger_m_better"]["verdict"] == "contradicted"  # M4 above M1
    assert c["largest_deteriorates"]["verdict"] == "contradicted"  # M8 below the best intermediate (M2)
    assert c["costlier"]["verdict"] == "contradicted"


def test_only_complete_pairs_count_and_the_equivalence_rule():
    late = {"frozen": 0.9, "naive:profile=adaptive": 0.8, BASE + ":M=1": 0.8, BASE: 0.6, BASE + ":M=4": 0.5,
            BASE + ":M=8": 0.7}
    runs = _grid(late)
    del runs[(BASE + ":M=8", "drl-13", 4)]                   # one run unfinished: its pair is dropped
    assert mab.ablation(runs, BASE, [1, 2, 4, 8], "naive:profile=adaptive", "frozen")["n_pairs"] == 4
    assert mab.equivalence_verdict({"mean": 0.0, "ci_lo": -0.04, "ci_hi": 0.04}, 0.05) == "held"
    assert mab.equivalence_verdict({"mean": 0.03, "ci_lo": -0.01, "ci_hi": 0.07}, 0.05) == "not shown"
    assert mab.equivalence_verdict({"mean": -0.1, "ci_lo": -0.12, "ci_hi": -0.06}, 0.05) == "contradicted"
    assert mab.m_method(BASE, 2) == BASE and mab.m_method(BASE, 8) == BASE + ":M=8"


def test_a_pair_whose_runs_faced_different_observers_is_refused():
    # runs of one (problem, seed) merged from two folders must share the pretrained observer
    late = {"frozen": 0.9, "naive:profile=adaptive": 0.8, BASE + ":M=1": 0.8, BASE: 0.6, BASE + ":M=4": 0.5,
            BASE + ":M=8": 0.7}
    runs = _grid(late)
    assert mab.ablation(runs, BASE, [1, 2, 4, 8], "naive:profile=adaptive", "frozen")["n_pairs"] == 5
    runs[(BASE + ":M=4", "drl-13", 2)]["observer_hash"] = "other"
    with pytest.raises(SystemExit, match="on drl-13 seed 2 faced different pretrained observers"):
        mab.ablation(runs, BASE, [1, 2, 4, 8], "naive:profile=adaptive", "frozen")


def test_main_writes_the_tables_the_figure_and_every_run_used(tmp_path):
    import csv
    import json

    late = {"frozen": 0.9, "naive:profile=adaptive": 0.8, BASE + ":M=1": 0.8, BASE: 0.6, BASE + ":M=4": 0.5,
            BASE + ":M=8": 0.7}
    index = {}
    for (m, p, s), r in _grid(late).items():
        index[f"{p}|{m}|{s}"] = {"status": "finished", "observer_hash": r["observer_hash"], "cpu_s": r["cpu_s"],
                                 "metrics": {"p_true": r["p_true"], "cost_ratio": r["cost_ratio"],
                                             "steps_after_ldp": r["steps_after_ldp"], "episodes": 400}}
    index["drl-13|" + BASE + ":M=8|9"] = {"status": "running"}  # an unfinished run is not read
    folder = tmp_path / "exp"
    folder.mkdir()
    (folder / "index.json").write_text(json.dumps({"runs": index}))
    out = tmp_path / "out"
    assert mab.main(["--experiment", str(folder), "--out", str(out)]) == 0
    for name in ("ablation.md", "ablation.json", "ablation_M.png", "runs.csv"):
        assert (out / name).is_file(), name
    rows = list(csv.DictReader((out / "runs.csv").open()))
    assert len(rows) == 6 * 5 and {r["observer_hash"] for r in rows} == {"h"}
    assert json.loads((out / "ablation.json").read_text())["n_pairs"] == 5


def test_the_cycle_length_follows_m_and_the_query_episode():
    assert mab.cycle_length(BASE) == 3                    # the adaptive profile's M = 2, plus the query episode
    assert mab.cycle_length(BASE + ":M=8") == 9
    assert mab.cycle_length("demp:M=4") == 4              # meta_query=block: no query episode
    assert mab.cycle_length("demp:profile=paper") == 2


def test_split_by_cycle_separates_the_theta0_episodes_by_hand():
    # cycle 3: episodes 0, 3, 6, ... walked with θ(0) (P = 0.9 here), the others adapted (P = 0.6)
    p = [0.9 if e % 3 == 0 else 0.6 for e in range(12)]
    d = mab.split_by_cycle(p, 3, first=3, last=12)      # episodes 3..11: θ(0) at 3, 6, 9
    assert d == {"theta0": pytest.approx(0.9), "adapted": pytest.approx(0.6), "share_theta0": pytest.approx(3 / 9)}
    assert mab.split_by_cycle(p, 3, first=4, last=6)["theta0"] is None


def test_main_refuses_a_pair_of_other_weights_or_lists_it_apart_when_asked(tmp_path):
    import json

    late = {"frozen": 0.9, "naive:profile=adaptive": 0.8, BASE + ":M=1": 0.8, BASE: 0.6, BASE + ":M=4": 0.5,
            BASE + ":M=8": 0.7}
    index = {}
    for (m, p, s), r in _grid(late).items():
        w = "other" if (m, s) == (BASE + ":M=4", 2) else f"w{s}"  # one folder pretrained elsewhere
        index[f"{p}|{m}|{s}"] = {"status": "finished", "observer_hash": r["observer_hash"], "cpu_s": r["cpu_s"],
                                 "observer_weights_sha256": w,
                                 "metrics": {"p_true": r["p_true"], "cost_ratio": r["cost_ratio"],
                                             "steps_after_ldp": r["steps_after_ldp"], "episodes": 400}}
    folder = tmp_path / "exp"
    folder.mkdir()
    (folder / "index.json").write_text(json.dumps({"runs": index}))
    with pytest.raises(SystemExit, match="drl-13 seed 2 faced observers with different weights"):
        mab.main(["--experiment", str(folder), "--out", str(tmp_path / "out")])
    assert mab.main(["--experiment", str(folder), "--allow-mixed-observers", "--out", str(tmp_path / "out")]) == 0
    res = json.loads((tmp_path / "out" / "ablation.json").read_text())
    assert res["n_pairs"] == 4 and res["pairing"]["n_mixed"] == 1 and res["pairing"]["n_by_weights"] == 4
    assert "left out of every interval" in (tmp_path / "out" / "ablation.md").read_text()
