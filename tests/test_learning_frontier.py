"""``python -m dpp study learning_frontier``: the frontier against the learning observer, checked on
hand-made experiment folders (the points and the paired verdicts against scipy's t quantile by hand,
the reuse of other sources, the refusal of mixed observer weights, the figure) and by one tiny real run."""

import csv
import json

import numpy as np
import pytest
from scipy import stats

from dpp.errors import DPPError
from dpp.studies import learning_frontier as lf

B = 1.25
PROBLEMS = ("p1", "p2")
SEEDS = (0, 1, 2)
# (problem, seed) -> {learner: (P(G*) over 351-400, cost ratio over 351-400)}; the cost over all
# episodes is 0.1 lower than over the window (the records' first 350 episodes), so a mix-up shows
DATA = {
    ("p1", 0): {"demp": (0.20, 1.20), "naive": (0.30, 1.10), "anticipate": (0.15, 1.22), "frozen": (0.50, 1.24)},
    ("p1", 1): {"demp": (0.25, 1.21), "naive": (0.31, 1.12), "anticipate": (0.30, 1.20), "frozen": (0.52, 1.24)},
    ("p1", 2): {"demp": (0.10, 1.19), "naive": (0.28, 1.11), "anticipate": (0.12, 1.23), "frozen": (0.49, 1.24)},
    ("p2", 0): {"demp": (0.40, 1.15), "naive": (0.41, 1.05), "anticipate": (0.45, 1.18), "frozen": (0.60, 1.20)},
    ("p2", 1): {"demp": (0.35, 1.14), "naive": (0.45, 1.07), "anticipate": (0.33, 1.19), "frozen": (0.61, 1.21)},
    ("p2", 2): {"demp": (0.30, 1.16), "naive": (0.44, 1.06), "anticipate": (0.36, 1.17), "frozen": (0.58, 1.22)},
}
AM = {("p1", s): (0.90 + 0.01 * s, 1.43) for s in SEEDS} | {("p2", s): (0.80 - 0.02 * s, 1.30) for s in SEEDS}
EPISODES = 400


def _records(path, p_window, cost_window):
    """A run's record file: 400 episodes, the last 50 at the given P(G*) and cost ratio."""
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = [json.dumps({"type": "header"})]
    for k in range(EPISODES):
        late = k >= 350
        lines.append(json.dumps({"type": "episode", "episode": k, "p_true": p_window if late else 0.9,
                                 "cost_ratio": cost_window if late else cost_window - 0.1}))
    path.write_text("\n".join(lines) + "\n")


def _folder(root, stage, methods, weights=lambda p, s: f"w-{p}-{s}"):
    """An experiment folder of the runner's layout: index.json with finished runs and their records."""
    folder = root / "runs" / stage
    index = {}
    for (p, s) in DATA:
        for name, (pv, cv) in methods(p, s).items():
            rel = f"runs/{p}/{name.replace(':', '_')}-seed{s}.jsonl"
            _records(folder / rel, pv, cv)
            index[f"{p}|{name}|{s}"] = {
                "status": "finished", "file": rel, "observer_hash": f"cfg-{p}-{s}",
                "observer_weights_sha256": weights(p, s), "cpu_s": 10.0,
                "metrics": {"episodes": EPISODES, "p_true": {"1-50": 0.9, "151-200": 0.9, "351-400": pv, "all": 0.8},
                            "cost_ratio": cv - 0.1 + 0.1 * 50 / EPISODES, "steps_after_ldp": 3.0}}
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "index.json").write_text(json.dumps({"runs": index}))
    return folder


def _study(tmp_path):
    out = tmp_path / "study"
    _folder(out, "budget-1.25", lambda p, s: {lf.method_name(k, B): v for k, v in DATA[(p, s)].items()})
    _folder(out, "static", lambda p, s: {"am": AM[(p, s)]})
    return out


def _t(xs):
    xs = np.asarray(xs, dtype=float)
    half = stats.t.ppf(0.975, len(xs) - 1) * xs.std(ddof=1) / np.sqrt(len(xs))
    return xs.mean(), xs.mean() - half, xs.mean() + half


def _check(r, xs):
    mean, lo, hi = _t(xs)
    assert r["n"] == len(xs) and r["mean"] == pytest.approx(mean)
    assert r["ci_lo"] == pytest.approx(lo) and r["ci_hi"] == pytest.approx(hi)


