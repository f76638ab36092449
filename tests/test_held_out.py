"""``python -m dpp study held_out`` (issue 30 item 5): the plan's agent rule on hand-made matrices, the
held-out cells' paired differences and verdicts from hand-made experiment folders (checked against a
t interval computed here), the refusal of runs that faced different observers, the run order, and one
tiny real grid (slow)."""

import json
import re
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import t as student_t

from dpp.studies import family_matrix as fm
from dpp.studies import held_out as ho

ENS, DEMP, FROZEN = "anticipate:surrogate=ensemble", "demp:profile=adaptive:meta_query=next", "frozen"
WINDOWS = ("1-50", "151-200", "351-400", "all")


def _matrix(p_true: dict, cost: dict, verdict: str = "held") -> dict:
    """A matrix result: ``p_true[row]`` and ``cost[row]`` are one value per family (or one for all)."""
    fams = list(fm.FAMILY_ORDER)
    cells = {}
    for row in fm.ROWS:
        pv, cv = p_true.get(row, 0.8), cost.get(row, 1.3)
        pv = pv if isinstance(pv, (list, tuple)) else [pv] * 4
        cv = cv if isinstance(cv, (list, tuple)) else [cv] * 4
        cells[row] = {f: {"n": 24, "p_true": pv[i], "cost_ratio": cv[i]} for i, f in enumerate(fams)}
    return {"families": fams, "cells": cells, "verdict": verdict}


def test_the_agent_rule_by_hand():
    # gru lowest on the mean (0.40) but 0.06 over DeMP's cost in one family: not eligible
    m = _matrix({"demp": 0.6, "gru": 0.40, "ensemble": [0.45, 0.40, 0.50, 0.45], "lstm": 0.44, "naive": 0.2},
                {"demp": 1.50, "gru": [1.3, 1.56, 1.3, 1.3], "ensemble": 1.55, "lstm": 1.2, "naive": 1.9})
    res = ho.best_agent(m)
    assert res["candidates"]["ensemble"]["mean_p_true"] == pytest.approx(0.45)
    assert res["candidates"]["ensemble"]["cost_ok"] and not res["candidates"]["gru"]["cost_ok"]
    assert not res["candidates"]["naive"]["cost_ok"]
    assert (res["row"], res["method"], res["cost_condition_met"]) == ("lstm", "anticipate:surrogate=lstm", True)
    # no agent within the margin: the lowest regardless of cost, said so
    res = ho.best_agent(_matrix({"demp": 0.6, "naive": 0.2}, {"demp": 1.0, **{r: 1.2 for r in ho.CANDIDATES}}))
    assert (res["row"], res["cost_condition_met"]) == ("naive", False)
    # ties go by the matrix's row order
    assert ho.best_agent(_matrix({}, {}))["row"] == ho.CANDIDATES[0]


def test_the_agent_rule_refuses_an_incomplete_matrix():
    with pytest.raises(ho.DPPError, match="incomplete"):
        ho.best_agent(_matrix({}, {}, verdict="incomplete"))
    m = _matrix({}, {})
    m["cells"]["gru"]["memory"]["n"] = 0
    with pytest.raises(ho.DPPError, match="surrogate gru × memory"):
        ho.best_agent(m)


def test_the_plan_states_the_rule_as_implemented():
    plan = (Path(__file__).resolve().parents[1] / "results" / "families" / "HELD-OUT.md").read_text(encoding="utf-8")
    norm = lambda s: re.sub(r"\s+", " ", s.replace("**", "")).lower()  # noqa: E731
    for part in re.split(r"(?<=[0-9n])\. |; ", ho.RULE):  # every clause of the rule, word for word in the plan
        assert norm(part.rstrip(".")) in norm(plan), part
    assert ho.FAMILY_ORDER == ("lstm", "gru", "memory", "transformer")
    assert "drl-5,drl-6,drl-7,drl-8" in plan and "drl-29,drl-30,drl-31,drl-32" in plan
    assert ho.MAPS == {"empty": ("drl-5", "drl-6", "drl-7", "drl-8"), "island": ("drl-29", "drl-30", "drl-31", "drl-32")}
    from dpp.drl import benchmark_records

    records = benchmark_records()  # drl-N is the file's row N: the maps by the benchmark file itself
    for short, problems in ho.MAPS.items():
        assert {records[int(p.split("-")[1]) - 1].map_name for p in problems} == {ho.MAP_NAMES[short]}
        assert all(len(records[int(p.split("-")[1]) - 1].problem.goals) == 5 for p in problems)


