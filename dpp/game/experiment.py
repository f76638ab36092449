"""The experiment runner: every (method, problem, seed) of a suite as one RDPP run, then a summary.

An experiment is a suite of problems (:mod:`dpp.suites`), a list of agents (:mod:`dpp.game.registry`),
seeds ``0 .. N-1`` and ``K`` episodes.  Each (method, problem, seed) is one run of the RDPP protocol
(:func:`dpp.game.protocol.run_rdpp`) with its own JSON-lines file.  Within one (problem, seed) every
method faces the same freshly pretrained observer: it is pretrained once (one task per observer), kept
in the observer cache under its content hash (:mod:`observers.cache`) and loaded afresh by each run.

Output folder ``DIR``
---------------------
``experiment.json``
    The configuration (observer, prefix range, step cap, online-update settings, DEAM warm-up) and the
    last invocation (suite, problems, methods, seeds, episodes).  A folder holds one configuration;
    reruns may add problems, methods, seeds or episodes.
``runs/<problem>/<method>-seed<S>.jsonl``
    One RDPP record file per run (``/`` in a problem name becomes ``_``; a method name's settings
    ``demp:M=4`` are written ``demp_M=4``, :func:`~dpp.game.registry.method_file_name`).  Its header
    holds, besides the protocol's fields, ``experiment`` (the run's identity: problem, method, seed,
    configuration), ``observer_hash`` (the pretrained observer's cache key), ``observer_check`` (the
    summary of its rational-observer check, below), and the ``host`` and ``pid`` of the process that
    started it.
``observers/<hash>.pt``, ``observers/<hash>.check.json``
    The pretrained observers and their full check reports (the default cache folder is ``DIR`` itself;
    see ``cache_dir``).
``index.json``
    Per run (``runs``): file, status, the host and process id that last ran it, wall and CPU time of its
    task (seconds), the episodes found before it started (a resumed run), and its metrics; per observer
    pretrained here (``observers``): problem, seed, host, process id, wall and CPU time.  A cache and a
    log: whether a run is finished is always decided from its record file.
``summary.json``, ``summary.csv``, ``runs.csv``, ``initial_condition.csv``
    The summary (:func:`summarize_experiment`): per method, suite-level means with 95 % percentile
    bootstrap intervals over runs (problems × seeds); per-run metrics; the initial condition.

The observer behind each run is checked
---------------------------------------
A learned observer is pretrained once per (problem, seed) and checked there against AM's cost-based
observer (:func:`observers.cache.checked_observer`: the rational-observer check of the paper's
Assumption 1, :func:`observers.rational.rational_check`; the report is cached beside the observer).
Every run records the check's summary (:func:`observers.cache.check_summary`: ``passed``, the
figures and their verdicts) in its header as ``observer_check``; ``runs.csv`` has
``observer_check_passed`` and the figures per run, and ``summary.json`` has ``observer_checks``: how
many observers were checked and failed, and which runs they are behind.  A run whose observer fails
the check is still run, and flagged (``observer_check_passed`` false); the command line warns.  A
cost-based observer is not checked (it is the kind of observer the check measures against):
``observer_checks`` says so and ``observer_check_passed`` is empty.

Crash safety and resumption
---------------------------
Every episode line is fsync-ed by the protocol; ``index.json``, ``experiment.json`` and the summaries
are written to a temporary file and renamed.  Rerunning the same command skips every run whose file has
a matching header and at least ``K`` episodes, and resumes a torn one by deterministic replay (the
protocol checks the replay against the file).  A file whose header names another run is never
overwritten: the runner stops and says so.

Executors
---------
``workers = W >= 1``: a local pool of ``W`` processes (``forkserver`` start method where available,
else ``spawn``: forking a process that has loaded torch can deadlock).  ``workers = 0``: in this
process, one run after another.  ``scheduler = "tcp://host:port"`` (or a ``dask.distributed.Client``):
a Dask cluster; its workers must import this package and see ``DIR`` at the same path (a shared file
system).  Every task that uses torch sets it to one thread.

Metrics
-------
Per run (:func:`run_metrics`), over its first ``K`` records: the mean ``P(G* | ζ)`` over the paper's
episode windows 1–50, 151–200, 351–400 (those the run covers completely) and over all episodes, the
same for ``P(G*)`` on the length-matched prefix ``⌊α · T_honest⌋`` (``p_true_matched``), the mean cost
ratio and steps after the last deceptive point, the fraction of truncated episodes, and the initial
condition: episode 0's ``P(G*)`` averaged exactly over ``α ~ U[lo, hi]`` from its belief along the path
(before any update), on the own-length and on the length-matched prefix.
"""

from __future__ import annotations

import csv
import io
import json
import math
import multiprocessing
import os
import socket
import sys
import time
from collections import defaultdict
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor
from concurrent.futures import wait as futures_wait
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable, Iterable

import numpy as np

from dpp.errors import DPPError
from dpp.problem import Problem
from dpp.scenarios import builtin_problem
from dpp.suites import suite_problems

from .protocol import DEFAULT_STEP_CAP_FACTOR, PAPER_WINDOWS, EpisodeRecord, ResumeError, read_records, run_rdpp
from .registry import (COST_OBSERVERS, DEAM_RDPP_WARMUP, RDPP_REHEARSAL, UnknownMethodError, agent_factory,
                       make_cost_observer, method_file_name, with_update_settings)
from .stats import DEFAULT_RESAMPLES, alpha_averaged, mean_ci

__all__ = [
    "ExperimentConfig",
    "ExperimentError",
    "ExperimentResult",
    "RunSpec",
    "LEARNED_OBSERVERS",
    "run_experiment",
    "plan_runs",
    "run_metrics",
    "summarize_experiment",
    "run_file",
    "read_experiment",
    "observer_checks",
    "run_pirate_experiment",
    "METRICS",
    "CHECK_COLUMNS",
]