def _by_problem(f):
    return [np.mean([f(DATA[(p, s)]) for s in SEEDS]) for p in PROBLEMS]


def test_method_names_parse_and_reach_the_agents():
    from dpp.game.registry import agent_factory
    from learners.anticipate import AnticipateConfig
    from learners.factories import learner_config

    for k in lf.LEARNERS:
        name = lf.method_name(k, 1.1)
        assert lf.canonical(name) == (k, 1.1)
        # the runner's factory carries the budget to the agent's config (building the agents takes minutes)
        kw = dict(agent_factory(name, 0).keywords)
        config = AnticipateConfig(budget=kw["budget"]) if k == "anticipate" else learner_config(kw.pop("profile", "paper"), **kw)
        assert config.budget == pytest.approx(1.1)
    assert lf.canonical("naive:profile=adaptive") == ("naive", 2.0)  # LearnerConfig's default budget
    assert lf.canonical("anticipate") is None  # its default budget is AM's cost, not a point of the grid
    assert lf.canonical("naive") is None and lf.canonical("demp:profile=adaptive:meta_query=next:beta=0") is None
    assert lf.canonical("ds1") == ("ds1", None) and lf.canonical("ms:beta=1") is None
    with pytest.raises(DPPError, match="budget"):
        lf.method_name("naive", 0.5)
    with pytest.raises(DPPError, match="unknown learner"):
        lf.stages((1.25,), learners=("sac",))
    # TUNING-BUDGET.md's choices reach naive and DeMP's episode level at their budgets, not frozen nor other budgets
    for k in ("naive", "demp"):
        kw = dict(agent_factory(lf.method_name(k, 1.25), 0).keywords)
        assert learner_config(kw.pop("profile", "paper"), **kw).alpha == pytest.approx(1e-3)
        kw = dict(agent_factory(lf.method_name(k, 1.5), 0).keywords)
        assert learner_config(kw.pop("profile", "paper"), **kw).arrival_reward == pytest.approx(10.0)
        assert lf.canonical(lf.method_name(k, 1.25)) == (k, 1.25)
        assert lf.canonical(lf.LEARNERS[k] + ":budget=1.25") is None  # untuned at a tuned budget: another method
        assert lf.canonical(lf.LEARNERS[k] + ":alpha=1e-3:budget=1.25") == (k, 1.25)  # spelled otherwise
    assert lf.method_name("naive", 1.1) == "naive:profile=adaptive:budget=1.1:arrival_reward=1"
    assert lf.method_name("naive", 2.0) == "naive:profile=adaptive:budget=2"  # TUNING.md's own budget
    assert lf.method_name("frozen", 1.25) == "frozen:budget=1.25"
    assert lf.method_name("anticipate", 1.5) == "anticipate:budget=1.5"
    names = [n for n, _ in lf.stages(lf.BUDGETS)]
    assert names == ["static", "budget-1.25", "budget-1.5", "budget-1.1", "budget-2"]


