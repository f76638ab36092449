"""The work of one task, as it runs in a worker process: pretrain and check an observer, or run (or
resume) one RDPP run under its file lock and return its metrics."""

from __future__ import annotations

import os
import socket
import sys
import time
from pathlib import Path
from typing import Callable

from dpp.builtin_problems import builtin_problem
from dpp.fileio import as_read_back
from dpp.problem import Problem

from ..protocol import ResumeError, run_rdpp
from ..observers import build_observer, observer_identity, pretraining_recipe
from .config import ExperimentConfig, RunSpec, _identity
from .spec import ExperimentSpec
from .store import _file_state, _RunLock
from .summary import run_metrics


def _one_thread(load: bool = True) -> None:
    """One torch thread in this worker (tiny networks run fastest so, and workers share the cores).

    With ``load=False`` torch is only configured if something already imported it (a run against a
    cost-based observer with a static agent never needs it).
    """
    if load or "torch" in sys.modules:
        import torch

        torch.set_num_threads(1)


def _observer_key(problem: Problem, seed: int, observer: str) -> str:
    """The cache key of the learned observer named ``observer`` (``lstm``, ``memory-quick``, ...) of
    ``(problem, seed)``."""
    from observers.cache import observer_cache_key, observer_configs

    recipe = pretraining_recipe(observer)
    return observer_cache_key(problem, *observer_configs(seed, recipe["quick"], recipe["family"]), seed)


def _pretrain_task(problem_name: str, seed: int, observer: str, cache_dir: str) -> dict:
    """Pretrain and check (or find in the cache) the learned observer named ``observer`` of ``(problem,
    seed)``; returns its key, the check's summary and where it ran."""
    from observers.cache import check_summary, checked_observer

    _one_thread()
    t0, c0 = time.perf_counter(), time.process_time()
    problem = builtin_problem(problem_name)
    key = _observer_key(problem, seed, observer)
    cached = (Path(cache_dir) / "observers" / f"{key}.pt").is_file()
    _, got, report = checked_observer(problem, seed, cache_dir=cache_dir, **pretraining_recipe(observer))
    return {"observer_hash": got, "observer_weights_sha256": report.get("observer_weights_sha256"), "trained": not cached,
            "host": socket.gethostname(), "pid": os.getpid(),
            "wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0,
            "observer_check": check_summary(report)}


def _check_ready(problem: Problem, seed: int, observer: str, cache_dir: str) -> bool:
    """Whether the learned observer named ``observer`` of ``(problem, seed)`` and its check report are
    both in the cache."""
    from observers.cache import cached_check

    key = _observer_key(problem, seed, observer)
    return ((Path(cache_dir) / "observers" / f"{key}.pt").is_file()
            and cached_check(problem, seed, cache_dir=cache_dir, **pretraining_recipe(observer)) is not None)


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
    """The observer a run of ``(problem, seed)`` faces (:func:`dpp.game.observers.build_observer`), and its
    header entries (``observer_hash`` and ``observer_check`` for a learned one, from the cache when there)."""
    if not config.learned:
        return build_observer(config.observer, problem, seed).observer, {}
    from observers.cache import check_summary

    built = build_observer(config.observer, problem, seed, update=config.update_settings(),
                           fixed=config.fixed_observer, checked=True, cache_dir=cache_dir)
    return built.observer, {"observer_hash": built.cache_key, "observer_check": check_summary(built.check_report)}


def _weights_of_file(header: dict | None, observer) -> str | None:
    """The ``observer_weights_sha256`` of the episodes of a run file about to be run or resumed against
    ``observer`` (before it is fine-tuned): the observer's own for a new file (``header`` None), the
    file's record for a resumed one (the protocol refuses one with other weights), None (unknown) for a
    file written before headers named the weights."""
    return (observer_identity(observer) if header is None else header).get("observer_weights_sha256")


def _run_task(spec: RunSpec, experiment: ExperimentSpec, path: str, cache_dir: str,
              factory: Callable[[Problem, int], object], runner_pid: int | None = None) -> dict:
    """One run of ``experiment`` (its configuration and episode count): build the agent and observer,
    run (or resume) the protocol, return its metrics."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    with _RunLock(out):
        return _run_locked(spec, experiment.config, experiment.episodes, out, cache_dir, factory, runner_pid)


def _run_locked(spec: RunSpec, config: ExperimentConfig, episodes: int, out: Path, cache_dir: str, factory,
                runner_pid: int | None) -> dict:
    _one_thread(load=config.learned)
    t0, c0 = time.perf_counter(), time.process_time()
    problem = builtin_problem(spec.problem)
    identity = _identity(spec, config)
    header, before = _file_state(out)
    if header is not None and as_read_back(header.get("experiment")) != as_read_back(identity):
        raise ResumeError(f"{out} holds another run ({header.get('experiment')!r}); it is left as it is")
    extra = {"experiment": identity, "host": socket.gethostname(), "pid": os.getpid()}
    observer, more = _observer_for(problem, spec.seed, config, cache_dir)
    extra.update(more)
    weights = _weights_of_file(header, observer)
    agent = factory(problem, spec.seed)
    _one_thread(load=False)  # a learned agent may have loaded torch
    records = run_rdpp(problem, agent, observer, episodes, spec.seed, config.prefix_range, out,
                       step_cap_factor=config.step_cap_factor, resume=True, header_extra=extra,
                       on_episode=_stop_if_orphaned(runner_pid), prefix_by=config.prefix_by)
    return {"host": extra["host"], "pid": extra["pid"], "wall_s": time.perf_counter() - t0,
            "cpu_s": time.process_time() - c0, "episodes_before": int(before), "observer_hash": extra.get("observer_hash"),
            "observer_weights_sha256": weights, "observer_check": extra.get("observer_check"),
            "metrics": run_metrics(records[:episodes], problem, config.prefix_range, prefix_by=config.prefix_by)}
