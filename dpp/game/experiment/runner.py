"""The runner: take an experiment's spec (:class:`~dpp.game.experiment.spec.ExperimentSpec`), classify each
of its runs from its file, pretrain the observers, run the rest on an executor and write the summary
(:func:`run_experiment`)."""

from __future__ import annotations

import functools
import os
import sys
import time
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable

from dpp.builtin_problems import builtin_problem
from dpp.errors import Interrupted
from dpp.fileio import json_text, to_plain, write_atomic
from dpp.problem import Problem

from ..observers import pretraining_recipe
from ..registry import agent_factory
from dpp.stats import DEFAULT_RESAMPLES
from .config import ExperimentConfig, ExperimentError, RunSpec, run_file
from .spec import ExperimentSpec, plan_runs
from .executors import check_executor_args, drain, make_executor
from .store import RunStore
from .summary import observer_checks, observer_weights, summarize_experiment
from .tables import _initial_csv, _runs_csv, _summary_csv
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


def run_experiment(
    spec: ExperimentSpec | str,
    *grid,
    methods: Iterable[str] | None = None,
    seeds: int | Iterable[int] | None = None,
    episodes: int | None = None,
    out_dir: str | os.PathLike | None = None,
    problems: Iterable[str] | None = None,
    config: ExperimentConfig | None = None,
    workers: int | None = None,
    scheduler=None,
    cache_dir: str | os.PathLike | None = None,
    log: Callable[[str], None] | None = None,
    confidence: float = 0.95,
    n_resamples: int = DEFAULT_RESAMPLES,
    extend: bool = False,
    progress: bool = False,
    observers_from: str | os.PathLike | None = None,
) -> ExperimentResult:
    """Run (or resume) an experiment and write its summary (module docstring of :mod:`dpp.game.experiment`).

    Called ``run_experiment(spec, out_dir, ...)`` with an :class:`ExperimentSpec`, or with the grid
    spelled out, ``run_experiment(suite, methods, seeds, episodes, out_dir, problems=..., config=...,
    ...)``, which builds that spec (:class:`ExperimentSpec` says what each part is).

    Parameters
    ----------
    spec : ExperimentSpec or str
        The experiment, or its suite name (then ``grid`` holds methods, seeds, episodes and out_dir).
    out_dir : path
        The output folder (created if missing; its parent must exist).
    problems, config
        Of the spelled-out form only: the spec's problems and configuration.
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
    extend : bool
        ``out_dir`` holds an experiment of another grid (episodes, methods, problems, seeds): grow it to
        the union of both (at the larger episode count) and run all of it, instead of refusing
        (:meth:`RunStore.claim`).  The summary always covers the folder's whole grid.
    progress : bool
        A tqdm bar on stderr over the tasks (observer pretrainings and runs), with a first line saying
        what is about to run; ``log`` lines are written above it.
    observers_from : path, optional
        The pretrained observers to use: a bundle (``.tar.xz`` of ``python -m dpp observer bundle``), a
        folder holding ``<key>.pt`` or ``observers/<key>.pt`` (e.g. another experiment folder): copied into
        the cache before the runs (:func:`dpp.game.observer_bundle.observers_from`), so that every run
        faces those very weights and none is pretrained here; a missing one, or one whose weights are not
        those its manifest (or its folder's runs) recorded, is refused before anything runs.

    Returns
    -------
    ExperimentResult

    Raises
    ------
    UnknownSuiteError, UnknownMethodError, ExperimentError
        Bad grid or settings, or ``out_dir`` holds runs of another configuration or (without
        ``extend``) another grid: nothing is run, and the message names the difference.
    """
    t_start = time.perf_counter()
    spec, out_dir = _spec_of(spec, grid, (methods, seeds, episodes, out_dir), problems, config)
    config = spec.config
    check_executor_args(workers, scheduler)
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ExperimentError(f"{out} is a file; give a folder for the experiment's output")
    _make_folder(out)
    cache = str(Path(cache_dir) if cache_dir is not None else out)
    store = RunStore(out, config, spec.episodes)
    spec = spec.with_grid(store.claim(spec.grid(), extend=extend))  # extended on purpose: the folder's whole grid
    names, methods, seeds, runs = list(spec.problems), spec.method_names, list(spec.seeds), spec.runs
    problem_of = functools.lru_cache(maxsize=None)(builtin_problem)
    if observers_from is not None:
        if not config.learned:
            raise ExperimentError(f"observers_from applies to a learned observer, not {config.observer!r}")
        from ..observer_bundle import observers_from as import_observers  # checks the weights first

        imported = import_observers(observers_from, [(problem_of(p), s) for p in names for s in seeds],
                                    cache_dir=cache, **pretraining_recipe(config.observer))
        if log is not None:
            log(f"using {len(imported)} pretrained observer(s) from {observers_from}")
    todo, results, checks = store.classify(runs, problem_of, cache)
    skipped = len(runs) - len(todo)

    grid = _Grid(store, spec, cache, {m.text: agent_factory(m, config.deam_warmup) for m in spec.methods}, results,
                 checks, len(todo), log)
    try:
        with make_executor(workers, scheduler) as executor:
            pending = grid.submit_all(executor, todo, problem_of)
            grid.start_progress(progress, len(runs), executor.description)
            drain(executor, pending, grid.on_result, grid.on_failure)
    except KeyboardInterrupt:
        raise Interrupted(skipped + grid.done, len(runs), "runs", str(out)) from None
    finally:
        grid.close_progress()
        store.write_index(force=True)

    summary = summarize_experiment(results, methods, names, seeds, confidence, n_resamples)
    summary.update({"suite": spec.suite, "problems": names, "seeds": seeds, "episodes": spec.episodes,
                    "config": config.to_dict(), "method_order": methods, "observer_checks": observer_checks(checks, config),
                    "observer_weights": observer_weights(results, store.runs, config)})
    write_atomic(out / "summary.json", json_text(summary))
    write_atomic(out / "summary.csv", _summary_csv(summary))
    write_atomic(out / "runs.csv", _runs_csv(results, store.runs, checks))
    write_atomic(out / "initial_condition.csv", _initial_csv(summary))
    return ExperimentResult(grid.done, skipped, grid.failed, executor.description,
                            to_plain(summary, nan_as_none=True, unknown=None), out, time.perf_counter() - t_start,
                            store.runs)


