"""``python -m dpp study family_matrix`` (issue 30 item 3): the agent × observer-family matrix from hand-made
experiment folders and ``runs.csv`` files, the claim's verdict by its rule (held / not held / incomplete),
the refusal of runs that faced different observers, the figure, and one tiny real grid."""

import csv
import json
import re
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import t as student_t

from dpp.studies import family_matrix as fm

ENS, DEMP = "anticipate:surrogate=ensemble", "demp:profile=adaptive:meta_query=next"
WINDOWS = ("1-50", "151-200", "351-400", "all")


def _entry(p: float, cost: float, weights: str | None, obs_hash: str = "cfg") -> dict:
    return {"status": "finished", "file": None, "cpu_s": 1.0, "observer_hash": obs_hash,
            "observer_weights_sha256": weights,
            "metrics": {"p_true": {w: p for w in WINDOWS}, "cost_ratio": cost, "steps_after_ldp": 10.0,
                        "episodes": 400}}


def _folder(root: Path, fam: str, runs: dict, observer: str | None = None) -> Path:
    """An experiment folder ``root/fam`` with ``runs`` ``{(method, problem, seed): (p351, cost[, weights])}``."""
    d = root / fam
    d.mkdir(parents=True, exist_ok=True)
    index = {}
    for (m, p, s), v in runs.items():
        weights = v[2] if len(v) > 2 else f"w-{fam}-{p}-{s}"  # one observer per (problem, seed)
        index[f"{p}|{m}|{s}"] = _entry(v[0], v[1], weights)
    (d / "index.json").write_text(json.dumps({"runs": index}))
    (d / "experiment.json").write_text(json.dumps({"config": {"observer": observer or fam}}))
    return d


def _claim_runs(delta, dcost, seeds=(0, 1, 2), problems=("drl-13",), extra=True) -> dict:
    """DeMP at 0.5 (+0.01 per seed), the ensemble ``delta[s]`` from it; costs 1.3 and 1.3 + ``dcost[s]``."""
    runs = {}
    for p in problems:
        for i, s in enumerate(seeds):
            base = 0.5 + 0.01 * s
            runs[(DEMP, p, s)] = (base, 1.3)
            runs[(ENS, p, s)] = (base + delta[i], 1.3 + dcost[i])
            if extra:
                runs[("frozen", p, s)] = (0.9, 1.25)
    return runs


HELD = ([-0.15, -0.14, -0.16], [-0.10, -0.09, -0.11])


def _all_families(root: Path, per_family: dict | None = None) -> None:
    for fam in fm.FAMILY_ORDER:
        delta, dcost = (per_family or {}).get(fam, HELD)
        runs = _claim_runs(delta, dcost)
        runs[(f"anticipate:surrogate={fam}", "drl-13", 0)] = (0.3, 1.4)
        _folder(root, fam, runs)


def test_the_module_docstring_states_the_rule_as_implemented():
    norm = lambda s: re.sub(r"\s+", " ", s)  # noqa: E731
    assert norm(fm.RULE) in norm(fm.__doc__)
    plan = (Path(__file__).resolve().parents[1] / "results" / "families" / "PLAN.md").read_text(encoding="utf-8")
    assert fm.RULE in plan  # the plan quotes the rule word for word
    assert fm.FAMILY_ORDER == ("lstm", "memory", "transformer", "gru")
    assert [fm.row_of(fm.method_of(r, q)) for q in (False, True) for r in fm.ROWS] == list(fm.ROWS) * 2


