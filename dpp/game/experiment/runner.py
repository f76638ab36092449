"""The runner: plan a suite's grid of runs, classify each from its file, pretrain the observers, run the
rest on an executor and write the summary (:func:`run_experiment`)."""

from __future__ import annotations

import os
import time
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable

import numpy as np

from dpp.builtin_problems import builtin_problem
from dpp.fileio import as_read_back, json_text, to_plain, write_atomic
from dpp.problem import Problem
from dpp.suites import suite_problems

from ..protocol import read_records
from ..registry import agent_factory, method_file_name
from ..stats import DEFAULT_RESAMPLES
from .config import EXPERIMENT_FORMAT, ExperimentConfig, ExperimentError, RunSpec, _identity, run_file
from .executors import _Dask, _default_workers, _Inline, _LocalPool
from .store import _file_state, _load_json
from .summary import _initial_csv, _runs_csv, _summary_csv, observer_checks, run_metrics, summarize_experiment
from .tasks import _check_line, _check_ready, _observer_key, _pretrain_task, _run_task

__all__ = ["ExperimentResult", "plan_runs", "run_experiment"]


@dataclass
class ExperimentResult:
    """What :func:`run_experiment` did.

    Attributes
    ----------
    runs : int
        Runs executed (started or resumed) by this call and finished.
    runs_skipped : int
        Runs already finished in the folder.
    runs_failed : list of dict
        ``{"run", "error"}`` of runs that raised (the others went on).
    executor : str
        Which executor ran them.
    summary : dict
        :func:`summarize_experiment` over the finished runs of this call's grid.
    out_dir : Path
    wall_s : float
    """

    runs: int
    runs_skipped: int
    runs_failed: list[dict]
    executor: str
    summary: dict
    out_dir: Path
    wall_s: float
    index: dict = field(default_factory=dict, repr=False)

    def to_dict(self) -> dict:
        return {"runs": self.runs, "runs_skipped": self.runs_skipped, "runs_failed": self.runs_failed,
                "executor": self.executor, "summary": self.summary, "out": str(self.out_dir), "wall_s": self.wall_s}


def plan_runs(suite: str, methods: Iterable[str], seeds: int | Iterable[int], problems: Iterable[str] | None = None) -> tuple[list[str], list[str], list[int], list[RunSpec]]:
    """The grid of an experiment: ``(problems, methods, seeds, runs)``.

    ``seeds`` is a count ``N`` (seeds ``0 .. N-1``) or a list of seeds; ``problems`` restricts the
    suite to those of its problems.

    Raises
    ------
    UnknownSuiteError, UnknownMethodError, ExperimentError
        An unknown suite or method, a problem not
        in the suite, an empty or repeated list.
    """
    names = list(suite_problems(suite))
    if problems is not None:
        wanted = [p.strip() for p in problems if p.strip()]
        unknown = [p for p in wanted if p not in names]
        if unknown:
            raise ExperimentError(f"problem(s) {', '.join(unknown)} are not in suite {suite!r} ({', '.join(names)})")
        if not wanted:
            raise ExperimentError("--problems lists no problem")
        names = [p for p in names if p in wanted]
    methods = [m.strip() for m in methods if m.strip()]
    if not methods:
        raise ExperimentError("no methods given; e.g. --methods honest,am,deam")
    if len(set(methods)) != len(methods):
        raise ExperimentError(f"methods {methods} repeat a name")
    for m in methods:
        agent_factory(m)  # raises UnknownMethodError by name (and for bad settings in the name)
    files: dict[str, str] = {}
    for m in methods:
        other = files.setdefault(method_file_name(m), m)
        if other != m:
            raise ExperimentError(f"methods {other!r} and {m!r} would share the run file name "
                                  f"{method_file_name(m)!r}; rename one")
    if isinstance(seeds, (int, np.integer)):
        if seeds < 1:
            raise ExperimentError(f"seeds must be at least 1, got {seeds}")
        seeds = list(range(int(seeds)))
    else:
        seeds = [int(s) for s in seeds]
        if not seeds or len(set(seeds)) != len(seeds) or min(seeds) < 0:
            raise ExperimentError(f"seeds {seeds} must be distinct non-negative integers")
    runs = [RunSpec(p, m, s) for p in names for s in seeds for m in methods]
    return names, methods, seeds, runs