def test_points_and_verdicts_match_hand_computation(tmp_path):
    out = _study(tmp_path)
    res = lf.report(out, "toy", budgets=[B], static=["am"])
    pts = {p["method"]: p for p in res["points"]}
    demp = pts[lf.method_name("demp", B)]
    _check(demp["p_true"], [DATA[k]["demp"][0] for k in DATA])
    _check(demp["cost_ratio"], [DATA[k]["demp"][1] for k in DATA])  # over the window, from the records
    _check(demp["p_true_by_problem"], _by_problem(lambda d: d["demp"][0]))
    assert demp["runs"] == 6 and demp["cost_from_all_episodes"] == 0
    _check(pts["am"]["p_true"], [AM[k][0] for k in DATA])
    v = {(d["a"], d["b"]): d for d in res["verdicts"]["1.25"]}
    assert len(v) == len(lf.PAIRS)
    dn = v[(lf.method_name("demp", B), lf.method_name("naive", B))]
    diffs = [DATA[k]["demp"][0] - DATA[k]["naive"][0] for k in DATA]
    _check(dn["p_true"]["by_run"], diffs)
    _check(dn["p_true"]["by_problem"], _by_problem(lambda d: d["demp"][0] - d["naive"][0]))
    _check(dn["cost_ratio"]["by_run"], [DATA[k]["demp"][1] - DATA[k]["naive"][1] for k in DATA])
    # every DeMP − naive difference is negative: below by run; over two problems the interval is wide
    assert _t(diffs)[2] < 0 and dn["verdict"] == "below"
    assert dn["by_problem_too"] is bool(_t(_by_problem(lambda d: d["demp"][0] - d["naive"][0]))[2] < 0)
    assert dn["by_problem_too"] is False and "by run, not by problem" in dn["reading"]
    assert "at a higher cost" in dn["reading"]  # DeMP walks 0.09-0.10 longer on every run
    ad = v[(lf.method_name("anticipate", B), lf.method_name("demp", B))]
    mean, lo, hi = _t([DATA[k]["anticipate"][0] - DATA[k]["demp"][0] for k in DATA])
    assert lo < 0 < hi and ad["verdict"] == "not shown" and "not shown" in ad["reading"]
    nf = v[(lf.method_name("naive", B), lf.method_name("frozen", B))]
    hi_p = _t(_by_problem(lambda d: d["naive"][0] - d["frozen"][0]))[2]
    assert nf["verdict"] == "below" and nf["by_problem_too"] is bool(hi_p < 0) and "at a lower cost" in nf["reading"]
    text = (out / "frontier.md").read_text()
    assert "by run, not by problem" in text and "| 1.25 | DeMP (adaptive) | naive (adaptive) |" in text
    assert json.loads((out / "frontier.json").read_text())["verdicts"]["1.25"][0]["verdict"] == "below"
    png = (out / "frontier.png").read_bytes()
    assert png[:4] == b"\x89PNG" and len(png) > 10_000
    lf.plot_learning_frontier(res, tmp_path / "by_problem.png", intervals="problem")
    assert (tmp_path / "by_problem.png").read_bytes()[:4] == b"\x89PNG"


def _csv(path, rows):
    fields = ["method", "problem", "seed", "episodes", "p_true_1-50", "p_true_151-200", "p_true_351-400",
              "p_true_all", "cost_ratio", "steps_after_ldp", "observer_hash", "observer_weights_sha256"]
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fields)
        w.writeheader()
        for r in rows:
            w.writerow({"episodes": EPISODES, "p_true_1-50": 0.9, "p_true_151-200": 0.9, "p_true_all": 0.8,
                        "steps_after_ldp": 3, **r})
    return path


def test_budget_two_runs_are_reused_from_a_runs_csv(tmp_path):
    out = _study(tmp_path)
    rows = []
    for (p, s), d in DATA.items():  # the earlier grid spelled the methods without a budget (its default, 2)
        for name, k in (("naive:profile=adaptive", "naive"), ("demp:profile=adaptive:meta_query=next", "demp"),
                        ("naive", "naive")):
            rows.append({"method": name, "problem": p, "seed": s, "p_true_351-400": d[k][0] - 0.05,
                         "cost_ratio": d[k][1] + 0.3, "observer_hash": f"cfg-{p}-{s}", "observer_weights_sha256": ""})
        # a run the study has itself: its own wins
        rows.append({"method": lf.method_name("frozen", B), "problem": p, "seed": s, "p_true_351-400": 0.0,
                     "cost_ratio": 9.0, "observer_hash": f"cfg-{p}-{s}", "observer_weights_sha256": ""})
    src = _csv(tmp_path / "old.csv", rows)
    res = lf.report(out, "toy", budgets=[B, 2.0], static=["am"], csvs=[src])
    pts = {p["method"]: p for p in res["points"]}
    naive2 = pts[lf.method_name("naive", 2.0)]
    _check(naive2["p_true"], [DATA[k]["naive"][0] - 0.05 for k in DATA])
    assert naive2["cost_from_all_episodes"] == 6  # no records: the cost ratio over all episodes, counted
    _check(pts[lf.method_name("frozen", B)]["p_true"], [DATA[k]["frozen"][0] for k in DATA])
    assert {r["as"] for r in res["reused"]} == {lf.method_name("naive", 2.0), lf.method_name("demp", 2.0)}
    assert len(res["reused"]) == 12
    v2 = res["verdicts"]["2"][0]
    _check(v2["p_true"]["by_run"], [DATA[k]["demp"][0] - DATA[k]["naive"][0] for k in DATA])
    assert v2["cost_ratio"]["by_run"]["n"] == 0 and v2["cost_ratio_all"]["by_run"]["n"] == 6
    assert v2["reading"].endswith("(cost over all episodes)") and "at a higher cost" in v2["reading"]
    assert res["pairing"]["n_by_configuration_only"] == 6  # the CSV named no weights
    assert pts[lf.method_name("anticipate", 2.0)]["runs"] == 0
    assert "Runs reused from other sources" in (out / "frontier.md").read_text()
    from dpp.studies.learning_claims import runs_from_csv

    back = runs_from_csv(out / "runs.csv")  # the runs used, under the study's names
    assert back[(lf.method_name("naive", 2.0), "p1", 0)]["p_true"]["351-400"] == pytest.approx(DATA[("p1", 0)]["naive"][0] - 0.05)
    assert not any(m == "naive" for m, _, _ in back)