def _entry(p: float, cost: float, weights: str | None) -> dict:
    return {"status": "finished", "file": None, "cpu_s": 1.0, "observer_hash": "cfg",
            "observer_weights_sha256": weights,
            "metrics": {"p_true": {w: p for w in WINDOWS}, "cost_ratio": cost, "steps_after_ldp": 10.0,
                        "episodes": 400}}


def _cell(root: Path, name: str, delta, dcost=0.0, seeds=(0, 1, 2), agent=ENS, weights=None) -> Path:
    """``root/name``: DeMP at 0.5 + 0.01·seed + 0.02·problem index, the agent ``delta`` below it (one per
    (problem, seed) or one for all), frozen at 0.9; costs 1.3, 1.3 + ``dcost``, 1.25."""
    map_name, fam = name.split("-")
    d = root / name
    d.mkdir(parents=True, exist_ok=True)
    index = {}
    for i, p in enumerate(ho.MAPS[map_name]):
        for s in seeds:
            base = 0.5 + 0.01 * s + 0.02 * i
            dl = delta[i * len(seeds) + s] if isinstance(delta, (list, tuple)) else delta
            w = weights or f"w-{name}-{p}-{s}"
            index[f"{p}|{DEMP}|{s}"] = _entry(base, 1.3, w)
            index[f"{p}|{agent}|{s}"] = _entry(base + dl, 1.3 + dcost, w)
            index[f"{p}|{FROZEN}|{s}"] = _entry(0.9, 1.25, w)
    (d / "index.json").write_text(json.dumps({"runs": index}))
    (d / "experiment.json").write_text(json.dumps({"config": {"observer": fam}}))
    return d


def test_the_cells_and_verdicts_by_hand(tmp_path):
    rng = np.random.default_rng(0)
    deltas = list(-0.2 + 0.03 * rng.standard_normal(12))
    _cell(tmp_path, "empty-lstm", deltas)  # passes
    _cell(tmp_path, "empty-gru", -0.05)  # Δ not 0.1 below: fails
    _cell(tmp_path, "island-lstm", -0.2, seeds=(0, 1))  # 8 pairs of 12: not judged
    res = ho.report(tmp_path)
    c = res["cells"]["empty-lstm"]
    d = c["agent_vs_demp"]["windows"]["351-400"]["p_true"]["by_run"]
    x = np.asarray(deltas)
    half = student_t.ppf(0.975, 11) * x.std(ddof=1) / np.sqrt(12)
    assert d["n"] == 12 and d["mean"] == pytest.approx(x.mean()) and d["ci_hi"] == pytest.approx(x.mean() + half)
    assert c["complete"] and c["rule"] == {"p_true_part": True, "cost_part": True, "holds": True}
    assert c["means"][FROZEN]["p_true"] == pytest.approx(0.9) and c["means"][DEMP]["cost_ratio"] == pytest.approx(1.3)
    af = c["agent_vs_frozen"]["windows"]["351-400"]["p_true"]["by_run"]
    assert af["mean"] == pytest.approx(np.mean([0.5 + 0.01 * s + 0.02 * i for i in range(4) for s in range(3)])
                                       + x.mean() - 0.9)
    assert res["cells"]["empty-gru"]["rule"]["p_true_part"] is False
    assert not res["cells"]["island-lstm"]["complete"] and res["cells"]["island-lstm"]["rule"]["holds"] is None
    assert res["maps"]["empty"] == {"map_name": "empty", "problems": list(ho.MAPS["empty"]), "verdict": "not held",
                                    "judged": ["lstm", "gru"], "not_run": ["memory", "transformer"], "failing": ["gru"]}
    assert res["maps"]["island"]["verdict"] == "not run" and res["maps"]["island"]["not_run"] == list(ho.FAMILY_ORDER)
    assert res["agent"] == ENS
    page = (tmp_path / "held-out.md").read_text()
    assert "**empty: not held** on 2 of 4 families (families judged: lstm, gru; failing: gru" in page
    assert "8 (incomplete)" in page and (tmp_path / "held-out.png").is_file()
    # the cells' CSVs read back to the same result once the folders are gone
    back = ho.held_out(ho.load_cells(None, {n: [tmp_path / f"runs-{n}.csv"] for n in ("empty-lstm", "empty-gru")}))
    assert back["cells"]["empty-lstm"]["agent_vs_demp"]["windows"]["351-400"]["p_true"]["by_run"]["mean"] == \
        pytest.approx(x.mean())
    assert back["maps"]["empty"]["verdict"] == "not held"