def _spec_of(spec, grid: tuple, named: tuple, problems, config) -> tuple[ExperimentSpec, str | os.PathLike]:
    """The spec and output folder of :func:`run_experiment`'s two forms (``named``: the keyword values of
    methods, seeds, episodes and out_dir, each filling its positional place)."""
    if isinstance(spec, ExperimentSpec):
        if problems is not None or config is not None or any(v is not None for v in named[:3]):
            raise ExperimentError("methods, seeds, episodes, problems and config are part of the ExperimentSpec; "
                                  "give them there")
        out_dir = named[3]
        if len(grid) > 1 or (grid and out_dir is not None):
            raise TypeError("run_experiment(spec, out_dir, ...) takes the spec and the output folder only")
        out_dir = grid[0] if grid else out_dir
    else:
        if len(grid) > 4:
            raise TypeError("run_experiment(suite, methods, seeds, episodes, out_dir, ...) takes five parts")
        values = list(grid) + [None] * (4 - len(grid))
        for i, (key, value) in enumerate(zip(("methods", "seeds", "episodes", "out_dir"), named)):
            if value is not None:
                if values[i] is not None:
                    raise TypeError(f"run_experiment got {key} both by position and by keyword")
                values[i] = value
        methods, seeds, episodes, out_dir = values
        missing = [k for k, v in zip(("methods", "seeds", "episodes"), values) if v is None]
        if missing:
            raise TypeError(f"run_experiment(suite, methods, seeds, episodes, out_dir, ...): {', '.join(missing)} missing")
        spec = ExperimentSpec(spec, methods, seeds, episodes, problems, config or ExperimentConfig())
    if out_dir is None:
        raise TypeError("run_experiment needs the output folder (out_dir)")
    return spec, out_dir


def _make_folder(out: Path) -> None:
    """Create the output folder ``out`` if missing (its parent must exist)."""
    if not out.exists():
        if not out.parent.is_dir():
            raise ExperimentError(f"cannot create {out}: its folder {out.parent} does not exist; create it first")
        out.mkdir()