def test_mixed_observer_weights_are_refused_or_left_out(tmp_path):
    out = _study(tmp_path)
    other = tmp_path / "other"
    _folder(other, "x", lambda p, s: {"naive:profile=adaptive": DATA[(p, s)]["naive"]},
            weights=lambda p, s: "other-weights" if (p, s) == ("p2", 1) else f"w-{p}-{s}")
    with pytest.raises(SystemExit, match="different weights"):
        lf.report(out, "toy", budgets=[B, 2.0], static=["am"], experiments=[other / "runs" / "x"])
    res = lf.report(out, "toy", budgets=[B, 2.0], static=["am"], experiments=[other / "runs" / "x"],
                    allow_mixed=True)
    assert res["pairing"]["n_mixed"] == 1
    assert res["verdicts"]["1.25"][0]["p_true"]["by_run"]["n"] == 5
    with pytest.raises(SystemExit, match="allow-mixed-observers"):
        lf.main(["--out", str(out), "--budgets", "1.25,2", "--static", "am", "--quiet",
                 "--experiment", str(other / "runs" / "x")])
    assert lf.main(["--out", str(out), "--budgets", "1.25,2", "--static", "am", "--quiet", "--allow-mixed-observers",
                    "--experiment", str(other / "runs" / "x")]) == 0


def test_cli_reports_and_rejects_bad_input(tmp_path, capsys):
    out = _study(tmp_path)
    assert lf.main(["--out", str(out), "--budgets", "1.25", "--static", "am", "--tables-only"]) == 0
    assert "# The frontier against the learning observer" in capsys.readouterr().out
    assert lf.main(["--out", str(out), "--budgets", "0.9"]) == 2
    assert "cost ratios >= 1" in capsys.readouterr().err
    assert lf.main(["--out", str(out), "--learners", "sac"]) == 2
    assert lf.main(["--out", str(out), "--experiment", str(tmp_path / "nowhere")]) == 2
    assert "not an experiment folder" in capsys.readouterr().err


@pytest.mark.slow  # 14-25 s on a shared 2-core machine (pretraining the small LSTM, then two runs)
def test_a_tiny_real_grid_runs_and_reports(tmp_path, one_torch_thread):
    """drl-13, one seed, 2 episodes, budget 1.25, frozen and anticipate against the small LSTM: the runs
    land in their stage folder on the shared observer cache, and the report reads them."""
    out = tmp_path / "real"
    argv = ["--run", "--out", str(out), "--problems", "drl-13", "--seeds", "1", "--episodes", "2", "--budgets", "1.25",
            "--learners", "frozen,anticipate", "--static", "", "--observer", "lstm-quick", "--window", "1-2",
            "--workers", "0", "--quiet"]
    assert lf.main(argv) == 0
    index = json.loads((out / "runs" / "budget-1.25" / "index.json").read_text())["runs"]
    assert sorted(index) == ["drl-13|anticipate:budget=1.25|0", "drl-13|frozen:budget=1.25|0"]
    assert all(e["status"] == "finished" for e in index.values())
    assert len({e["observer_weights_sha256"] for e in index.values()}) == 1 and list((out / "observers").glob("*.pt"))
    res = json.loads((out / "frontier.json").read_text())
    pts = {p["method"]: p for p in res["points"]}
    assert pts["anticipate:budget=1.25"]["runs"] == 1 and pts["frozen:budget=1.25"]["runs"] == 1
    # the budget reaches the walks: both stay within 1.25 C* over the window
    assert all(pts[m]["cost_ratio"]["mean"] <= 1.25 + 1e-9 for m in pts if pts[m]["runs"])
    assert [(d["a"], d["b"]) for d in res["verdicts"]["1.25"]] == [("anticipate:budget=1.25", "frozen:budget=1.25")]
    assert (out / "frontier.png").read_bytes()[:4] == b"\x89PNG"
    assert lf.main(argv) == 0  # resumed: nothing left to run


