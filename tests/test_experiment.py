"""The experiment runner: executors (inline, local pool, a real two-worker Dask LocalCluster), skipping
finished runs, resuming torn and killed ones with identical records, the summary and its bootstrap
intervals against hand computations, and the command line."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from dpp.cli import main
from dpp.errors import DPPError
from dpp.game.experiment import ExperimentConfig, ExperimentError, RunSpec, read_experiment, run_experiment, run_file
from dpp.game.protocol import read_records
from dpp.stats import alpha_averaged, alpha_averaged_by_length, bootstrap_ci, mean_ci

SUITE, METHODS, SEEDS, K = "drl-13", ["honest", "am"], 2, 5
QUICK = ExperimentConfig(observer="lstm-quick")


def _records(path) -> list[dict]:
    """A run's episode records without their timings (which differ between processes)."""
    _, recs = read_records(path)
    out = []
    for r in recs:
        d = r.to_dict()
        d.pop("timings")
        out.append(d)
    return out


@pytest.fixture(scope="module")
def cache(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("observer-cache")


@pytest.fixture(scope="module")
def inline(tmp_path_factory, cache, one_torch_thread):
    """The tiny suite (one problem, honest and AM, 2 seeds, 5 episodes) run in this process."""
    out = tmp_path_factory.mktemp("inline") / "exp"
    result = run_experiment(SUITE, METHODS, SEEDS, K, out, config=QUICK, workers=0, cache_dir=cache)
    return out, result


# -- statistics ------------------------------------------------------------------------------------
def test_bootstrap_ci_equals_a_hand_computation():
    x = np.array([1.0, 2.0, 4.0, 8.0])
    idx = np.random.default_rng(3).integers(0, 4, size=(7, 4))  # the documented draw
    means = sorted(float(np.mean(x[row])) for row in idx)

    def quantile(q):  # linear interpolation between order statistics, by hand
        pos = q * (len(means) - 1)
        i = int(np.floor(pos))
        return means[i] + (pos - i) * (means[min(i + 1, len(means) - 1)] - means[i])

    lo, hi = bootstrap_ci(x, confidence=0.9, n_resamples=7, seed=3)
    assert lo == pytest.approx(quantile(0.05), abs=1e-12) and hi == pytest.approx(quantile(0.95), abs=1e-12)
    # {0, 1}: resample means are 0, 1/2, 1 with probabilities 1/4, 1/2, 1/4, so the 2.5 % and 97.5 %
    # quantiles of many resamples are 0 and 1.
    assert bootstrap_ci([0.0, 1.0], n_resamples=20000) == (0.0, 1.0)
    assert bootstrap_ci([0.3, 0.3, 0.3]) == pytest.approx((0.3, 0.3))
    assert bootstrap_ci([0.7]) == (0.7, 0.7)
    assert all(np.isnan(bootstrap_ci([])))
    assert bootstrap_ci(x, seed=5) == bootstrap_ci(x, seed=5)
    with pytest.raises(DPPError, match="finite"):
        bootstrap_ci([1.0, float("nan")])
    r = mean_ci([1.0, None, 3.0, float("nan")], n_resamples=100)
    assert r["mean"] == 2.0 and r["n"] == 2 and (r["ci_lo"], r["ci_hi"]) == bootstrap_ci([1.0, 3.0], n_resamples=100)


def test_alpha_average_is_exact():
    p = np.linspace(0.0, 1.0, 11) ** 2  # T = 10 moves
    # α ∈ [0.4, 0.5) observes 4 moves, [0.5, 0.6) observes 5: the mean of p[4] and p[5].
    assert alpha_averaged(p, 10, 0.4, 0.6) == pytest.approx((p[4] + p[5]) / 2)
    # A length-matched base of 5 moves: 5α ∈ [2, 3) for every α in [0.4, 0.6).
    assert alpha_averaged(p, 5, 0.4, 0.6) == pytest.approx(p[2])
    grid = np.linspace(0.3, 0.75, 900001)[:-1] + 0.45 / 1800000  # midpoints of a fine α grid
    dense = p[np.minimum(np.floor(grid * 7 + 1e-12).astype(int), 10)].mean()
    assert alpha_averaged(p, 7, 0.3, 0.75) == pytest.approx(dense, abs=1e-5)
    assert alpha_averaged(p, 10, 0.5, 0.5) == p[5] and alpha_averaged(p, 0, 0.4, 0.6) == p[0]
    assert alpha_averaged(p, 30, 0.9, 1.0) == p[10]  # past the end: the last cell


def test_alpha_average_by_arc_length_is_exact():
    p = np.linspace(0.0, 1.0, 6) ** 2  # T = 5 moves of lengths 1, 1.414, 1, 1.414, 1
    arc = np.concatenate([[0.0], np.cumsum([1.0, 1.414, 1.0, 1.414, 1.0])])
    rng = np.random.default_rng(0)
    for total, lo, hi in ((arc[-1], 0.4, 0.6), (4.0, 0.3, 0.75), (arc[-1], 0.0, 1.0), (2.0, 0.9, 1.0)):
        grid = np.sort(rng.uniform(lo, hi, 400000))  # the oracle: the prefix of every sampled α
        idx = np.searchsorted(arc, grid * total + 1e-12, side="right") - 1
        assert alpha_averaged_by_length(p, arc, total, lo, hi) == pytest.approx(p[idx].mean(), abs=3e-3)
    assert alpha_averaged_by_length(p, arc, arc[-1], 0.5, 0.5) == p[2]  # 0.5 · 5.828 = 2.914: 2 moves (2.414)
    with pytest.raises(DPPError, match="one shape"):
        alpha_averaged_by_length(p, arc[:-1], 1.0, 0.4, 0.6)


def test_an_experiment_by_arc_length_prefixes_its_runs_and_keeps_older_folders_the_same(cache, tmp_path, capsys):
    out = tmp_path / "exp"
    argv = ["experiment", "--suite", "drl-13", "--methods", "am", "--seeds", "1", "--episodes", "3", "--observer", "am",
            "--workers", "0", "--quiet", "--out", str(out)]
    assert main(argv + ["--prefix-by", "length"]) == 0
    header, recs = read_records(run_file(out, RunSpec("drl-13", "am", 0)))
    assert header["prefix_by"] == "length" and header["experiment"]["config"]["prefix_by"] == "length"
    from dpp.metrics import prefix_index_by_length

    assert all(r.prefix_steps == prefix_index_by_length(r.trajectory.cells, r.alpha) for r in recs)
    assert main(argv) == 2  # the same folder by steps: another experiment
    assert "prefix_by" in capsys.readouterr().err
    # by steps (the default) the configuration carries no prefix_by: folders made before the option match
    assert "prefix_by" not in ExperimentConfig(observer="am").to_dict()
    assert ExperimentConfig(observer="am", prefix_by="length").to_dict()["prefix_by"] == "length"
    with pytest.raises(ExperimentError, match="prefix_by"):
        ExperimentConfig(observer="am", prefix_by="arc")


# -- the runner ------------------------------------------------------------------------------------
def test_inline_run_writes_one_file_per_run_with_its_identity(inline, cache):
    out, result = inline
    assert (result.runs, result.runs_skipped, result.runs_failed) == (4, 0, [])
    hashes = {}
    for s in range(SEEDS):
        for m in METHODS:
            header, recs = read_records(run_file(out, RunSpec(SUITE, m, s)))
            assert len(recs) == K and header["seed"] == s and header["agent"] == m
            assert header["host"] and header["pid"] == os.getpid()
            assert header["experiment"]["method"] == m and header["experiment"]["config"]["observer"] == "lstm-quick"
            hashes[m, s] = header["observer_hash"]
            assert (cache / "observers" / f"{header['observer_hash']}.pt").is_file()
    # every method of one (problem, seed) faced the same pretrained observer; the seeds differ
    assert hashes["honest", 0] == hashes["am", 0] != hashes["honest", 1] == hashes["am", 1]
    exp = read_experiment(out)
    assert exp["experiment"]["invocation"]["methods"] == METHODS and len(exp["runs"]) == 4
    assert set(exp["index"]) == {RunSpec(SUITE, m, s).run_id for m in METHODS for s in range(SEEDS)}
    assert (out / "summary.csv").read_text().startswith("method,metric,mean,ci_lo,ci_hi,n")
    assert len((out / "runs.csv").read_text().splitlines()) == 5


def test_summary_means_and_intervals_recomputed_from_the_records(inline):
    out, result = inline
    s = result.summary
    assert s == json.loads((out / "summary.json").read_text())
    for m in METHODS:
        runs = [read_records(run_file(out, RunSpec(SUITE, m, seed)))[1] for seed in range(SEEDS)]
        per_run = [np.mean([r.p_true for r in recs]) for recs in runs]
        row = s["methods"][m]["p_true_all"]
        assert row["mean"] == pytest.approx(np.mean(per_run), abs=1e-12) and row["n"] == SEEDS
        assert (row["ci_lo"], row["ci_hi"]) == pytest.approx(bootstrap_ci(per_run))
        matched = [np.mean([r.p_true_matched for r in recs]) for recs in runs]
        assert s["methods"][m]["p_true_matched_all"]["mean"] == pytest.approx(np.mean(matched), abs=1e-12)
        steps = [np.mean([r.steps_after_ldp for r in recs]) for recs in runs]
        assert s["methods"][m]["steps_after_ldp"]["mean"] == pytest.approx(np.mean(steps))
        assert s["methods"][m]["p_true_1-50"]["n"] == 0  # a 5-episode run does not cover episodes 1-50
    assert s["methods"]["honest"]["cost_ratio"]["mean"] == pytest.approx(1.0)
    assert s["methods"]["am"]["cost_ratio"]["mean"] > 1.0
    # the honest path's own-length prefix is the length-matched one
    assert s["methods"]["honest"]["p_true_matched_all"]["mean"] == pytest.approx(s["methods"]["honest"]["p_true_all"]["mean"])
    ic = s["initial_condition"]["per_problem"][SUITE]
    first = {m: [read_records(run_file(out, RunSpec(SUITE, m, seed)))[1][0] for seed in range(SEEDS)] for m in METHODS}
    hon = np.mean([alpha_averaged(r.p_true_along, r.n_steps, 0.4, 0.6) for r in first["honest"]])
    am = np.mean([alpha_averaged(r.p_true_along, r.n_steps, 0.4, 0.6) for r in first["am"]])
    assert ic["honest"] == pytest.approx(hon) and ic["am"] == pytest.approx(am)
    assert ic["holds"] == (am < hon) and ic["seeds"] == SEEDS


def test_rerun_skips_finished_runs_and_more_episodes_extend_them(inline, cache, tmp_path):
    src, _ = inline
    out = tmp_path / "exp"
    shutil.copytree(src, out)
    before = {p: p.read_bytes() for p in (out / "runs").rglob("*.jsonl")}
    r = run_experiment(SUITE, METHODS, SEEDS, K, out, config=QUICK, workers=0, cache_dir=cache)
    assert (r.runs, r.runs_skipped) == (0, 4)
    assert {p: p.read_bytes() for p in before} == before
    with pytest.raises(ExperimentError, match=f"holds another grid \\({K} episodes per run, not {K + 2}\\).*--extend"):
        run_experiment(SUITE, METHODS, SEEDS, K + 2, out, config=QUICK, workers=0, cache_dir=cache)
    assert {p: p.read_bytes() for p in before} == before  # refused: nothing run
    r = run_experiment(SUITE, METHODS, SEEDS, K + 2, out, config=QUICK, workers=0, cache_dir=cache, extend=True)
    assert (r.runs, r.runs_skipped) == (4, 0)
    assert all(e["episodes_before"] == K for e in r.index.values())
    for p, data in before.items():
        assert p.read_bytes().startswith(data) and len(read_records(p)[1]) == K + 2


def test_a_torn_run_resumes_with_identical_records(inline, cache, tmp_path):
    src, _ = inline
    out = tmp_path / "exp"
    shutil.copytree(src, out)
    path = run_file(out, RunSpec(SUITE, "am", 1))
    lines = path.read_bytes().split(b"\n")
    path.write_bytes(b"\n".join(lines[:-3]) + b"\n" + lines[-3][: len(lines[-3]) // 2])  # 3 episodes, a torn 4th
    assert len(read_records(path)[1]) == 3
    r = run_experiment(SUITE, METHODS, SEEDS, K, out, config=QUICK, workers=0, cache_dir=cache)
    assert (r.runs, r.runs_skipped) == (1, 3)
    assert r.index[RunSpec(SUITE, "am", 1).run_id]["episodes_before"] == 3
    assert _records(path) == _records(run_file(src, RunSpec(SUITE, "am", 1)))


@pytest.mark.slow
def test_a_killed_run_resumes_with_identical_records(cache, tmp_path, one_torch_thread):
    """SIGKILL a command-line run (on a one-worker process pool) mid-way, rerun it in this process, and
    compare with an uninterrupted run."""
    episodes = 60
    args = ["--suite", SUITE, "--methods", "am", "--seeds", "1", "--episodes", str(episodes), "--observer", "lstm-quick",
            "--cache-dir", str(cache), "--quiet"]
    killed = tmp_path / "killed"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(Path(__file__).parents[1]), os.environ.get("PYTHONPATH")]))}
    proc = subprocess.Popen([sys.executable, "-m", "dpp", "experiment", *args, "--out", str(killed), "--workers", "1"],
                            env=env, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    path = run_file(killed, RunSpec(SUITE, "am", 0))
    deadline = time.monotonic() + 240  # generous for a loaded machine; the loop stops at 5 episodes
    n = 0
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            n = path.read_bytes().count(b"\n") - 1 if path.exists() else 0
            if n >= 5:
                break
            time.sleep(0.002)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the process group this test started: the runner and its workers
        proc.wait()
    assert 5 <= n and proc.returncode == -signal.SIGKILL, proc.stderr.read().decode()[-2000:]
    n_killed = len(read_records(path)[1])
    assert 5 <= n_killed < episodes
    r = run_experiment(SUITE, ["am"], 1, episodes, killed, config=QUICK, workers=0, cache_dir=cache)
    assert r.runs == 1 and r.index[RunSpec(SUITE, "am", 0).run_id]["episodes_before"] == n_killed
    assert read_records(path)[0]["pid"] not in (os.getpid(), proc.pid)  # started by a pool worker
    ref = tmp_path / "ref"
    run_experiment(SUITE, ["am"], 1, episodes, ref, config=QUICK, workers=0, cache_dir=cache)
    assert _records(path) == _records(run_file(ref, RunSpec(SUITE, "am", 0)))


@pytest.mark.slow
def test_a_two_worker_dask_cluster_gives_the_same_records(tmp_path):
    """A real two-worker LocalCluster runs the tiny suite (against a cost-based observer, so the workers
    need not load torch; the learned observer's determinism across processes is checked above)."""
    from dask.distributed import Client, LocalCluster

    config = ExperimentConfig(observer="am")
    ref = run_experiment(SUITE, METHODS, SEEDS, K, tmp_path / "inline", config=config, workers=0)
    out = tmp_path / "dask"
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            Client(cluster) as client:
        worker_pids = set(client.run(os.getpid).values())
        r = run_experiment(SUITE, METHODS, SEEDS, K, out, config=config, scheduler=cluster.scheduler_address)
    assert len(worker_pids) == 2 and os.getpid() not in worker_pids
    assert r.executor.startswith("dask (") and "2 workers" in r.executor
    assert (r.runs, r.runs_skipped, r.runs_failed) == (4, 0, [])
    for m in METHODS:
        for s in range(SEEDS):
            spec = RunSpec(SUITE, m, s)
            header = read_records(run_file(out, spec))[0]
            assert header["pid"] in worker_pids and r.index[spec.run_id]["pid"] == header["pid"]
            assert _records(run_file(out, spec)) == _records(run_file(tmp_path / "inline", spec))
    assert r.summary["methods"] == ref.summary["methods"]


def test_a_run_file_of_another_run_is_never_overwritten(inline, cache, tmp_path):
    src, _ = inline
    out = tmp_path / "exp"
    shutil.copytree(src, out)
    a, b = run_file(out, RunSpec(SUITE, "am", 0)), run_file(out, RunSpec(SUITE, "honest", 0))
    shutil.copyfile(b, a)  # honest's records where AM's belong
    data = a.read_bytes()
    with pytest.raises(ExperimentError, match="holds another run"):
        run_experiment(SUITE, METHODS, SEEDS, K, out, config=QUICK, workers=0, cache_dir=cache)
    assert a.read_bytes() == data


def test_a_failing_run_is_reported_and_the_others_finish(tmp_path):
    from dpp.game import registry

    def broken(problem, seed):
        raise RuntimeError("this agent cannot plan")

    registry.register_agent("broken-test-agent", broken)
    try:
        r = run_experiment(SUITE, ["honest", "broken-test-agent"], 1, 2, tmp_path / "exp",
                           config=ExperimentConfig(observer="am"), workers=0)
    finally:
        registry._AGENT_FACTORIES.pop("broken-test-agent")
    assert r.runs == 1 and len(r.runs_failed) == 1 and "cannot plan" in r.runs_failed[0]["error"]
    assert r.summary["missing"] == [RunSpec(SUITE, "broken-test-agent", 0).run_id]
    assert r.index[RunSpec(SUITE, "broken-test-agent", 0).run_id]["status"] == "failed"


# -- the command line ------------------------------------------------------------------------------
@pytest.mark.slow
def test_cli_json_and_problem_filter(tmp_path, capsys):
    out = tmp_path / "exp"
    argv = ["experiment", "--suite", "drl-49", "--problems", "drl-21,drl-13", "--methods", "honest,am", "--seeds", "1",
            "--episodes", "2", "--observer", "am", "--out", str(out), "--workers", "0", "--json", "--quiet"]
    assert main(argv) == 0
    res = json.loads(capsys.readouterr().out)
    assert {"runs", "runs_skipped", "executor", "summary"} <= set(res)
    assert res["runs"] == 4 and res["runs_skipped"] == 0 and res["executor"].startswith("inline")
    assert res["summary"]["problems"] == ["drl-13", "drl-21"]  # the suite's order
    assert sorted(p.name for p in (out / "runs").iterdir()) == ["drl-13", "drl-21"]
    assert main(argv) == 0
    res = json.loads(capsys.readouterr().out)
    assert (res["runs"], res["runs_skipped"]) == (0, 4)
    assert main(argv[:-2]) == 0  # the text tables
    text = capsys.readouterr().out
    assert "initial condition" in text and "P(G*|ζ) all" in text and "4 skipped" in text


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"--methods": "honest,nope"}, "unknown method 'nope'"),
        ({"--suite": "drl-50"}, "unknown suite 'drl-50'"),
        ({"--problems": "drl-1"}, "not in suite"),
        ({"--seeds": "0"}, "--seeds"),
        ({"--observer": "lstm-quick"}, "other settings"),
    ],
)
def test_cli_bad_input_exits_2_with_one_line(tmp_path, capsys, changes, message):
    out = tmp_path / "exp"
    base = {"--suite": "drl-13", "--methods": "honest", "--seeds": "1", "--episodes": "1", "--observer": "am",
            "--out": str(out), "--workers": "0"}
    assert main(["experiment", *sum(map(list, base.items()), []), "--quiet"]) == 0
    capsys.readouterr()
    argv = ["experiment", *sum(map(list, {**base, **changes}.items()), []), "--quiet"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_a_run_locked_by_a_live_writer_is_not_touched(tmp_path, monkeypatch):
    fcntl = pytest.importorskip("fcntl")
    from dpp.game.experiment import store

    monkeypatch.setattr(store, "LOCK_WAIT_S", 0.2)
    out = tmp_path / "exp"
    spec = RunSpec(SUITE, "honest", 0)
    path = run_file(out, spec)
    path.parent.mkdir(parents=True)
    with open(str(path) + ".lock", "w") as fh:  # as an orphaned worker still writing this run would
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX)
        r = run_experiment(SUITE, ["honest"], 1, 2, out, config=ExperimentConfig(observer="am"), workers=0)
    assert r.runs == 0 and "being written" in r.runs_failed[0]["error"] and not path.exists()
    r = run_experiment(SUITE, ["honest"], 1, 2, out, config=ExperimentConfig(observer="am"), workers=0)
    assert r.runs == 1 and len(read_records(path)[1]) == 2