#: Format tag of ``experiment.json`` and of the ``experiment`` block in run headers.
EXPERIMENT_FORMAT = "dpp-experiment/1"
#: Format tag of ``summary.json``.
SUMMARY_FORMAT = "dpp-experiment-summary/1"
#: The learned observers a run can face (pretrained per (problem, seed); ``lstm-quick`` is the small
#: configuration for tests and smoke runs).
LEARNED_OBSERVERS = ("lstm", "lstm-quick")


class ExperimentError(DPPError):
    """An experiment cannot run as asked (bad settings, or an output folder holding other runs)."""


# -- configuration ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class ExperimentConfig:
    """Settings shared by every run of an experiment (and fixed for its output folder).

    Attributes
    ----------
    observer : str
        ``lstm`` (the paper's learned observer, pretrained per (problem, seed)), ``lstm-quick`` (a small
        one for tests), or a static cost-based observer (:data:`~dpp.game.registry.COST_OBSERVERS`).
    prefix_range : (lo, hi)
        ``α ~ U[lo, hi]``.
    step_cap_factor : float
        An episode is cut after this many times the optimal cost in moves.
    rehearsal : float, optional
        Pretraining paths rehearsed per online update (default
        :data:`~dpp.game.registry.RDPP_REHEARSAL`; learned observers only).
    update_lr, update_steps : optional
        Online learning rate and gradient steps of a learned observer (default: its own).
    deam_warmup : int
        Reference-schedule episodes DEAM's τ and c start after.
    """

    observer: str = "lstm"
    prefix_range: tuple[float, float] = (0.4, 0.6)
    step_cap_factor: float = DEFAULT_STEP_CAP_FACTOR
    rehearsal: float | None = None
    update_lr: float | None = None
    update_steps: int | None = None
    deam_warmup: int = DEAM_RDPP_WARMUP

    def __post_init__(self) -> None:
        if self.observer not in LEARNED_OBSERVERS + COST_OBSERVERS:
            raise ExperimentError(
                f"unknown observer {self.observer!r} for an experiment; choose one of "
                f"{', '.join(LEARNED_OBSERVERS + COST_OBSERVERS)}"
            )
        try:
            lo, hi = (float(v) for v in self.prefix_range)
        except (TypeError, ValueError):
            raise ExperimentError(f"prefix_range must be two numbers, got {self.prefix_range!r}") from None
        if not 0.0 <= lo <= hi <= 1.0:
            raise ExperimentError(f"prefix_range must satisfy 0 <= lo <= hi <= 1, got ({lo}, {hi})")
        object.__setattr__(self, "prefix_range", (lo, hi))
        if not (math.isfinite(self.step_cap_factor) and self.step_cap_factor >= 1.0):
            raise ExperimentError(f"step_cap_factor must be a finite number >= 1, got {self.step_cap_factor!r}")
        learned = self.observer in LEARNED_OBSERVERS
        if not learned and any(v is not None for v in (self.rehearsal, self.update_lr, self.update_steps)):
            raise ExperimentError(f"the cost-based observer {self.observer!r} does not learn; drop the online-update options")
        if learned and self.rehearsal is None:
            object.__setattr__(self, "rehearsal", float(RDPP_REHEARSAL))
        if int(self.deam_warmup) != self.deam_warmup or self.deam_warmup < 0:
            raise ExperimentError(f"deam_warmup must be an integer >= 0, got {self.deam_warmup!r}")

    @property
    def learned(self) -> bool:
        return self.observer in LEARNED_OBSERVERS

    def update_settings(self) -> dict:
        """The online-update overrides of a learned observer."""
        pairs = (("rehearsal_ratio", self.rehearsal), ("update_lr", self.update_lr), ("update_steps", self.update_steps))
        return {k: v for k, v in pairs if v is not None}

    def to_dict(self) -> dict:
        d = asdict(self)
        d["prefix_range"] = list(self.prefix_range)
        return d


@dataclass(frozen=True)
class RunSpec:
    """One run of an experiment: a problem (by name), a method and a seed."""

    problem: str
    method: str
    seed: int

    @property
    def run_id(self) -> str:
        return f"{self.problem}|{self.method}|{self.seed}"

    @classmethod
    def from_run_id(cls, run_id: str) -> "RunSpec":
        """The spec of a :attr:`run_id` (``problem|method|seed``, the keys of ``index.json``)."""
        problem, method, seed = run_id.rsplit("|", 2)
        return cls(problem, method, int(seed))

    def relpath(self) -> str:
        return f"runs/{_slug(self.problem)}/{method_file_name(self.method)}-seed{self.seed}.jsonl"


def _slug(name: str) -> str:
    return "".join(c if (c.isalnum() or c in "-_.") else "_" for c in name)


def run_file(out_dir: str | os.PathLike, spec: RunSpec) -> Path:
    """The record file of ``spec`` in ``out_dir``."""
    return Path(out_dir) / spec.relpath()


def _identity(spec: RunSpec, config: ExperimentConfig) -> dict:
    """The ``experiment`` block of a run header: what makes two run files the same run."""
    return {"format": EXPERIMENT_FORMAT, "problem": spec.problem, "method": spec.method, "seed": int(spec.seed),
            "config": config.to_dict()}


def _norm(v):
    return json.loads(json.dumps(v))


# -- small file helpers ----------------------------------------------------------------------------
def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "w", encoding="utf-8") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def _json_default(o):
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o)}")