def test_run_grid_skips_only_methods_reused_with_their_weights(tmp_path):
    reuse = {(lf.method_name("frozen", 2.0), "drl-13", 0): {"observer_weights_sha256": "abc"},
             (lf.method_name("naive", 2.0), "drl-13", 0): {"observer_weights_sha256": None}}
    done = lf.run_grid(tmp_path / "s", "drl-49", [2.0], 1, 2, problems=["drl-13"], static=(), reuse=reuse,
                       learners=("frozen",))
    assert done == [{"stage": "budget-2", "methods": [], "skipped_as_reused": ["frozen:budget=2"]}]
    assert not (tmp_path / "s" / "runs" / "budget-2").exists()  # nothing ran
    with pytest.raises(DPPError, match="not in suite"):
        lf.run_grid(tmp_path / "s", "drl-49", [2.0], 1, 2, problems=["drl-99"], static=())


def test_run_grid_goes_on_from_the_problems_a_runs_csv_holds(tmp_path, monkeypatch):
    """A stage cut short: the problems whose every run is in the reused CSV (with weights) are not run
    again; the others are, every method on them; a run without weights does not count."""
    import dpp.game.experiment as runner

    calls = []

    class Result:
        runs, runs_skipped, runs_failed = 3, 0, 0

    monkeypatch.setattr(runner, "run_experiment", lambda suite, methods, seeds, episodes, folder, problems, **kw:
                        calls.append((list(methods), list(problems))) or Result())
    names = (lf.method_name("frozen", 2.0), lf.method_name("naive", 2.0))
    reuse = {(n, p, s): {"observer_weights_sha256": "w"} for n in names for p in ("drl-13", "drl-14") for s in (0, 1)}
    reuse[(names[1], "drl-14", 1)] = {"observer_weights_sha256": None}  # by configuration only: run again
    done = lf.run_grid(tmp_path / "s", "drl-49", [2.0], 2, 2, problems=["drl-13", "drl-14", "drl-15"], static=(),
                       reuse=reuse, learners=("frozen", "naive"))
    assert calls == [(list(names), ["drl-14", "drl-15"])]
    assert done[0]["problems_skipped_as_reused"] == ["drl-13"] and done[0]["skipped_as_reused"] == []
    calls.clear()
    reuse[(names[1], "drl-14", 1)] = {"observer_weights_sha256": "w"}
    for n in names:
        for s in (0, 1):
            reuse[(n, "drl-15", s)] = {"observer_weights_sha256": "w"}
    done = lf.run_grid(tmp_path / "s", "drl-49", [2.0], 2, 2, problems=["drl-13", "drl-14", "drl-15"], static=(),
                       reuse=reuse, learners=("frozen", "naive"))
    assert calls == [] and done[0]["skipped_as_reused"] == sorted(names)


def test_the_page_redraws_from_its_runs_csv_once_the_records_are_gone(tmp_path):
    out = _study(tmp_path)
    first = lf.report(out, "toy", budgets=[B], static=["am"])
    kept = tmp_path / "kept.csv"
    kept.write_bytes((out / "runs.csv").read_bytes())
    from dpp.studies.learning_claims import runs_from_csv

    back = runs_from_csv(kept)
    demp_key = (lf.method_name("demp", B), "p1", 0)
    assert back[demp_key]["cost_ratio_window"]["351-400"] == pytest.approx(DATA[("p1", 0)]["demp"][1])
    again = lf.report(tmp_path / "empty-study", "toy", budgets=[B], static=["am"], csvs=[kept])
    pts1 = {p["method"]: p for p in first["points"]}
    pts2 = {p["method"]: p for p in again["points"]}
    for m, p in pts1.items():
        for k in ("p_true", "cost_ratio", "p_true_by_problem", "cost_ratio_by_problem"):
            assert pts2[m][k]["mean"] == pytest.approx(p[k]["mean"]), (m, k)
        assert pts2[m]["cost_from_all_episodes"] == 0  # the window's cost, not the fallback over all episodes
    for d1, d2 in zip(first["verdicts"]["1.25"], again["verdicts"]["1.25"]):
        assert d2["reading"] == d1["reading"]
        assert d2["cost_ratio"]["by_run"]["mean"] == pytest.approx(d1["cost_ratio"]["by_run"]["mean"])