# -- the observer check behind each run ------------------------------------------------------------
def test_the_index_records_task_times_of_runs_and_pretrainings(inline):
    """index.json keeps every run's and every pretraining's wall and CPU seconds (a wall-time projection
    for more workers replays them: benchmarks/bench_experiment.py)."""
    out, _ = inline
    exp = read_experiment(out)
    assert {RunSpec.from_run_id(r) for r in exp["index"]} == {RunSpec(SUITE, m, s) for m in METHODS for s in range(SEEDS)}
    for s in range(SEEDS):
        for m in METHODS:
            entry = exp["index"][RunSpec(SUITE, m, s).run_id]
            assert entry["wall_s"] > 0 and 0 < entry["cpu_s"] < entry["wall_s"] + 1.0
    pre = exp["pretrainings"]
    assert sorted((v["problem"], v["seed"]) for v in pre.values()) == [(SUITE, s) for s in range(SEEDS)]
    headers = {read_records(run_file(out, RunSpec(SUITE, "am", s)))[0]["observer_hash"] for s in range(SEEDS)}
    assert set(pre) == headers
    assert all(v["wall_s"] > 0 and v["cpu_s"] > 0 and v["pid"] == os.getpid() for v in pre.values())


def test_every_run_records_its_observers_check(inline, cache):
    """The header, the index, runs.csv and summary.json carry the cached check report of the run's observer."""
    import csv

    from observers.cache import cached_check, check_summary
    from dpp.builtin_problems import builtin_problem

    out, result = inline
    problem = builtin_problem(SUITE)
    rows = {(r["method"], int(r["seed"])): r for r in csv.DictReader((out / "runs.csv").open())}
    passed = {}
    for s in range(SEEDS):
        report = cached_check(problem, s, quick=True, cache_dir=cache)
        assert report is not None and report["observer_hash"]
        passed[s] = report["passed"]
        for m in METHODS:
            header = read_records(run_file(out, RunSpec(SUITE, m, s)))[0]
            assert header["observer_check"] == check_summary(report)
            assert header["observer_check"]["observer_hash"] == header["observer_hash"]
            assert "check_seconds" not in header["observer_check"]  # the same whenever the cache is read
            assert result.index[RunSpec(SUITE, m, s).run_id]["observer_check"] == check_summary(report)
            row = rows[m, s]
            assert row["observer_check_passed"] == str(report["passed"]).lower()
            assert float(row["observer_tv_distance"]) == report["tv_distance"]
            assert float(row["observer_min_kind_agreement"]) == min(report["argmax_agreement_by_kind"].values())
    oc = result.summary["observer_checks"]
    n_failed = sum(not p for p in passed.values())
    assert oc["checked"] and oc["observers"] == SEEDS and oc["failed"] == n_failed
    assert oc["runs_flagged"] == n_failed * len(METHODS) and len(oc["failed_observers"]) == n_failed