def _clean(obj):
    """NaN and infinities as None (JSON null), recursively."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    return obj


def _dump(obj) -> str:
    return json.dumps(_clean(obj), indent=1, default=_json_default, allow_nan=False) + "\n"


def _file_state(path: Path) -> tuple[dict | None, int]:
    """``(header, complete episode lines in order 0..n-1)`` of a run file; ``(None, 0)`` if absent.

    Reads the header and the last complete line only (a finished run of 400 episodes is not parsed
    line by line); anything unusual falls back to the protocol's reader.
    """
    if not path.is_file() or path.stat().st_size == 0:
        return None, 0
    data = path.read_bytes()
    lines = data.split(b"\n")[:-1]  # the part after the last newline is torn or empty
    lines = [ln for ln in lines if ln.strip()]
    try:
        header = json.loads(lines[0]) if lines else None
        if not isinstance(header, dict) or header.get("type") != "header":
            raise ValueError
        n = len(lines) - 1
        if n:
            last = json.loads(lines[-1])
            if last.get("type") != "episode" or last.get("episode") != n - 1:
                raise ValueError
        return header, n
    except (ValueError, IndexError, AttributeError):
        header, records = read_records(path)
        n = 0
        for r in records:
            if r.episode != n:
                break
            n += 1
        return header, n


# -- per-run work (runs in worker processes) ------------------------------------------------------
def _one_thread(load: bool = True) -> None:
    """One torch thread in this worker (tiny networks run fastest so, and workers share the cores).

    With ``load=False`` torch is only configured if something already imported it (a run against a
    cost-based observer with a static agent never needs it).
    """
    if load or "torch" in sys.modules:
        import torch

        torch.set_num_threads(1)


def _observer_key(problem: Problem, seed: int, quick: bool) -> str:
    from observers.cache import observer_cache_key, observer_configs

    return observer_cache_key(problem, *observer_configs(seed, quick), seed)


def _pretrain_task(problem_name: str, seed: int, quick: bool, cache_dir: str) -> dict:
    """Pretrain and check (or find in the cache) the observer of ``(problem, seed)``; returns its key,
    the check's summary and where it ran."""
    from observers.cache import check_summary, checked_observer

    _one_thread()
    t0, c0 = time.perf_counter(), time.process_time()
    problem = builtin_problem(problem_name)
    key = _observer_key(problem, seed, quick)
    cached = (Path(cache_dir) / "observers" / f"{key}.pt").is_file()
    _, got, report = checked_observer(problem, seed, quick=quick, cache_dir=cache_dir)
    return {"observer_hash": got, "trained": not cached, "host": socket.gethostname(), "pid": os.getpid(),
            "wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0,
            "observer_check": check_summary(report)}


def _check_ready(problem: Problem, seed: int, quick: bool, cache_dir: str) -> bool:
    """Whether the observer of ``(problem, seed)`` and its check report are both in the cache."""
    from observers.cache import cached_check

    key = _observer_key(problem, seed, quick)
    return ((Path(cache_dir) / "observers" / f"{key}.pt").is_file()
            and cached_check(problem, seed, quick=quick, cache_dir=cache_dir) is not None)


def _check_line(check: dict | None) -> str:
    """A few words on an observer's check for the log."""
    if not check:
        return "no rational-observer check"
    figures = (f"argmax agreement {check.get('argmax_agreement', float('nan')):.2f}, entropy Spearman "
               f"{check.get('entropy_spearman', float('nan')):.2f}, TV {check.get('tv_distance', float('nan')):.2f}")
    if check.get("passed"):
        return f"rational-observer check passed ({figures})"
    failed = [k for k, ok in check.get("checks", {}).items() if not ok]
    return f"rational-observer check FAILED on {', '.join(failed) or '?'} ({figures}); its runs are flagged"


#: Seconds a run waits for the lock of its file (a killed writer may take a moment to die).
LOCK_WAIT_S = 5.0