def test_the_matrix_cells_and_the_paired_difference_by_hand(tmp_path):
    _all_families(tmp_path)
    res = fm.report(tmp_path, {}, {}, suite="drl-13")
    c = res["cells"]
    # frozen: 0.9 on every seed; DeMP 0.50, 0.51, 0.52; the matched surrogate one run of 0.3
    assert c["frozen"]["gru"]["p_true"] == pytest.approx(0.9) and c["frozen"]["gru"]["n"] == 3
    assert c["demp"]["lstm"]["p_true"] == pytest.approx(0.51) and c["demp"]["lstm"]["cost_ratio"] == pytest.approx(1.3)
    assert c["memory"]["memory"]["matched"] and not c["memory"]["lstm"]["matched"]
    assert c["matched"]["transformer"]["p_true"] == pytest.approx(0.3) and c["matched"]["transformer"]["n"] == 1
    assert c["naive"]["lstm"]["n"] == 0 and c["gru"]["lstm"]["n"] == 0  # missing cells
    # Δ = ensemble − DeMP = −0.15, −0.14, −0.16: mean −0.15, s = 0.01, t(0.975, 2) s / √3
    d = res["differences"]["lstm"]["windows"]["351-400"]["p_true"]["by_run"]
    half = student_t.ppf(0.975, 2) * 0.01 / np.sqrt(3)
    assert d["n"] == 3 and d["mean"] == pytest.approx(-0.15)
    assert (d["ci_lo"], d["ci_hi"]) == (pytest.approx(-0.15 - half), pytest.approx(-0.15 + half))
    cost = res["differences"]["lstm"]["cost_ratio_all"]["by_run"]
    assert cost["mean"] == pytest.approx(-0.10) and cost["ci_hi"] == pytest.approx(-0.10 + half)
    # every other agent − DeMP, reported: frozen 0.9 − (0.50, 0.51, 0.52) = 0.39 (s = 0.01); the ensemble's = Δ
    v = res["versus_demp"]
    assert v["frozen"]["gru"]["windows"]["351-400"]["p_true"]["by_run"]["mean"] == pytest.approx(0.39)
    assert v["ensemble"]["lstm"]["windows"]["351-400"]["p_true"]["by_run"] == d and "demp" not in v
    assert "naive" not in v and v["transformer"]["transformer"]["windows"]["351-400"]["p_true"]["by_run"]["n"] == 1
    md = (tmp_path / "matrix.md").read_text()
    assert "| frozen | 0.900 · 1.250 (3) |" in md
    assert f"| frozen | +0.390 [{0.39 - half:+.3f}, {0.39 + half:+.3f}] (n = 3) · -0.050 |" in md
    assert "**0.300 · 1.400 (1)**" in md and "Missing cells" in md and "naive (adaptive) × lstm" in md
    assert "**Verdict: held**" in md and fm.RULE in md
    saved = json.loads((tmp_path / "matrix.json").read_text())
    assert saved["verdict"] == "held" and saved["cells"]["demp"]["lstm"]["n"] == 3
    png = (tmp_path / "matrix.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 5000
    # the runs read, one file per family, read back as the same runs
    again = fm.report(tmp_path / "again", {}, {f: [tmp_path / f"runs-{f}.csv"] for f in fm.FAMILY_ORDER}, suite="drl-13")
    assert again["cells"] == res["cells"] and again["verdict"] == "held"


@pytest.mark.parametrize("fam,delta,dcost,fails", [
    ("gru", [-0.08, -0.07, -0.09], HELD[1], "p_true_part"),       # below 0 but not 0.1 below
    ("memory", HELD[0], [0.06, 0.07, 0.05], "cost_part"),         # costlier by more than the margin
    ("transformer", HELD[0], [0.0, 0.08, 0.04], "cost_part"),     # not shown within +0.05: upper end 0.14
    ("lstm", [-0.30, 0.05, -0.20], HELD[1], "p_true_part"),       # mean −0.15 but the interval contains 0
])
def test_one_failing_part_of_one_family_is_not_held(tmp_path, fam, delta, dcost, fails):
    _all_families(tmp_path, {fam: (delta, dcost)})
    res = fm.report(tmp_path, {}, {}, suite="drl-13")
    assert res["verdict"] == "not held"
    assert res["rule"][fam][fails] is False and not res["rule"][fam]["holds"]
    assert all(res["rule"][f]["holds"] for f in fm.FAMILY_ORDER if f != fam)
    assert f"- {fam}: P(G*) part {'fails' if fails == 'p_true_part' else 'passes'}" in (tmp_path / "matrix.md").read_text()


def test_at_least_0_1_below_is_read_on_the_mean(tmp_path):
    # Δ = −0.148, −0.12, −0.092: mean −0.12 ≤ −0.1, the interval's upper end about −0.05 (< 0, above −0.1)
    _all_families(tmp_path, {"gru": ([-0.148, -0.12, -0.092], HELD[1])})
    res = fm.report(tmp_path, {}, {}, suite="drl-13")
    d = res["differences"]["gru"]["windows"]["351-400"]["p_true"]["by_run"]
    assert d["mean"] == pytest.approx(-0.12) and -0.1 < d["ci_hi"] < 0
    assert res["rule"]["gru"]["p_true_part"] and res["verdict"] == "held"


def test_incomplete_unless_every_family_has_three_seeds_on_every_problem(tmp_path):
    _all_families(tmp_path)
    # gru: seed 2 of the ensemble not finished -> 2 seeds with both agents
    gru = json.loads((tmp_path / "gru" / "index.json").read_text())
    del gru["runs"][f"drl-13|{ENS}|2"]
    (tmp_path / "gru" / "index.json").write_text(json.dumps(gru))
    res = fm.report(tmp_path, {}, {}, suite="drl-13")
    assert res["verdict"] == "incomplete" and not res["rule"]["gru"]["complete"]
    assert res["seeds"]["gru"] == {"drl-13": [0, 1]} and res["rule"]["lstm"]["complete"]
    assert "(incomplete)" in (tmp_path / "matrix.md").read_text()
    # a family with no folder at all, and a suite of 8 problems with one run
    (tmp_path / "gru" / "index.json").unlink()
    res = fm.report(tmp_path, {}, {}, suite="drl-13")
    assert res["verdict"] == "incomplete" and res["differences"]["gru"] is None and res["cells"]["demp"]["gru"]["n"] == 0
    assert fm.report(tmp_path, {}, {}, suite="drl-49")["verdict"] == "incomplete"
    # a failing family does not make an incomplete matrix "not held"
    _all_families(tmp_path, {"lstm": (HELD[0], [0.1, 0.1, 0.1])})
    (tmp_path / "gru" / "index.json").unlink()
    res = fm.report(tmp_path, {}, {}, suite="drl-13")
    assert res["verdict"] == "incomplete" and res["rule"]["lstm"]["cost_part"] is False
    # another window: the rule is not judged
    _all_families(tmp_path)
    assert fm.report(tmp_path, {}, {}, suite="drl-13", window="all")["verdict"] == "not judged"


def test_runs_of_one_family_that_faced_different_weights_are_refused(tmp_path):
    _all_families(tmp_path)
    runs = _claim_runs(*HELD)
    runs[(ENS, "drl-13", 1)] = (0.4, 1.2, "other-weights")  # pretrained elsewhere
    _folder(tmp_path, "memory", runs)
    with pytest.raises(SystemExit, match=r"observer family memory: .*drl-13 seed 1.*different weights"):
        fm.report(tmp_path, {}, {}, suite="drl-13")
    res = fm.report(tmp_path, {}, {}, suite="drl-13", allow_mixed=True)
    assert res["pairing"]["memory"]["n_mixed"] == 1 and res["seeds"]["memory"] == {"drl-13": [0, 2]}
    assert res["verdict"] == "incomplete" and "left out: drl-13 seed 1" in (tmp_path / "matrix.md").read_text()


def _csv(path: Path, runs: dict, obs_hash) -> Path:
    cols = ["method", "problem", "seed", "episodes", *[f"p_true_{w}" for w in WINDOWS], "cost_ratio",
            "steps_after_ldp", "observer_hash", "cpu_s", "source"]
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for (m, p, s), v in runs.items():
            w.writerow([m, p, s, 400, *[v[0]] * 4, v[1], 10.0, obs_hash(p, s), 1.0, "old"])
    return path


def test_reused_lstm_runs_pair_by_configuration_and_are_checked(tmp_path):
    _all_families(tmp_path)
    old = {k: v for k, v in _claim_runs(*HELD).items() if k[0] != ENS}
    old[("am", "drl-13", 0)] = (0.99, 1.4)  # another method of the old grid: not a row, ignored
    new = {k: v for k, v in _claim_runs(*HELD).items() if k[0] == ENS}
    _folder(tmp_path, "lstm", new)
    lstm = json.loads((tmp_path / "lstm" / "index.json").read_text())
    for rid, e in lstm["runs"].items():
        e["observer_hash"] = f"cfg-{rid.split('|')[2]}"
    (tmp_path / "lstm" / "index.json").write_text(json.dumps(lstm))
    good = _csv(tmp_path / "old.csv", old, lambda p, s: f"cfg-{s}")
    res = fm.report(tmp_path, {}, {"lstm": [good]}, suite="drl-13")
    assert res["pairing"]["lstm"]["n_by_configuration_only"] == 3 and res["verdict"] == "held"
    assert res["cells"]["frozen"]["lstm"]["n"] == 3 and "3 by its configuration only" in (tmp_path / "matrix.md").read_text()
    # the seeds every folder ran, where the reused file has more
    more = _csv(tmp_path / "more.csv", {**old, **{(m, p, 3): v for (m, p, _), v in old.items()}}, lambda p, s: f"cfg-{s}")
    assert fm.report(tmp_path, {}, {"lstm": [more]}, suite="drl-13")["cells"]["frozen"]["lstm"]["n"] == 4
    assert fm.report(tmp_path, {}, {"lstm": [more]}, suite="drl-13", seeds=[0, 1, 2])["cells"]["frozen"]["lstm"]["n"] == 3
    bad = _csv(tmp_path / "bad.csv", old, lambda p, s: "another-configuration")
    with pytest.raises(SystemExit, match="different pretrained observers"):
        fm.report(tmp_path, {}, {"lstm": [bad]}, suite="drl-13")
    # a reused run of an agent outside the claim, behind another observer configuration: refused too
    odd = _csv(tmp_path / "odd.csv", old, lambda p, s: f"cfg-{s}")
    text = odd.read_text().replace("frozen,drl-13,1,400,0.9,0.9,0.9,0.9,1.25,10.0,cfg-1", "frozen,drl-13,1,400,0.9,0.9,0.9,0.9,1.25,10.0,cfg-x")
    assert text != odd.read_text()
    odd.write_text(text)
    with pytest.raises(SystemExit, match=r"observer family lstm: the runs of drl-13 seed 1 .*cfg-x in frozen"):
        fm.report(tmp_path, {}, {"lstm": [odd]}, suite="drl-13")


def test_baselines_spelled_with_their_default_budget_are_the_rows_agents(tmp_path):
    """The frontier study's budget-2 runs (``frozen:budget=2``, settings in any order) are the matrix's
    baselines, keyed by the row's own spelling so that they pair by weights with the folder's agents; a
    learner at another budget or with other settings, and the anticipating agent at budget 2 (its default
    budget is AM's cost ratio), are not."""
    _all_families(tmp_path)
    weights = lambda p, s: f"w-lstm-{p}-{s}"  # the folder's observers (:func:`_folder`)
    cols = ["method", "problem", "seed", "episodes", *[f"p_true_{w}" for w in WINDOWS], "cost_ratio",
            "steps_after_ldp", "observer_hash", "observer_weights_sha256", "cpu_s", "source"]
    frontier = {("frozen:budget=2", 0.9, 1.25), ("demp:meta_query=next:profile=adaptive:budget=2", None, 1.3),
                ("naive:profile=adaptive:budget=1.5:arrival_reward=10", 0.1, 1.45), ("anticipate:budget=2", 0.1, 1.2)}
    path = tmp_path / "frontier.csv"
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for m, p_true, cost in sorted(frontier, key=str):
            for s in (0, 1, 2):
                p = 0.5 + 0.01 * s if p_true is None else p_true  # DeMP as in :func:`_claim_runs`
                w.writerow([m, "drl-13", s, 400, *[p] * 4, cost, 10.0, "cfg", weights("drl-13", s), 1.0, "frontier"])
    ens = {k: v for k, v in _claim_runs(*HELD).items() if k[0] == ENS}
    _folder(tmp_path, "lstm", ens)
    runs = fm.load_family_runs(tmp_path, None, {"lstm": [path]})["lstm"]
    assert {m for m, _, _ in runs} == {"frozen", DEMP, ENS}
    assert runs[("frozen", "drl-13", 1)]["source"] == str(path)
    res = fm.report(tmp_path, {}, {"lstm": [path]}, suite="drl-13")
    assert res["verdict"] == "held" and res["cells"]["frozen"]["lstm"]["n"] == 3
    assert res["pairing"]["lstm"].get("n_by_configuration_only", 0) == 0
    # a run of the folder and a reused one of the same agent, (problem, seed): the folder's is kept
    _folder(tmp_path, "lstm", {**ens, ("frozen", "drl-13", 0): (0.7, 1.2)})
    runs = fm.load_family_runs(tmp_path, None, {"lstm": [path]})["lstm"]
    assert runs[("frozen", "drl-13", 0)]["p_true"]["351-400"] == pytest.approx(0.7)


def test_the_runs_csv_keeps_each_windows_cost_ratio_from_the_records(tmp_path):
    """``runs-FAMILY.csv`` keeps the cost ratio over each window, measured from the record files, so that a
    later report (the records gone, the file passed back with ``--runs``) still has the window's cost."""
    _all_families(tmp_path)
    folder = tmp_path / "lstm"
    index = json.loads((folder / "index.json").read_text())
    costs = 1.0 + np.arange(400) / 1000.0  # episode i walks at cost ratio 1 + i/1000
    rid = f"drl-13|{ENS}|0"
    (folder / "ens0.jsonl").write_text("\n".join(
        [json.dumps({"type": "header"})] + [json.dumps({"type": "episode", "cost_ratio": c}) for c in costs]) + "\n")
    index["runs"][rid]["file"] = "ens0.jsonl"
    (folder / "index.json").write_text(json.dumps(index))
    fm.report(tmp_path, {}, {}, suite="drl-13")
    back = fm.load_family_runs(None, None, {"lstm": [tmp_path / "runs-lstm.csv"]})["lstm"]
    kept = back[(ENS, "drl-13", 0)]["cost_ratio_window"]
    assert kept["351-400"] == pytest.approx(costs[350:400].mean()) and kept["1-50"] == pytest.approx(costs[:50].mean())
    assert not back[(DEMP, "drl-13", 0)].get("cost_ratio_window")  # no records: nothing invented


def test_bad_input_through_the_command(tmp_path, capsys):
    from dpp.cli import main

    _all_families(tmp_path)
    assert main(["study", "family_matrix", "report", "--out", str(tmp_path), "--suite", "drl-13"]) == 0
    assert "verdict: held" in capsys.readouterr().out
    assert main(["study", "family_matrix", "report", "--out", str(tmp_path), "--runs", "cnn=x.csv"]) == 2
    assert "unknown observer family 'cnn'" in capsys.readouterr().err
    assert main(["study", "family_matrix", "report", "--out", str(tmp_path), "--runs", "lstm"]) == 2
    assert main(["study", "family_matrix", "run", "--out", str(tmp_path / "x"), "--agents", "frozen,dqn"]) == 2
    assert "--agents" in capsys.readouterr().err
    # a folder of another family given as this one's
    assert main(["study", "family_matrix", "report", "--out", str(tmp_path / "none"),
                 "--experiment", f"gru={tmp_path / 'memory'}"]) == 2
    assert "not the gru family" in capsys.readouterr().err
    assert main(["study", "family_matrix", "report", "--out", str(tmp_path / "none")]) == 2
    assert "no run of the matrix's agents" in capsys.readouterr().err


@pytest.mark.slow
def test_a_tiny_real_matrix_runs_resumes_and_reports(tmp_path, monkeypatch):
    monkeypatch.setenv("DPP_CACHE_DIR", str(tmp_path / "cache"))
    kw = dict(seeds=[0], episodes=2, suite="drl-13", agents=["frozen", "memory"], quick=True, workers=0)
    done = fm.run_matrix(tmp_path / "m", ["lstm", "memory"], **kw)
    assert {f: (d["runs"], d["runs_failed"]) for f, d in done.items()} == {"lstm": (2, []), "memory": (2, [])}
    again = fm.run_matrix(tmp_path / "m", ["lstm", "memory"], **kw)
    assert all(d["runs"] == 0 and d["runs_skipped"] == 2 for d in again.values())
    res = fm.report(tmp_path / "m", {}, {}, suite="drl-13", window="all")
    cells = res["cells"]
    assert cells["frozen"]["lstm"]["n"] == 1 and cells["memory"]["memory"]["matched"] and cells["matched"]["memory"]["n"] == 1
    assert cells["memory"]["lstm"]["n"] == 1 and cells["demp"]["lstm"]["n"] == 0 and cells["frozen"]["gru"]["n"] == 0
    assert 0 < cells["memory"]["lstm"]["p_true"] < 1 and cells["frozen"]["lstm"]["cost_ratio"] >= 1
    assert res["verdict"] == "not judged" and res["pairing"]["lstm"]["n_by_weights"] == 1
    index = json.loads((tmp_path / "m" / "memory" / "index.json").read_text())["runs"]
    hashes = {e["observer_weights_sha256"] for e in index.values()}
    assert len(hashes) == 1 and None not in hashes  # both agents faced one observer
    assert (tmp_path / "m" / "matrix.png").is_file()
    # the next session, its records gone: the committed runs-FAMILY.csv files stand for the finished problems
    reuse = fm.load_family_runs(None, None, {f: [tmp_path / "m" / f"runs-{f}.csv"] for f in ("lstm", "memory")})
    fresh = fm.run_matrix(tmp_path / "next", ["lstm", "memory"], **kw, reuse=reuse)
    assert all(d["runs"] == 0 and d["problems_reused"] == ["drl-13"] for d in fresh.values())
    assert not (tmp_path / "next" / "lstm").exists()
    # a run that names no weights does not stand for one
    reuse["memory"] = {k: {**v, "observer_weights_sha256": None} for k, v in reuse["memory"].items()}
    calls = []
    import dpp.game.experiment as experiment

    class Done:
        def to_dict(self):
            return {"summary": {}, "runs": 2, "runs_skipped": 0, "runs_failed": [], "wall_s": 0.0, "out": "x"}

    monkeypatch.setattr(experiment, "run_experiment", lambda suite, methods, seeds, episodes, out, **k:
                        calls.append((out.name, k["problems"])) or Done())
    again = fm.run_matrix(tmp_path / "next", ["lstm", "memory"], **kw, reuse=reuse)
    assert calls == [("memory", ["drl-13"])] and again["lstm"]["problems_reused"] == ["drl-13"]


def test_run_passes_each_familys_observers_to_the_runner(tmp_path, monkeypatch):
    import dpp.game.experiment as experiment

    seen = {}

    class Done:
        def to_dict(self):
            return {"summary": {}, "runs": 0, "runs_skipped": 0, "runs_failed": [], "wall_s": 0.0, "out": "x"}

    def fake_run(suite, methods, seeds, episodes, out, **kw):
        seen[kw["config"].observer] = kw.get("observers_from")
        return Done()

    monkeypatch.setattr(experiment, "run_experiment", fake_run)
    bundle = tmp_path / "observer-x.tar.xz"
    assert fm.main(["run", "--out", str(tmp_path / "m"), "--families", "lstm,memory", "--seeds", "1",
                    "--episodes", "1", "--observers-from", f"lstm={bundle}", "--quiet"]) == 0
    assert seen == {"lstm": bundle, "memory": None}
    assert fm.main(["run", "--out", str(tmp_path / "m"), "--families", "lstm", "--observers-from", "lstm"]) == 2