def test_held_when_every_judged_family_passes_and_cost_counts(tmp_path):
    for fam in ho.FAMILY_ORDER:
        _cell(tmp_path, f"empty-{fam}", -0.15)
    assert ho.report(tmp_path)["maps"]["empty"]["verdict"] == "held"
    _cell(tmp_path, "empty-memory", -0.15, dcost=0.06)  # walks 0.06 longer than DeMP on every run
    res = ho.report(tmp_path)
    assert res["cells"]["empty-memory"]["rule"] == {"p_true_part": True, "cost_part": False, "holds": False}
    assert res["maps"]["empty"]["verdict"] == "not held"


def test_runs_that_faced_different_weights_are_refused(tmp_path):
    d = _cell(tmp_path, "empty-lstm", -0.2)
    index = json.loads((d / "index.json").read_text())
    index["runs"][f"drl-5|{ENS}|0"]["observer_weights_sha256"] = "other"
    (d / "index.json").write_text(json.dumps(index))
    with pytest.raises(SystemExit, match="held-out cell empty-lstm: .*different weights"):
        ho.report(tmp_path)
    res = ho.report(tmp_path, allow_mixed=True)
    assert res["cells"]["empty-lstm"]["pairing"]["n_mixed"] == 1 and not res["cells"]["empty-lstm"]["complete"]


def test_one_agent_per_cell_and_per_plan(tmp_path):
    _cell(tmp_path, "empty-lstm", -0.2)
    _cell(tmp_path, "empty-gru", -0.2, agent="anticipate:surrogate=gru")
    with pytest.raises(ho.DPPError, match="different agents"):
        ho.report(tmp_path)
    assert ho.report(tmp_path, agent=ENS)["maps"]["empty"]["judged"] == ["lstm"]