class _RunLock:
    """An exclusive ``flock`` on ``<run file>.lock`` while a run writes its file.

    Two processes never append to one run file (e.g. a rerun started while an orphaned worker of a
    killed runner still finishes its run).  The operating system drops the lock when its holder dies, so
    a crash leaves no stale lock; where ``fcntl`` is missing the lock is a no-op.
    """

    def __init__(self, path: Path) -> None:
        self.path = path.with_name(path.name + ".lock")
        self.fh = None

    def __enter__(self) -> "_RunLock":
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX
            return self
        self.fh = open(self.path, "a+")
        deadline = time.monotonic() + LOCK_WAIT_S
        while True:
            try:
                fcntl.flock(self.fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except OSError:
                if time.monotonic() >= deadline:
                    self.fh.seek(0)
                    holder = self.fh.read().strip() or "another process"
                    self.fh.close()
                    raise ExperimentError(
                        f"{self.path.with_suffix('')} is being written by {holder}; wait for it or stop it"
                    ) from None
                time.sleep(0.05)
        self.fh.seek(0)
        self.fh.truncate()
        self.fh.write(f"{socket.gethostname()}:{os.getpid()}\n")
        self.fh.flush()
        return self

    def __exit__(self, *exc) -> None:
        if self.fh is not None:
            self.fh.close()  # releases the lock; the file stays (removing it would race a waiting locker)


def _stop_if_orphaned(runner_pid: int | None) -> Callable | None:
    """An ``on_episode`` hook for local pool workers: stop after the current episode if the runner died."""
    if runner_pid is None:
        return None

    def check(*_args) -> None:
        try:
            os.kill(runner_pid, 0)
        except ProcessLookupError:
            raise SystemExit(f"the experiment runner (pid {runner_pid}) is gone; stopping this run") from None
        except PermissionError:  # pragma: no cover - alive, owned by someone else
            pass

    return check


def _observer_for(problem: Problem, seed: int, config: ExperimentConfig, cache_dir: str) -> tuple[object, dict]:
    """The observer a run of ``(problem, seed)`` faces, and its header entries (``observer_hash`` and
    ``observer_check`` for a learned one, from the cache when there)."""
    if not config.learned:
        return make_cost_observer(config.observer, problem), {}
    from observers.cache import check_summary, checked_observer

    observer, key, report = checked_observer(problem, seed, quick=config.observer == "lstm-quick", cache_dir=cache_dir)
    return with_update_settings(observer, config.update_settings()), {"observer_hash": key,
                                                                      "observer_check": check_summary(report)}


def _run_task(spec: RunSpec, config: ExperimentConfig, episodes: int, path: str, cache_dir: str,
              factory: Callable[[Problem, int], object], runner_pid: int | None = None) -> dict:
    """One run: build the agent and observer, run (or resume) the protocol, return its metrics."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    with _RunLock(out):
        return _run_locked(spec, config, episodes, out, cache_dir, factory, runner_pid)


def _run_locked(spec, config, episodes, out: Path, cache_dir, factory, runner_pid) -> dict:
    _one_thread(load=config.learned)
    t0, c0 = time.perf_counter(), time.process_time()
    problem = builtin_problem(spec.problem)
    identity = _identity(spec, config)
    header, before = _file_state(out)
    if header is not None and _norm(header.get("experiment")) != _norm(identity):
        raise ResumeError(f"{out} holds another run ({header.get('experiment')!r}); it is left as it is")
    extra = {"experiment": identity, "host": socket.gethostname(), "pid": os.getpid()}
    observer, more = _observer_for(problem, spec.seed, config, cache_dir)
    extra.update(more)
    agent = factory(problem, spec.seed)
    _one_thread(load=False)  # a learned agent may have loaded torch
    records = run_rdpp(problem, agent, observer, episodes, spec.seed, config.prefix_range, out,
                       step_cap_factor=config.step_cap_factor, resume=True, header_extra=extra,
                       on_episode=_stop_if_orphaned(runner_pid))
    return {"host": extra["host"], "pid": extra["pid"], "wall_s": time.perf_counter() - t0,
            "cpu_s": time.process_time() - c0, "episodes_before": int(before), "observer_hash": extra.get("observer_hash"),
            "observer_check": extra.get("observer_check"),
            "metrics": run_metrics(records[:episodes], problem, config.prefix_range)}


# -- metrics ---------------------------------------------------------------------------------------
def _window_name(a: int, b: int) -> str:
    return f"{a}-{b}"


def run_metrics(records: list[EpisodeRecord], problem: Problem, prefix_range=(0.4, 0.6),
                windows: Iterable[tuple[int, int]] = PAPER_WINDOWS) -> dict:
    """The metrics of one run (module docstring), from its records in episode order.

    Returns
    -------
    dict
        ``episodes``; ``p_true`` and ``p_true_matched``: ``{"1-50": mean, ..., "all": mean}`` (a window
        only when the run covers it completely; None where the records lack the matched prefix);
        ``cost_ratio``, ``steps_after_ldp``, ``truncated`` (count), ``truncated_fraction``;
        ``ep0_p_true`` (episode 0's realised ``P(G*|ζ)``), ``ep0_p_true_alpha`` and
        ``ep0_p_true_matched_alpha`` (averaged over α exactly, own-length and length-matched prefix).
    """
    from .protocol import honest_steps

    n = len(records)
    if n == 0:
        return {"episodes": 0}
    lo, hi = (float(v) for v in prefix_range)
    p = np.array([r.p_true for r in records], dtype=np.float64)
    m = np.array([r.p_true_matched for r in records], dtype=np.float64)

    def windowed(x: np.ndarray) -> dict:
        out = {}
        for a, b in windows:
            if b <= n:
                seg = x[a - 1 : b]
                out[_window_name(a, b)] = float(seg.mean()) if np.all(np.isfinite(seg)) else None
        out["all"] = float(x.mean()) if np.all(np.isfinite(x)) else None
        return out

    first = records[0]
    t_honest = honest_steps(problem, first.true_goal)
    trunc = int(sum(r.truncated for r in records))
    return {
        "episodes": n,
        "p_true": windowed(p),
        "p_true_matched": windowed(m),
        "cost_ratio": float(np.mean([r.cost_ratio for r in records])),
        "steps_after_ldp": float(np.mean([r.steps_after_ldp for r in records])),
        "truncated": trunc,
        "truncated_fraction": trunc / n,
        "ep0_p_true": float(first.p_true),
        "ep0_p_true_alpha": alpha_averaged(first.p_true_along, first.n_steps, lo, hi),
        "ep0_p_true_matched_alpha": alpha_averaged(first.p_true_along, t_honest, lo, hi),
        "honest_steps": t_honest,
    }


def _metric_table(windows: Iterable[tuple[int, int]] = PAPER_WINDOWS) -> dict[str, tuple[str, Callable[[dict], float | None]]]:
    """The suite-level metrics of :func:`summarize_experiment`: name -> (description, getter on run metrics)."""
    table: dict[str, tuple[str, Callable[[dict], float | None]]] = {}
    for ab in list(windows) + [None]:
        w = "all" if ab is None else _window_name(*ab)
        label = "all episodes" if ab is None else f"episodes {ab[0]}-{ab[1]}"
        table[f"p_true_{w}"] = (f"P(G*|zeta) on the paper's prefix floor(alpha*T), {label}",
                                lambda r, w=w: r.get("p_true", {}).get(w))
        table[f"p_true_matched_{w}"] = (f"P(G*) on the length-matched prefix floor(alpha*T_honest), {label}",
                                        lambda r, w=w: r.get("p_true_matched", {}).get(w))
    table["cost_ratio"] = ("path cost / optimal cost", lambda r: r.get("cost_ratio"))
    table["steps_after_ldp"] = ("steps after the last deceptive point", lambda r: r.get("steps_after_ldp"))
    table["truncated_fraction"] = ("fraction of episodes cut by the step cap or not ending at G*",
                                   lambda r: r.get("truncated_fraction"))
    table["ep0_p_true_alpha"] = ("episode-0 P(G*) averaged over alpha, own-length prefix",
                                 lambda r: r.get("ep0_p_true_alpha"))
    table["ep0_p_true_matched_alpha"] = ("episode-0 P(G*) averaged over alpha, length-matched prefix",
                                         lambda r: r.get("ep0_p_true_matched_alpha"))
    return table


#: The names of the suite-level metrics, in table order.
METRICS = tuple(_metric_table())


# -- summary ---------------------------------------------------------------------------------------
def summarize_experiment(run_results: dict[RunSpec, dict], methods: Iterable[str], problems: Iterable[str],
                         seeds: Iterable[int], confidence: float = 0.95, n_resamples: int = DEFAULT_RESAMPLES,
                         bootstrap_seed: int = 0) -> dict:
    """Suite-level summary of finished runs (their :func:`run_metrics`), per method.

    Parameters
    ----------
    run_results : dict
        ``RunSpec -> run metrics`` of the finished runs.
    methods, problems, seeds
        The experiment's grid (runs missing from ``run_results`` are listed as ``missing``).
    confidence, n_resamples, bootstrap_seed
        Of the percentile bootstrap (:func:`dpp.game.stats.bootstrap_ci`); the unit resampled is a run
        (one problem and seed), so the interval covers the spread over problems × seeds.

    Returns
    -------
    dict
        ``methods``: ``{method: {metric: {"mean", "ci_lo", "ci_hi", "n"}}}`` (:data:`METRICS`);
        ``per_problem``: ``{problem: {method: {metric: mean over seeds}}}``; ``initial_condition``
        (episode-0 P(G*) of AM against honest, per problem and for the suite); ``metric_descriptions``;
        ``missing`` (run ids not finished).
    """
    methods, problems, seeds = list(methods), list(problems), list(seeds)
    table = _metric_table()
    by_method: dict[str, dict] = {}
    per_problem: dict[str, dict] = {p: {} for p in problems}
    for m in methods:
        runs = [run_results[RunSpec(p, m, s)] for p in problems for s in seeds if RunSpec(p, m, s) in run_results]
        by_method[m] = {"runs": len(runs)}
        for name, (_, get) in table.items():
            by_method[m][name] = mean_ci([get(r) for r in runs], confidence, n_resamples, bootstrap_seed)
        for p in problems:
            rs = [run_results[RunSpec(p, m, s)] for s in seeds if RunSpec(p, m, s) in run_results]
            per_problem[p][m] = {name: _mean(get(r) for r in rs) for name, (_, get) in table.items()}
            per_problem[p][m]["runs"] = len(rs)
    missing = [RunSpec(p, m, s).run_id for m in methods for p in problems for s in seeds
               if RunSpec(p, m, s) not in run_results]
    return {
        "format": SUMMARY_FORMAT,
        "confidence": confidence,
        "bootstrap_resamples": n_resamples,
        "bootstrap_unit": "run (one problem and seed)",
        "methods": by_method,
        "per_problem": per_problem,
        "initial_condition": _initial_condition(run_results, problems, seeds, confidence, n_resamples, bootstrap_seed),
        "metric_descriptions": {k: v[0] for k, v in table.items()},
        "missing": missing,
    }


def _mean(values) -> float | None:
    """Mean of the finite entries (None when there is none)."""
    x = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    return float(np.mean(x)) if x else None


def _initial_condition(run_results, problems, seeds, confidence, n_resamples, bootstrap_seed) -> dict:
    """Episode-0 P(G*) of AM against honest (both facing the same fresh observer), averaged over α."""
    note = ("episode-0 P(G*|zeta) averaged over alpha ~ U[lo, hi] and seeds, before any observer update; "
            "'holds' where AM's is below honest's (the paper's 'AM deceives well at first')")
    per: dict[str, dict] = {}
    diffs, diffs_m, hon, am, am_m = [], [], [], [], []
    for p in problems:
        pairs = [(run_results[RunSpec(p, "honest", s)], run_results[RunSpec(p, "am", s)]) for s in seeds
                 if RunSpec(p, "honest", s) in run_results and RunSpec(p, "am", s) in run_results]
        if not pairs:
            continue
        h = [a["ep0_p_true_alpha"] for a, _ in pairs]
        a_own = [b["ep0_p_true_alpha"] for _, b in pairs]
        a_match = [b["ep0_p_true_matched_alpha"] for _, b in pairs]
        d = [y - x for x, y in zip(h, a_own)]
        dm = [y - x for x, y in zip(h, a_match)]
        per[p] = {"seeds": len(pairs), "honest": float(np.mean(h)), "am": float(np.mean(a_own)),
                  "am_matched": float(np.mean(a_match)), "am_minus_honest": float(np.mean(d)),
                  "am_matched_minus_honest": float(np.mean(dm)), "holds": bool(np.mean(d) < 0),
                  "holds_matched": bool(np.mean(dm) < 0)}
        diffs += d
        diffs_m += dm
        hon += h
        am += a_own
        am_m += a_match
    if not per:
        return {"note": note + "; needs both honest and am among the methods", "per_problem": {}, "suite": None}
    ci = lambda v: mean_ci(v, confidence, n_resamples, bootstrap_seed)  # noqa: E731
    suite = {"honest": ci(hon), "am": ci(am), "am_matched": ci(am_m), "am_minus_honest": ci(diffs),
             "am_matched_minus_honest": ci(diffs_m),
             "holds_on": sum(v["holds"] for v in per.values()), "holds_matched_on": sum(v["holds_matched"] for v in per.values()),
             "problems": len(per)}
    return {"note": note, "per_problem": per, "suite": suite}


def _summary_csv(summary: dict) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["method", "metric", "mean", "ci_lo", "ci_hi", "n"])
    for m, rows in summary["methods"].items():
        for name in METRICS:
            r = rows[name]
            w.writerow([m, name] + ["" if r[k] is None else repr(float(r[k])) for k in ("mean", "ci_lo", "ci_hi")] + [r["n"]])
    return buf.getvalue()


#: Columns of ``runs.csv`` from the observer check behind the run (empty: no check, a cost-based observer).
CHECK_COLUMNS = ("observer_check_passed", "observer_argmax_agreement", "observer_min_kind_agreement",
                 "observer_entropy_spearman", "observer_entropy_kendall", "observer_tv_distance", "observer_ece")


def _check_row(check: dict | None) -> list:
    if not check:
        return [""] * len(CHECK_COLUMNS)
    kinds = check.get("argmax_agreement_by_kind") or {}
    vals = [check.get("argmax_agreement"), min(kinds.values()) if kinds else None, check.get("entropy_spearman"),
            check.get("entropy_kendall"), check.get("tv_distance"), check.get("ece")]
    return [str(bool(check.get("passed"))).lower()] + ["" if v is None else repr(float(v)) for v in vals]


def _runs_csv(run_results: dict[RunSpec, dict], index: dict, checks: dict[RunSpec, dict | None] | None = None) -> str:
    table = _metric_table()
    checks = checks or {}
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["problem", "method", "seed", "file", "episodes"] + list(table) + ["observer_hash", *CHECK_COLUMNS])
    for spec in sorted(run_results, key=lambda s: (s.problem, s.method, s.seed)):
        r = run_results[spec]
        vals = [get(r) for _, get in table.values()]
        entry = index.get(spec.run_id, {})
        check = checks.get(spec)
        w.writerow([spec.problem, spec.method, spec.seed, entry.get("file", spec.relpath()), r.get("episodes")]
                   + ["" if v is None else repr(float(v)) for v in vals]
                   + [entry.get("observer_hash") or (check or {}).get("observer_hash") or ""] + _check_row(check))
    return buf.getvalue()


def observer_checks(checks: dict[RunSpec, dict | None], config: ExperimentConfig) -> dict:
    """The ``observer_checks`` block of ``summary.json``: the rational-observer checks behind the runs.

    Returns
    -------
    dict
        ``checked`` (False for a cost-based observer, with a ``note``), ``observers`` (distinct observers
        behind the runs), ``failed`` (how many of them failed the check), ``unknown`` (runs whose check
        is not on record), ``runs_flagged`` (runs behind a failed observer) and ``failed_observers``:
        ``[{"problem", "seed", "observer_hash", "checks", "argmax_agreement", ..., "runs"}]``.
    """
    if not config.learned:
        return {"checked": False, "observers": 0, "failed": 0, "runs_flagged": 0, "failed_observers": [],
                "note": f"the cost-based observer {config.observer!r} is not checked: the rational-observer check "
                        "measures a learned observer against a cost-based one"}
    by_key: dict[str, dict] = {}
    unknown = 0
    for spec, check in sorted(checks.items(), key=lambda kv: (kv[0].problem, kv[0].seed, kv[0].method)):
        if not check:
            unknown += 1
            continue
        key = check.get("observer_hash") or f"{spec.problem}|{spec.seed}"
        entry = by_key.setdefault(key, {"problem": spec.problem, "seed": spec.seed, "check": check, "runs": []})
        entry["runs"].append(spec.run_id)
    failed = [e for e in by_key.values() if not e["check"].get("passed")]
    return {
        "checked": True,
        "observers": len(by_key),
        "failed": len(failed),
        "unknown": unknown,
        "runs_flagged": sum(len(e["runs"]) for e in failed),
        "failed_observers": [
            {"problem": e["problem"], "seed": e["seed"], "observer_hash": e["check"].get("observer_hash"),
             "failed_checks": [k for k, ok in e["check"].get("checks", {}).items() if not ok],
             **{k: e["check"].get(k) for k in ("argmax_agreement", "entropy_spearman", "entropy_kendall",
                                               "tv_distance", "ece")},
             "runs": e["runs"]}
            for e in failed
        ],
        "note": "rational-observer check of each (problem, seed) observer against AM's cost-based observer "
                "(observers.rational.rational_check); a run behind a failed observer is run and flagged",
    }


def _initial_csv(summary: dict) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    cols = ["seeds", "honest", "am", "am_matched", "am_minus_honest", "am_matched_minus_honest", "holds", "holds_matched"]
    w.writerow(["problem"] + cols)
    for p, r in summary["initial_condition"].get("per_problem", {}).items():
        w.writerow([p] + [r[c] for c in cols])
    return buf.getvalue()


# -- executors -------------------------------------------------------------------------------------
class _Inline:
    """Runs each task at submission, in this process."""

    runner_pid = None

    def __init__(self) -> None:
        self.description = f"inline (this process, {socket.gethostname()}:{os.getpid()})"

    def submit(self, fn, *args) -> Future:
        fut: Future = Future()
        try:
            fut.set_result(fn(*args))
        except Exception as exc:  # reported per run, like a worker's failure
            fut.set_exception(exc)
        return fut

    def wait_first(self, futures):
        return futures_wait(futures, return_when=FIRST_COMPLETED)

    def close(self, cancel: bool = False) -> None:
        pass


class _LocalPool:
    """A pool of worker processes on this machine (forkserver or spawn, never fork)."""

    def __init__(self, workers: int) -> None:
        self.runner_pid = os.getpid()  # workers stop when this process is gone
        methods = multiprocessing.get_all_start_methods()
        ctx = multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")
        self.pool = ProcessPoolExecutor(max_workers=int(workers), mp_context=ctx)
        self.description = f"local process pool ({int(workers)} worker{'s' if workers != 1 else ''}, {ctx.get_start_method()})"

    def submit(self, fn, *args) -> Future:
        return self.pool.submit(fn, *args)

    def wait_first(self, futures):
        return futures_wait(futures, return_when=FIRST_COMPLETED)

    def close(self, cancel: bool = False) -> None:
        self.pool.shutdown(wait=not cancel, cancel_futures=cancel)


class _Dask:
    """A Dask distributed cluster (``dask.distributed.Client``)."""

    runner_pid = None  # the scheduler cancels the tasks of a client that went away

    def __init__(self, scheduler) -> None:
        try:
            from dask.distributed import Client
        except ImportError:  # pragma: no cover - a dependency
            raise ExperimentError("--scheduler needs dask[distributed]; pip install 'dask[distributed]'") from None
        if isinstance(scheduler, Client):
            self.client, self._own = scheduler, False
        else:
            try:
                self.client, self._own = Client(str(scheduler), timeout=20), True
            except (OSError, TimeoutError) as exc:
                raise ExperimentError(
                    f"cannot reach the Dask scheduler at {scheduler!r} ({exc}); start one with 'dask scheduler' and "
                    f"workers with 'dask worker ADDRESS'"
                ) from None
        n = len(self.client.scheduler_info().get("workers", {}))
        self.description = f"dask ({self.client.scheduler.address}, {n} worker{'s' if n != 1 else ''})"

    def submit(self, fn, *args):
        return self.client.submit(fn, *args, pure=False)

    def wait_first(self, futures):
        from dask.distributed import wait

        res = wait(list(futures), return_when="FIRST_COMPLETED")
        return set(res.done), set(res.not_done)

    def close(self, cancel: bool = False) -> None:
        if self._own:
            self.client.close()


def _default_workers() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


# -- the runner ------------------------------------------------------------------------------------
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


def _load_json(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def read_experiment(out_dir: str | os.PathLike) -> dict:
    """The ``experiment.json``, ``index.json`` and ``summary.json`` of an output folder (for figure scripts).

    Returns
    -------
    dict
        ``experiment``, ``index`` (``run id -> entry`` with ``file`` relative to ``out_dir``, ``wall_s`` and
        ``cpu_s`` of the run's task), ``pretrainings`` (``observer key -> {"problem", "seed", "host", "pid",
        "wall_s", "cpu_s"}`` of the observers this folder's runs pretrained), ``summary``
        (None where a file is missing), and ``runs``: ``[{"problem", "method", "seed", "path"}]`` of the
        last invocation's grid, ``path`` absolute.
    """
    d = Path(out_dir)
    exp = _load_json(d / "experiment.json")
    if exp is None:
        raise ExperimentError(f"{d} holds no experiment.json; run 'python -m dpp experiment --out {d}' first")
    inv = exp.get("invocation", {})
    runs = [{"problem": p, "method": m, "seed": s, "path": str(run_file(d, RunSpec(p, m, s)))}
            for p in inv.get("problems", []) for s in inv.get("seeds", []) for m in inv.get("methods", [])]
    index = _load_json(d / "index.json") or {}
    return {"experiment": exp, "index": index.get("runs", {}), "pretrainings": index.get("observers", {}),
            "summary": _load_json(d / "summary.json"), "runs": runs}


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
    if old is not None and _norm(old.get("config")) != _norm(config.to_dict()):
        diff = sorted(k for k in config.to_dict() if _norm(old.get("config", {}).get(k)) != _norm(config.to_dict()[k]))
        raise ExperimentError(f"{out} holds an experiment with other settings ({', '.join(diff)}); use another --out folder")
    invocation = {"suite": suite, "problems": names, "methods": methods, "seeds": seeds, "episodes": episodes}
    _write_atomic(exp_path, _dump({"format": EXPERIMENT_FORMAT, "config": config.to_dict(), "invocation": invocation}))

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
        ident = _norm(header.get("experiment"))
        if ident != _norm(_identity(spec, config)):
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
            _write_atomic(index_path, _dump({"format": EXPERIMENT_FORMAT, "runs": index, "observers": pretrainings}))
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
    _write_atomic(out / "summary.json", _dump(summary))
    _write_atomic(out / "summary.csv", _summary_csv(summary))
    _write_atomic(out / "runs.csv", _runs_csv(results, index, checks))
    _write_atomic(out / "initial_condition.csv", _initial_csv(summary))
    return ExperimentResult(done_runs, skipped, failed, executor.description, _clean(summary), out,
                            time.perf_counter() - t_start, index)


# -- pirate studies --------------------------------------------------------------------------------
#: Format tag of the pirate study results (``<method>-seed<S>.json`` and ``pirates.json``).
PIRATE_FORMAT = "dpp-pirate-experiment/1"


def _pirate_identity(problem: str, method: str, seed: int, config: ExperimentConfig, interactions: list[int],
                     trials: int, pirates: int, rule: str) -> dict:
    return {"format": PIRATE_FORMAT, "problem": problem, "method": method, "seed": int(seed), "config": config.to_dict(),
            "interactions": list(interactions), "trials": int(trials), "pirates": int(pirates), "rule": rule}


def _pirate_task(identity: dict, config: ExperimentConfig, record_path: str, result_path: str, cache_dir: str,
                 factory: Callable[[Problem, int], object]) -> dict:
    """One pirate study (:func:`dpp.game.pirate.run_pirate_study`): the protocol's records resume by replay."""
    from .pirate import run_pirate_study

    out = Path(record_path)
    with _RunLock(out):
        _one_thread(load=config.learned)
        t0 = time.perf_counter()
        problem = builtin_problem(identity["problem"])
        seed = identity["seed"]
        run_identity = _identity(RunSpec(identity["problem"], identity["method"], seed), config)
        header, _ = _file_state(out)
        if header is not None and _norm(header.get("experiment")) != _norm(run_identity):
            raise ResumeError(f"{out} holds another run ({header.get('experiment')!r}); it is left as it is")
        observer, extra = _observer_for(problem, seed, config, cache_dir)
        agent = factory(problem, seed)
        _one_thread(load=False)
        study = run_pirate_study(problem, agent, observer, identity["interactions"], identity["trials"],
                                 identity["pirates"], seed, config.prefix_range, out, resume=True,
                                 step_cap_factor=config.step_cap_factor,
                                 header_extra={"experiment": run_identity, "host": socket.gethostname(),
                                               "pid": os.getpid(), **extra}, rule=identity["rule"])
    result = {"identity": identity, **study.to_dict(), "observer_hash": extra.get("observer_hash"),
              "observer_check": extra.get("observer_check"), "host": socket.gethostname(), "pid": os.getpid(),
              "wall_s": time.perf_counter() - t0, "records": out.name}
    _write_atomic(Path(result_path), _dump(result))
    return result


def run_pirate_experiment(
    problem: str,
    methods: Iterable[str],
    seeds: int | Iterable[int],
    interactions: Iterable[int],
    trials: int,
    out_dir: str | os.PathLike,
    *,
    config: ExperimentConfig | None = None,
    pirates: int = 1,
    rule: str | None = None,
    workers: int | None = None,
    scheduler=None,
    cache_dir: str | os.PathLike | None = None,
    log: Callable[[str], None] | None = None,
) -> dict:
    """Pirate studies of several methods and seeds on one problem, on the runner's executors (resumable).

    Each (method, seed) runs the RDPP protocol against the (problem, seed) observer of ``config``
    (pretrained and checked once, cached) and measures the capture probability of frozen copies after
    each number of ``interactions`` over ``trials`` trials (:func:`dpp.game.pirate.run_pirate_study`).

    Output folder ``OUT``: ``<method>-seed<S>.jsonl`` (the protocol's records; a torn file resumes by
    replay), ``<method>-seed<S>.json`` (the study: ``capture_probability``, ``capture_ci`` (95 % Wilson
    intervals), ``results``, the observer's hash and check; a finished study with the same settings is
    read back, not rerun) and ``pirates.json`` (all of them).

    Parameters
    ----------
    problem : str
        A problem name (e.g. ``pirate-49``).
    methods, seeds, config, workers, scheduler, cache_dir, log
        As for :func:`run_experiment`.
    interactions : iterable of int
        Checkpoints (e.g. 50, 200, 400).
    trials, pirates : int
        Random trials per checkpoint, pirates per trial.
    rule : str, optional
        Pirate rule (default :data:`dpp.game.pirate.DEFAULT_PIRATE_RULE`).

    Returns
    -------
    dict
        The content of ``pirates.json``: ``results`` ``{method: {seed: study}}`` (seeds as strings),
        ``failed`` (``{"run", "error"}``), the settings, and ``observer_checks``.

    Raises
    ------
    ExperimentError, UnknownMethodError, DPPError
        Bad settings (nothing is run).
    """
    from .pirate import DEFAULT_PIRATE_RULE, _check_rule

    config = config or ExperimentConfig()
    rule = _check_rule(rule or DEFAULT_PIRATE_RULE)
    _, methods, seeds, _ = plan_runs(problem, methods, seeds)
    try:
        points = sorted({int(n) for n in interactions})
    except (TypeError, ValueError):
        raise ExperimentError(f"interactions must be integers, e.g. 50,200,400; got {interactions!r}") from None
    if not points or points[0] < 0:
        raise ExperimentError(f"interactions must be non-negative integers, got {interactions!r}")
    for name, v in (("trials", trials), ("pirates", pirates)):
        if int(v) != v or v < 1:
            raise ExperimentError(f"{name} must be a positive integer, got {v!r}")
    if workers is not None and scheduler is not None:
        raise ExperimentError("give either workers (a local pool) or a Dask scheduler, not both")
    out = Path(out_dir)
    if not out.exists():
        if not out.parent.is_dir():
            raise ExperimentError(f"cannot create {out}: its folder {out.parent} does not exist; create it first")
        out.mkdir()
    cache = str(Path(cache_dir) if cache_dir is not None else out)
    say = log or (lambda _msg: None)
    prob = builtin_problem(problem)
    quick = config.observer == "lstm-quick"

    def paths(m: str, s: int) -> tuple[Path, Path]:
        stem = f"{method_file_name(m)}-seed{s}"
        return out / f"{stem}.jsonl", out / f"{stem}.json"

    results: dict[str, dict[str, dict]] = {m: {} for m in methods}
    todo: list[tuple[str, int]] = []
    for m in methods:
        for s in seeds:
            done = _load_json(paths(m, s)[1])
            ident = _pirate_identity(problem, m, s, config, points, trials, pirates, rule)
            if done is not None and _norm(done.get("identity")) == _norm(ident):
                results[m][str(s)] = done
            else:
                todo.append((m, s))
    executor = (_Dask(scheduler) if scheduler is not None else
                _Inline() if workers == 0 else _LocalPool(workers or _default_workers()))
    failed: list[dict] = []
    try:
        factories = {m: agent_factory(m, config.deam_warmup) for m in methods}
        if config.learned:  # one pretraining (and check) per seed before the studies that share it
            pre = {executor.submit(_pretrain_task, problem, s, quick, cache): s
                   for s in sorted({s for _, s in todo}) if not _check_ready(prob, s, quick, cache)}
            while pre:
                done, _ = executor.wait_first(list(pre))
                for fut in done:
                    s = pre.pop(fut)
                    res = fut.result()
                    say(f"{'pretrained' if res['trained'] else 'found'} observer {res['observer_hash']} for {problem} "
                        f"seed {s}; {_check_line(res['observer_check'])}")
        pending = {}
        for m, s in todo:
            rec, res = paths(m, s)
            ident = _pirate_identity(problem, m, s, config, points, trials, pirates, rule)
            pending[executor.submit(_pirate_task, ident, config, str(rec), str(res), cache, factories[m])] = (m, s)
        while pending:
            done, _ = executor.wait_first(list(pending))
            for fut in done:
                m, s = pending.pop(fut)
                try:
                    res = fut.result()
                except Exception as exc:  # one failed study must not stop the others
                    failed.append({"run": f"{problem}|{m}|{s}", "error": f"{type(exc).__name__}: {exc}"})
                    say(f"FAILED pirate study {m} seed {s}: {type(exc).__name__}: {exc}")
                    continue
                results[m][str(s)] = res
                cp = ", ".join(f"{n}: {p:.2f}" for n, p in res["capture_probability"].items())
                say(f"pirates {problem} {m} seed {s}: capture probability after {cp} ({res['wall_s']:.1f} s)")
    except BaseException:
        executor.close(cancel=True)
        raise
    executor.close()
    checks = {RunSpec(problem, m, int(s)): r.get("observer_check") for m, by in results.items() for s, r in by.items()}
    summary = {"format": PIRATE_FORMAT, "problem": problem, "methods": methods, "seeds": seeds, "interactions": points,
               "trials": int(trials), "pirates": int(pirates), "rule": rule, "config": config.to_dict(),
               "results": results, "failed": failed, "observer_checks": observer_checks(checks, config)}
    _write_atomic(out / "pirates.json", _dump(summary))
    return _clean(summary)
