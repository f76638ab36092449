"""Pirate studies of several methods and seeds on one problem, on the runner's executors (resumable)."""

from __future__ import annotations

import os
import socket
import time
from pathlib import Path
from typing import Callable, Iterable

from dpp.builtin_problems import builtin_problem
from dpp.fileio import as_read_back, json_text, to_plain, write_atomic
from dpp.problem import Problem

from ..records import ResumeError
from ..registry import agent_factory, method_file_name
from .config import ExperimentConfig, ExperimentError, RunSpec, _identity
from .executors import check_executor_args, drain, make_executor
from .runner import plan_runs
from .store import _file_state, _load_json, _RunLock
from .summary import observer_checks
from .tasks import _check_line, _check_ready, _observer_for, _one_thread, _pretrain_task, _weights_of_file

__all__ = ["PIRATE_FORMAT", "run_pirate_experiment"]

#: Format tag of the pirate study results (``<method>-seed<S>.json`` and ``pirates.json``).
PIRATE_FORMAT = "dpp-pirate-experiment/1"


def _pirate_identity(problem: str, method: str, seed: int, config: ExperimentConfig, interactions: list[int],
                     trials: int, pirates: int, rule: str, calibrate: bool = False) -> dict:
    ident = {"format": PIRATE_FORMAT, "problem": problem, "method": method, "seed": int(seed), "config": config.to_dict(),
             "interactions": list(interactions), "trials": int(trials), "pirates": int(pirates), "rule": rule}
    return {**ident, "calibrate": True} if calibrate else ident  # without the key: studies made before it


def _pirate_task(identity: dict, config: ExperimentConfig, record_path: str, result_path: str, cache_dir: str,
                 factory: Callable[[Problem, int], object]) -> dict:
    """One pirate study (:func:`dpp.game.pirate_capture.run_pirate_study`): the protocol's records resume by replay."""
    from ..pirate_capture import run_pirate_study

    out = Path(record_path)
    with _RunLock(out):
        _one_thread(load=config.learned)
        t0 = time.perf_counter()
        problem = builtin_problem(identity["problem"])
        seed = identity["seed"]
        run_identity = _identity(RunSpec(identity["problem"], identity["method"], seed), config)
        header, _ = _file_state(out)
        if header is not None and as_read_back(header.get("experiment")) != as_read_back(run_identity):
            raise ResumeError(f"{out} holds another run ({header.get('experiment')!r}); it is left as it is")
        observer, extra = _observer_for(problem, seed, config, cache_dir)
        weights = _weights_of_file(header, observer)
        agent = factory(problem, seed)
        _one_thread(load=False)
        study = run_pirate_study(problem, agent, observer, identity["interactions"], identity["trials"],
                                 identity["pirates"], seed, config.prefix_range, out, resume=True,
                                 step_cap_factor=config.step_cap_factor,
                                 header_extra={"experiment": run_identity, "host": socket.gethostname(),
                                               "pid": os.getpid(), **extra}, rule=identity["rule"],
                                 calibrate=bool(identity.get("calibrate")))
    result = {"identity": identity, **study.to_dict(), "observer_hash": extra.get("observer_hash"),
              "observer_weights_sha256": weights,
              "observer_check": extra.get("observer_check"), "host": socket.gethostname(), "pid": os.getpid(),
              "wall_s": time.perf_counter() - t0, "records": out.name}
    write_atomic(Path(result_path), json_text(result))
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
    calibrate: bool = False,
) -> dict:
    """Pirate studies of several methods and seeds on one problem, on the runner's executors (resumable).

    Each (method, seed) runs the RDPP protocol against the (problem, seed) observer of ``config``
    (pretrained and checked once, cached) and measures the capture probability of frozen copies after
    each number of ``interactions`` over ``trials`` trials (:func:`dpp.game.pirate_capture.run_pirate_study`).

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
    calibrate : bool
        Also run every pirate rule and the pirates told at φ on the same trials (``by_rule`` of each
        study; :mod:`dpp.game.pirate_calibration` reads them).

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
    from ..pirate import DEFAULT_PIRATE_RULE, _check_rule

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
    check_executor_args(workers, scheduler)
    out = Path(out_dir)
    if not out.exists():
        if not out.parent.is_dir():
            raise ExperimentError(f"cannot create {out}: its folder {out.parent} does not exist; create it first")
        out.mkdir()
    cache = str(Path(cache_dir) if cache_dir is not None else out)
    say = log or (lambda _msg: None)
    prob = builtin_problem(problem)
    learned = config.observer  # the learned observer by name (its family and size: pretraining_recipe)

    def paths(m: str, s: int) -> tuple[Path, Path]:
        stem = f"{method_file_name(m)}-seed{s}"
        return out / f"{stem}.jsonl", out / f"{stem}.json"

    results: dict[str, dict[str, dict]] = {m: {} for m in methods}
    todo: list[tuple[str, int]] = []
    for m in methods:
        for s in seeds:
            done = _load_json(paths(m, s)[1], "running the study again")
            ident = _pirate_identity(problem, m, s, config, points, trials, pirates, rule, calibrate)
            if done is not None and as_read_back(done.get("identity")) == as_read_back(ident):
                results[m][str(s)] = done
            else:
                todo.append((m, s))
    factories = {m: agent_factory(m, config.deam_warmup) for m in methods}
    failed: list[dict] = []

    def pretrained(s: int, res: dict) -> None:
        say(f"{'pretrained' if res['trained'] else 'found'} observer {res['observer_hash']} for {problem} "
            f"seed {s}; {_check_line(res['observer_check'])}")

    def studied(label: tuple[str, int], res: dict) -> None:
        m, s = label
        results[m][str(s)] = res
        cp = ", ".join(f"{n}: {p:.2f}" for n, p in res["capture_probability"].items())
        say(f"pirates {problem} {m} seed {s}: capture probability after {cp} ({res['wall_s']:.1f} s)")

    def study_failed(label: tuple[str, int], exc: Exception) -> None:  # one failed study must not stop the others
        m, s = label
        failed.append({"run": f"{problem}|{m}|{s}", "error": f"{type(exc).__name__}: {exc}"})
        say(f"FAILED pirate study {m} seed {s}: {type(exc).__name__}: {exc}")

    with make_executor(workers, scheduler) as executor:
        if config.learned:  # one pretraining (and check) per seed before the studies that share it (a failure stops)
            drain(executor, {executor.submit(_pretrain_task, problem, s, learned, cache): s
                             for s in sorted({s for _, s in todo}) if not _check_ready(prob, s, learned, cache)}, pretrained)
        pending = {}
        for m, s in todo:
            rec, res = paths(m, s)
            ident = _pirate_identity(problem, m, s, config, points, trials, pirates, rule, calibrate)
            pending[executor.submit(_pirate_task, ident, config, str(rec), str(res), cache, factories[m])] = (m, s)
        drain(executor, pending, studied, study_failed)
    checks = {RunSpec(problem, m, int(s)): r.get("observer_check") for m, by in results.items() for s, r in by.items()}
    summary = {"format": PIRATE_FORMAT, "problem": problem, "methods": methods, "seeds": seeds, "interactions": points,
               "trials": int(trials), "pirates": int(pirates), "rule": rule, "calibrate": bool(calibrate),
               "config": config.to_dict(),
               "results": results, "failed": failed, "observer_checks": observer_checks(checks, config)}
    write_atomic(out / "pirates.json", json_text(summary))
    return to_plain(summary, nan_as_none=True, unknown=None)