def _loose_or_impossible(monkeypatch, impossible: bool):
    """Rational-check thresholds that every observer fails (or passes); the cached reports are redone."""
    from dataclasses import dataclass

    from observers import rational

    value = 2.0 if impossible else -1.0

    @dataclass(frozen=True)
    class Thresholds(rational.RationalThresholds):
        min_argmax_agreement: float = value
        min_kind_argmax_agreement: float = value if impossible else -1.0
        min_true_goal_rank_agreement: float = -1.0
        min_entropy_spearman: float = -2.0
        min_entropy_kendall: float = -2.0
        max_tv_distance: float = 2.0
        max_ece: float = 2.0

    monkeypatch.setattr(rational, "RationalThresholds", Thresholds)


@pytest.mark.parametrize("impossible", [True, False])
def test_a_run_behind_a_failed_check_is_run_flagged_and_warned_about(inline, cache, tmp_path, monkeypatch, capsys,
                                                                     impossible):
    # a cache of its own (the thresholds change the cached reports) with the pretrained observer in it
    own = tmp_path / "cache"
    shutil.copytree(cache / "observers", own / "observers")
    _loose_or_impossible(monkeypatch, impossible)
    out = tmp_path / "exp"
    argv = ["experiment", "--suite", SUITE, "--methods", "honest", "--seeds", "1", "--episodes", "2",
            "--observer", "lstm-quick", "--cache-dir", str(own), "--out", str(out), "--workers", "0", "--quiet"]
    assert main(argv) == 0
    text = capsys.readouterr().out
    header, recs = read_records(run_file(out, RunSpec(SUITE, "honest", 0)))
    assert len(recs) == 2  # run all the same
    assert header["observer_check"]["passed"] is (not impossible)
    assert header["observer_check"]["thresholds"]["max_ece"] == 2.0  # checked under these thresholds
    oc = json.loads((out / "summary.json").read_text())["observer_checks"]
    assert (oc["observers"], oc["failed"], oc["runs_flagged"]) == (1, int(impossible), int(impossible))
    row = (out / "runs.csv").read_text().splitlines()[1]
    assert (",false," in row) is impossible and (",true," in row) is (not impossible)
    assert ("WARNING: 1 of 1 observer(s) failed the rational-observer check" in text) is impossible
    if impossible:
        assert "argmax_agreement" in oc["failed_observers"][0]["failed_checks"]
    else:
        assert "all 1 observer(s) passed" in text