def test_the_run_order_and_the_agent_from_the_matrix(tmp_path, monkeypatch):
    import dpp.game.experiment as experiment

    calls = []

    class Done:
        def to_dict(self):
            return {"summary": {}, "runs": 1, "runs_skipped": 0, "runs_failed": [], "wall_s": 0.0, "out": "x"}

    def fake_run(suite, methods, seeds, episodes, out, **kw):
        calls.append((suite, tuple(methods), tuple(seeds), out.name, tuple(kw["problems"]), kw["config"].observer))
        return Done()

    monkeypatch.setattr(experiment, "run_experiment", fake_run)
    matrix = _matrix({"demp": 0.6, "gru": 0.3}, {})
    (tmp_path / "matrix.json").write_text(json.dumps(matrix))
    assert ho.main(["run", "--out", str(tmp_path / "h"), "--matrix", str(tmp_path / "matrix.json"), "--families",
                    "lstm,gru", "--quiet"]) == 0
    gru = "anticipate:surrogate=gru"
    assert calls == [("drl-all", (FROZEN, DEMP, gru), (0, 1, 2), "empty-lstm", ho.MAPS["empty"], "lstm"),
                     ("drl-all", (FROZEN, DEMP, gru), (0, 1, 2), "empty-gru", ho.MAPS["empty"], "gru"),
                     ("drl-all", (FROZEN, DEMP, gru), (0, 1, 2), "island-lstm", ho.MAPS["island"], "lstm"),
                     ("drl-all", (FROZEN, DEMP, gru), (0, 1, 2), "island-gru", ho.MAPS["island"], "gru")]
    # a committed CSV stands for the problems it finished
    _cell(tmp_path / "old", "empty-lstm", -0.2, agent=gru)
    ho.report(tmp_path / "old")
    calls.clear()
    assert ho.main(["run", "--out", str(tmp_path / "h"), "--agent", "gru", "--maps", "empty", "--families", "lstm,gru",
                    "--runs", f"empty-lstm={tmp_path / 'old' / 'runs-empty-lstm.csv'}", "--quiet"]) == 0
    assert [c[3] for c in calls] == ["empty-gru"]


def test_bad_input_through_the_command(tmp_path, capsys):
    from dpp.cli import main

    assert main(["study", "held_out", "report", "--out", str(tmp_path)]) == 2
    assert "no held-out run" in capsys.readouterr().err
    assert main(["study", "held_out", "report", "--out", str(tmp_path), "--runs", "maze-lstm=x.csv"]) == 2
    assert "not a held-out cell" in capsys.readouterr().err
    assert main(["study", "held_out", "run", "--out", str(tmp_path / "h")]) == 2
    assert "either --matrix" in capsys.readouterr().err
    assert main(["study", "held_out", "run", "--out", str(tmp_path / "h"), "--agent", "demp"]) == 2
    assert "one of the baselines" in capsys.readouterr().err
    assert main(["study", "held_out", "run", "--out", str(tmp_path / "h"), "--agent", "gru", "--problems", "drl-13"]) == 2
    assert "not on the held-out maps" in capsys.readouterr().err
    (tmp_path / "m.json").write_text(json.dumps(_matrix({}, {}, verdict="incomplete")))
    assert main(["study", "held_out", "best", "--matrix", str(tmp_path / "m.json")]) == 2
    (tmp_path / "m.json").write_text(json.dumps(_matrix({"ensemble": 0.3}, {})))
    assert main(["study", "held_out", "best", "--matrix", str(tmp_path / "m.json")]) == 0
    assert "best: anticipate:surrogate=ensemble" in capsys.readouterr().out


@pytest.mark.slow
def test_a_tiny_real_held_out_grid_runs_and_reports(tmp_path, monkeypatch):
    monkeypatch.setenv("DPP_CACHE_DIR", str(tmp_path / "cache"))
    done = ho.run_held_out(tmp_path / "h", "anticipate:surrogate=memory-quick", ["empty"], ["memory"], [0], 2,
                           workers=0, quick=True, problems=["drl-5"])
    assert done["empty-memory"]["runs"] == 3 and not done["empty-memory"]["runs_failed"]
    res = ho.report(tmp_path / "h")
    c = res["cells"]["empty-memory"]
    assert c["pairing"]["n_by_weights"] == 1 and not c["complete"]
    assert all(c["means"][m]["p_true"] is None for m in c["means"])  # 2 episodes: no episode 351-400
    runs = ho.load_cells(tmp_path / "h")["empty-memory"]
    assert {k[0] for k in runs} == {FROZEN, DEMP, "anticipate:surrogate=memory-quick"}
    assert all(0 <= r["p_true"]["all"] <= 1 and r["cost_ratio"] >= 1 for r in runs.values())
    assert res["maps"]["empty"]["verdict"] == "not run"