class _Grid:
    """The tasks of one call of :func:`run_experiment`: submits them (one pretraining per observer, then
    that observer's runs) and books each outcome in the store, the results and the log."""

    def __init__(self, store: RunStore, spec: ExperimentSpec, cache: str, factories: dict, results: dict,
                 checks: dict, total: int, say: Callable[[str], None] | None) -> None:
        self.store, self.spec, self.config, self.cache, self.factories = store, spec, spec.config, cache, factories
        self.results, self.checks, self.total = results, checks, total
        self._log = say
        self.say = say or (lambda _msg: None)
        self.done = 0
        self.failed: list[dict] = []
        self.executor = None
        self.pending: dict = {}  # future -> ("pretrain", [specs]) | ("run", spec)
        self.bar = None

    def start_progress(self, progress: bool, n_runs: int, where: str) -> None:
        """Say what is about to run, and open a bar over the tasks (``progress``); from here on the
        log's lines are written above the bar."""
        n_pre = sum(1 for kind, _ in self.pending.values() if kind == "pretrain")
        if progress:
            first = (f"; {n_pre} observer(s) to pretrain and check first "
                     f"({'seconds' if self.config.observer.endswith('-quick') else 'about a minute'} each)" if n_pre else "")
            torn = sum(1 for kind, what in self.pending.values() for spec in (what if kind == "pretrain" else [what])
                       if run_file(self.store.out, spec).is_file() and run_file(self.store.out, spec).stat().st_size)
            resumed = f"; {torn} of those to do resume from their records" if torn else ""
            print(f"{self.total} of {n_runs} run(s) to do ({n_runs - self.total} finished before{resumed}){first}; "
                  f"{where}", file=sys.stderr, flush=True)
            if n_pre + self.total:
                from tqdm import tqdm

                self.bar = tqdm(total=n_pre + self.total, desc="experiment", unit="task", file=sys.stderr)
                if self._log is not None:  # the log's lines above the bar, not through it
                    self.say = lambda msg: self.bar.write(msg, file=sys.stderr)

    def _tick(self) -> None:
        if self.bar is not None:
            self.bar.update(1)

    def close_progress(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None

    def submit_all(self, executor, todo: list[RunSpec], problem_of: Callable[[str], Problem]) -> dict:
        """Submit the first tasks; returns the pending map that :func:`drain` waits on (and runs join)."""
        self.executor = executor
        for spec in todo:
            run_file(self.store.out, spec).parent.mkdir(parents=True, exist_ok=True)
        if not self.config.learned:
            for spec in todo:
                self._submit_run(spec)
            return self.pending
        learned = self.config.observer
        groups: dict[str, list[RunSpec]] = defaultdict(list)
        for spec in todo:  # one pretraining task per observer (cache key), then its runs
            groups[_observer_key(problem_of(spec.problem), spec.seed, learned)].append(spec)
        for specs in groups.values():
            if _check_ready(problem_of(specs[0].problem), specs[0].seed, learned, self.cache):
                for spec in specs:
                    self._submit_run(spec)
            else:
                fut = executor.submit(_pretrain_task, specs[0].problem, specs[0].seed, learned, self.cache)
                self.pending[fut] = ("pretrain", specs)
        return self.pending

    def _submit_run(self, spec: RunSpec) -> None:
        fut = self.executor.submit(_run_task, spec, self.spec, str(run_file(self.store.out, spec)), self.cache,
                                   self.factories[spec.method], self.executor.runner_pid)
        self.pending[fut] = ("run", spec)
        self.store.submitted(spec)

    def on_failure(self, label: tuple, exc: Exception) -> None:
        """One failed task must not stop the others: its runs are booked as failed."""
        kind, what = label
        msg = f"{type(exc).__name__}: {exc}"
        for spec in (what if kind == "pretrain" else [what]):
            self.failed.append({"run": spec.run_id, "error": msg})
            self.store.failed(spec, msg)
            self.say(f"FAILED {spec.problem} {spec.method} seed {spec.seed}: {msg}")
            self._tick()
        if kind == "pretrain":
            self._tick()

    def on_result(self, label: tuple, res: dict) -> None:
        kind, what = label
        if kind == "pretrain":
            first = what[0]
            self.store.pretrained(first, res)
            self.say(f"{'pretrained' if res['trained'] else 'found'} observer {res['observer_hash']} for {first.problem} "
                     f"seed {first.seed} in {res['wall_s']:.1f} s on {res['host']}:{res['pid']}; "
                     f"{_check_line(res['observer_check'])}")
            for spec in what:
                self._submit_run(spec)
            self._tick()
            return
        spec = what
        self.results[spec] = res["metrics"]
        self.checks[spec] = res.get("observer_check")
        self.done += 1
        self.store.finished(spec, res)
        resumed = f" (resumed after {res['episodes_before']})" if res["episodes_before"] else ""
        check = self.checks[spec]
        flag = "" if not check or check.get("passed") else " [observer FAILED its check]"
        self.say(f"[{self.done + len(self.failed)}/{self.total}] {spec.problem} {spec.method} seed {spec.seed}: "
                 f"{self.store.episodes} episodes{resumed} in {res['wall_s']:.1f} s on {res['host']}:{res['pid']}{flag}")
        self._tick()
        self.store.write_index()