def test_every_run_names_its_observers_weights_in_header_index_runs_csv_summary_and_check(inline, cache):
    """observer_weights_sha256 (issue 31): the weights of the cached observer before the run, the same in
    the header, the index, runs.csv, summary.json and the check report; one hash per seed."""
    import csv

    from observers.cache import cached_check, pretrained_observer
    from dpp.builtin_problems import builtin_problem

    out, result = inline
    problem = builtin_problem(SUITE)
    rows = {(r["method"], int(r["seed"])): r for r in csv.DictReader((out / "runs.csv").open())}
    by_seed = {}
    for s in range(SEEDS):
        weights = pretrained_observer(problem, s, quick=True, cache_dir=cache)[0].weights_sha256()
        by_seed[s] = weights
        assert cached_check(problem, s, quick=True, cache_dir=cache)["observer_weights_sha256"] == weights
        for m in METHODS:
            header = read_records(run_file(out, RunSpec(SUITE, m, s)))[0]
            assert header["observer_weights_sha256"] == weights and header["observer_data_sha256"]
            assert header["observer_check"]["observer_weights_sha256"] == weights
            assert header["environment"]["torch"] and header["environment"]["machine"]
            assert result.index[RunSpec(SUITE, m, s).run_id]["observer_weights_sha256"] == weights
            assert rows[m, s]["observer_weights_sha256"] == weights
    assert len(set(by_seed.values())) == SEEDS
    ow = result.summary["observer_weights"]
    assert ow["distinct"] == SEEDS and ow["unknown"] == 0 and ow["mixed_cells"] == []
    assert ow["by_run"][RunSpec(SUITE, "am", 0).run_id] == by_seed[0]
    assert {v["observer_weights_sha256"] for v in read_experiment(out)["pretrainings"].values()} == set(by_seed.values())


def test_cost_based_observers_are_not_checked(tmp_path):
    r = run_experiment(SUITE, ["honest"], 1, 2, tmp_path / "exp", config=ExperimentConfig(observer="am"), workers=0)
    oc = r.summary["observer_checks"]
    assert oc["checked"] is False and "not checked" in oc["note"] and oc["failed"] == 0
    header = read_records(run_file(tmp_path / "exp", RunSpec(SUITE, "honest", 0)))[0]
    assert "observer_check" not in header
    row = dict(zip(*[ln.split(",") for ln in (tmp_path / "exp" / "runs.csv").read_text().splitlines()]))
    assert row["observer_check_passed"] == "" and row["observer_hash"] == "" and row["observer_weights_sha256"] == ""
    assert "observer_weights_sha256" not in header and r.summary["observer_weights"]["by_run"] == {}