def run_experiment(
    suite: str,
    methods: Iterable[str],
    seeds: int | Iterable[int],
    episodes: int,
    out_dir: str | os.PathLike,
    *,
    problems: Iterable[str] | None = None,
    config: ExperimentConfig | None = None,
    workers: int | None = None,
    scheduler=None,
    cache_dir: str | os.PathLike | None = None,
    log: Callable[[str], None] | None = None,
    confidence: float = 0.95,
    n_resamples: int = DEFAULT_RESAMPLES,
) -> ExperimentResult:
    """Run (or resume) an experiment and write its summary (module docstring).

    Parameters
    ----------
    suite : str
        A suite name (:func:`dpp.suites.suite_problems`).
    methods : iterable of str
        Agent names (:func:`dpp.game.registry.agent_methods`), possibly with settings (``demp:M=4``,
        :func:`dpp.game.registry.parse_method`): each name is a method of its own.
    seeds : int or iterable of int
        ``N`` (seeds ``0 .. N-1``) or the seeds.
    episodes : int
        ``K`` episodes per run.
    out_dir : path
        The output folder (created if missing; its parent must exist).
    problems : iterable of str, optional
        Restrict the suite to these of its problems.
    config : ExperimentConfig, optional
        Observer and protocol settings (default: the learned ``lstm`` observer, α ∈ [0.4, 0.6]).
    workers : int, optional
        Local worker processes (default: the number of cores); 0 runs everything in this process.
    scheduler : str or dask.distributed.Client, optional
        A Dask scheduler address (``tcp://host:port``) or client, instead of the local pool.
    cache_dir : path, optional
        The pretrained-observer cache (default ``out_dir``: observers in ``out_dir/observers``).
    log : callable, optional
        ``log(str)`` for one line per finished task.
    confidence, n_resamples
        Of the bootstrap intervals in the summary.

    Returns
    -------
    ExperimentResult

    Raises
    ------
    UnknownSuiteError, UnknownMethodError, ExperimentError
        Bad grid or settings, or ``out_dir`` holds runs of another configuration (nothing is run).
    """
    t_start = time.perf_counter()
    config = config or ExperimentConfig()
    if int(episodes) != episodes or episodes < 1:
        raise ExperimentError(f"episodes must be a positive integer, got {episodes!r}")
    episodes = int(episodes)
    names, methods, seeds, runs = plan_runs(suite, methods, seeds, problems)
    if workers is not None and scheduler is not None:
        raise ExperimentError("give either workers (a local pool) or a Dask scheduler, not both")
    if workers is not None and (int(workers) != workers or workers < 0):
        raise ExperimentError(f"workers must be an integer >= 0, got {workers!r}")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ExperimentError(f"{out} is a file; give a folder for the experiment's output")
    if not out.exists():
        if not out.parent.is_dir():
            raise ExperimentError(f"cannot create {out}: its folder {out.parent} does not exist; create it first")
        out.mkdir()
    cache = str(Path(cache_dir) if cache_dir is not None else out)
    say = log or (lambda _msg: None)

    # One configuration per folder: a rerun may extend the grid, not change the settings.
    exp_path = out / "experiment.json"
    old = _load_json(exp_path)
    if old is not None and as_read_back(old.get("config")) != as_read_back(config.to_dict()):
        diff = sorted(k for k in config.to_dict() if as_read_back(old.get("config", {}).get(k)) != as_read_back(config.to_dict()[k]))
        raise ExperimentError(f"{out} holds an experiment with other settings ({', '.join(diff)}); use another --out folder")
    invocation = {"suite": suite, "problems": names, "methods": methods, "seeds": seeds, "episodes": episodes}
    write_atomic(exp_path, json_text({"format": EXPERIMENT_FORMAT, "config": config.to_dict(), "invocation": invocation}))

    index_path = out / "index.json"
    old_index = _load_json(index_path) or {}
    index: dict[str, dict] = old_index.get("runs", {})
    # observer key -> where and how long its pretraining (and check) ran: the task durations a
    # wall-time projection for more workers needs (benchmarks/bench_experiment.py)
    pretrainings: dict[str, dict] = old_index.get("observers", {})
    results: dict[RunSpec, dict] = {}
    checks: dict[RunSpec, dict | None] = {}  # the observer check behind each finished run
    todo: list[RunSpec] = []
    skipped = 0
    problem_cache: dict[str, Problem] = {}

    def problem_of(name: str) -> Problem:
        if name not in problem_cache:
            problem_cache[name] = builtin_problem(name)
        return problem_cache[name]

    # Classify every run from its file (never from the index): finished, torn/short, or foreign.
    for spec in runs:
        path = run_file(out, spec)
        header, n = _file_state(path)
        if header is None:
            todo.append(spec)
            continue
        ident = as_read_back(header.get("experiment"))
        if ident != as_read_back(_identity(spec, config)):
            raise ExperimentError(f"{path} holds another run ({header.get('experiment')!r}); move it away or use another --out")
        if n < episodes:
            todo.append(spec)
            continue
        skipped += 1
        entry = index.get(spec.run_id, {})
        checks[spec] = header.get("observer_check") or entry.get("observer_check")
        if checks[spec] is None and config.learned:  # a run written before runs recorded their check
            from observers.cache import cached_check, check_summary

            found = cached_check(problem_of(spec.problem), spec.seed, quick=config.observer == "lstm-quick",
                                 cache_dir=cache)
            checks[spec] = check_summary(found) if found else None
        st = path.stat()
        stamp = [st.st_size, st.st_mtime_ns, episodes]
        if entry.get("stamp") == stamp and entry.get("metrics"):
            results[spec] = entry["metrics"]
        else:
            _, records = read_records(path)
            results[spec] = run_metrics(records[:episodes], problem_of(spec.problem), config.prefix_range)
            index[spec.run_id] = {**entry, "file": spec.relpath(), "status": "finished", "stamp": stamp,
                                  "metrics": results[spec]}
        index[spec.run_id]["status"] = "finished"
        if checks[spec] is not None:
            index[spec.run_id]["observer_check"] = checks[spec]

    executor = (_Dask(scheduler) if scheduler is not None else
                _Inline() if workers == 0 else _LocalPool(workers or _default_workers()))
    failed: list[dict] = []
    done_runs = 0
    last_write = 0.0

    def write_index(force: bool = False) -> None:
        nonlocal last_write
        if force or time.monotonic() - last_write > 2.0:
            write_atomic(index_path, json_text({"format": EXPERIMENT_FORMAT, "runs": index, "observers": pretrainings}))
            last_write = time.monotonic()

    try:
        factories = {m: agent_factory(m, config.deam_warmup) for m in methods}
        pending: dict = {}  # future -> ("pretrain", [specs]) | ("run", spec)
        groups: dict[str, list[RunSpec]] = defaultdict(list)
        for spec in todo:
            run_file(out, spec).parent.mkdir(parents=True, exist_ok=True)

        def submit_run(spec: RunSpec) -> None:
            fut = executor.submit(_run_task, spec, config, episodes, str(run_file(out, spec)), cache, factories[spec.method],
                                  executor.runner_pid)
            pending[fut] = ("run", spec)
            index.setdefault(spec.run_id, {}).update({"file": spec.relpath(), "status": "submitted"})

        if config.learned:
            quick = config.observer == "lstm-quick"
            for spec in todo:  # one pretraining task per observer (cache key), then its runs
                groups[_observer_key(problem_of(spec.problem), spec.seed, quick)].append(spec)
            for key, specs in groups.items():
                if _check_ready(problem_of(specs[0].problem), specs[0].seed, quick, cache):
                    for spec in specs:
                        submit_run(spec)
                else:
                    fut = executor.submit(_pretrain_task, specs[0].problem, specs[0].seed, quick, cache)
                    pending[fut] = ("pretrain", specs)
        else:
            for spec in todo:
                submit_run(spec)
        total = len(todo)
        while pending:
            done, _ = executor.wait_first(list(pending))
            for fut in done:
                kind, what = pending.pop(fut)
                try:
                    res = fut.result()
                except Exception as exc:  # one failed task must not stop the others
                    specs = what if kind == "pretrain" else [what]
                    for spec in specs:
                        msg = f"{type(exc).__name__}: {exc}"
                        failed.append({"run": spec.run_id, "error": msg})
                        index.setdefault(spec.run_id, {}).update({"file": spec.relpath(), "status": "failed", "error": msg})
                        say(f"FAILED {spec.problem} {spec.method} seed {spec.seed}: {msg}")
                    continue
                if kind == "pretrain":
                    verb = "pretrained" if res["trained"] else "found"
                    if res["trained"]:
                        pretrainings[res["observer_hash"]] = {
                            "problem": what[0].problem, "seed": what[0].seed, "host": res["host"], "pid": res["pid"],
                            "wall_s": res["wall_s"], "cpu_s": res.get("cpu_s")}
                    say(f"{verb} observer {res['observer_hash']} for {what[0].problem} seed {what[0].seed} "
                        f"in {res['wall_s']:.1f} s on {res['host']}:{res['pid']}; {_check_line(res['observer_check'])}")
                    for spec in what:
                        submit_run(spec)
                    continue
                spec = what
                path = run_file(out, spec)
                st = path.stat()
                results[spec] = res["metrics"]
                checks[spec] = res.get("observer_check")
                done_runs += 1
                index[spec.run_id] = {"file": spec.relpath(), "status": "finished", "host": res["host"], "pid": res["pid"],
                                      "wall_s": res["wall_s"], "cpu_s": res.get("cpu_s"),
                                      "episodes_before": res["episodes_before"],
                                      "observer_hash": res["observer_hash"], "observer_check": checks[spec],
                                      "stamp": [st.st_size, st.st_mtime_ns, episodes], "metrics": res["metrics"]}
                resumed = f" (resumed after {res['episodes_before']})" if res["episodes_before"] else ""
                flag = "" if not checks[spec] or checks[spec].get("passed") else " [observer FAILED its check]"
                say(f"[{done_runs + len(failed)}/{total}] {spec.problem} {spec.method} seed {spec.seed}: "
                    f"{episodes} episodes{resumed} in {res['wall_s']:.1f} s on {res['host']}:{res['pid']}{flag}")
                write_index()
    except BaseException:
        executor.close(cancel=True)
        write_index(force=True)
        raise
    executor.close()
    write_index(force=True)

    summary = summarize_experiment(results, methods, names, seeds, confidence, n_resamples)
    summary.update({"suite": suite, "problems": names, "seeds": seeds, "episodes": episodes, "config": config.to_dict(),
                    "method_order": methods, "observer_checks": observer_checks(checks, config)})
    write_atomic(out / "summary.json", json_text(summary))
    write_atomic(out / "summary.csv", _summary_csv(summary))
    write_atomic(out / "runs.csv", _runs_csv(results, index, checks))
    write_atomic(out / "initial_condition.csv", _initial_csv(summary))
    return ExperimentResult(done_runs, skipped, failed, executor.description, to_plain(summary, nan_as_none=True, unknown=None), out,
                            time.perf_counter() - t_start, index)
