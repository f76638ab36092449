"""The run store: an experiment's output folder (:class:`RunStore`: ``experiment.json``, the run files
classified by what they hold, ``index.json``), record files read without parsing every line, a lock per
run file, and the folder read back for figure scripts (:func:`read_experiment`).  Every file is written
with :func:`dpp.fileio.write_atomic`."""

from __future__ import annotations

import json
import os
import socket
import time
import warnings
from pathlib import Path
from typing import Callable

from dpp.fileio import as_read_back, json_text, write_atomic
from dpp.problem import Problem

from ..protocol import read_records
from .config import EXPERIMENT_FORMAT, ExperimentConfig, ExperimentError, RunSpec, _identity, run_file
from .spec import experiment_document
from .summary import run_metrics

__all__ = ["LOCK_WAIT_S", "RunStore", "read_experiment"]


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


#: Seconds a run waits for the lock of its file (a killed writer may take a moment to die).
LOCK_WAIT_S = 5.0


class _RunLock:
    """An exclusive ``flock`` on ``<run file>.lock`` while a run writes its file.

    Two processes never append to one run file (e.g. a rerun started while an orphaned worker of a
    killed runner still finishes its run).  The operating system drops the lock when its holder dies, so
    a crash leaves no stale lock (only, then, the empty-ish file, which the next run of that file takes
    over and removes); where ``fcntl`` is missing the lock is a no-op.

    The holder removes the lock file before it lets go, so a finished run leaves none behind.  A waiting
    process may then hold a lock on the removed file: after locking, it checks that the path still names
    the file it locked, and starts over when it does not.
    """

    def __init__(self, path: Path) -> None:
        self.path = path.with_name(path.name + ".lock")
        self.fh = None

    def __enter__(self) -> "_RunLock":
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX
            return self
        deadline = time.monotonic() + LOCK_WAIT_S
        while True:
            fh = open(self.path, "a+")
            try:
                fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                if time.monotonic() >= deadline:
                    fh.seek(0)
                    holder = fh.read().strip() or "another process"
                    fh.close()
                    raise ExperimentError(
                        f"{self.path.with_suffix('')} is being written by {holder}; wait for it or stop it"
                    ) from None
                fh.close()
                time.sleep(0.05)
                continue
            try:
                same = os.fstat(fh.fileno()).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            fh.close()  # locked a file its holder had just removed: lock the one the path names now
        self.fh = fh
        self.fh.seek(0)
        self.fh.truncate()
        self.fh.write(f"{socket.gethostname()}:{os.getpid()}\n")
        self.fh.flush()
        return self

    def __exit__(self, *exc) -> None:
        if self.fh is not None:
            try:
                os.unlink(self.path)  # still locked: a waiter that got the old file sees it is gone
            except FileNotFoundError:  # pragma: no cover - removed by hand
                pass
            self.fh.close()  # releases the lock


def _load_json(path: Path, corrupt: str | None = None) -> dict | None:
    """The JSON object in ``path``; None when it is missing, or unreadable or not a JSON object.

    ``corrupt`` says what happens instead of reading a file that is there but unreadable (e.g. ``"rebuilt
    from the run files"``): given, that is said in a warning (the command line prints it as one line), so
    that a file is never replaced without a word.
    """
    try:
        obj = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return None
    except (OSError, ValueError) as exc:  # ValueError: not JSON, or not UTF-8 text
        obj, reason = None, f"{type(exc).__name__}: {exc}"[:120]
    else:
        reason = f"a JSON {type(obj).__name__}, not an object"
    if isinstance(obj, dict):
        return obj
    if corrupt is not None:
        warnings.warn(f"{path} is corrupt ({reason}); {corrupt}", stacklevel=2)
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
        what = "a corrupt experiment.json" if (d / "experiment.json").exists() else "no experiment.json"
        raise ExperimentError(f"{d} holds {what}; run 'python -m dpp experiment --out {d}' with its grid (again) first")
    inv = exp.get("invocation", {})
    runs = [{"problem": p, "method": m, "seed": s, "path": str(run_file(d, RunSpec(p, m, s)))}
            for p in inv.get("problems", []) for s in inv.get("seeds", []) for m in inv.get("methods", [])]
    index = _load_json(d / "index.json", "read without it (rerun the experiment to rebuild it)") or {}
    return {"experiment": exp, "index": index.get("runs", {}), "pretrainings": index.get("observers", {}),
            "summary": _load_json(d / "summary.json", "read without it (rerun the experiment to rebuild it)"),
            "runs": runs}


def _listing(values: list) -> str:
    return ", ".join(map(str, values)) or "none"


def grid_differences(before: dict, now: dict) -> list[str]:
    """What differs between two grids (``invocation`` dicts of ``experiment.json``), in words."""
    out = []
    if int(before.get("episodes", 0)) != int(now["episodes"]):
        out.append(f"{before.get('episodes')} episodes per run, not {now['episodes']}")
    for key in ("methods", "problems", "seeds"):
        old, new = list(before.get(key, [])), list(now[key])
        if set(old) != set(new):
            extra, missing = [v for v in new if v not in old], [v for v in old if v not in new]
            words = f"{key} {_listing(old)}"
            if extra:
                words += f"; this run adds {_listing(extra)}"
            if missing:
                words += f"; this run leaves out {_listing(missing)}"
            out.append(words)
    return out


def union_grid(before: dict, now: dict) -> dict:
    """The grid that holds both: methods in the folder's order then the new ones, problems in the suite's
    order (``now``'s, then any others of the folder), seeds sorted, the larger episode count."""
    problems = list(now["problems"]) + [p for p in before.get("problems", []) if p not in now["problems"]]
    return {**now, "methods": list(before.get("methods", [])) + [m for m in now["methods"] if m not in before.get("methods", [])],
            "problems": problems, "seeds": sorted(set(before.get("seeds", [])) | set(now["seeds"])),
            "episodes": max(int(before.get("episodes", 0)), int(now["episodes"]))}


#: Seconds between two writes of ``index.json`` while runs finish (it is always written at the end).
INDEX_WRITE_INTERVAL_S = 2.0


class RunStore:
    """An experiment's output folder: ``experiment.json`` (one configuration per folder), the run files
    and ``index.json`` (per run: status, where and how long it ran, metrics; per observer pretrained here:
    where and how long).

    The index is a cache and a log: whether a run is finished is always decided from its record file
    (:meth:`classify`).

    Parameters
    ----------
    out : Path
        The output folder (it exists).
    config : ExperimentConfig
    episodes : int
        ``K``: a run is finished with at least this many episodes.
    """

    def __init__(self, out: Path, config, episodes: int) -> None:
        self.out, self.config, self.episodes = Path(out), config, int(episodes)
        old = _load_json(self.out / "index.json", "rebuilding it from the run files") or {}
        self.runs: dict[str, dict] = old.get("runs", {})
        # observer key -> where and how long its pretraining (and check) ran: the task durations a
        # wall-time projection for more workers needs (benchmarks/bench_experiment.py)
        self.observers: dict[str, dict] = old.get("observers", {})
        self._last_write = 0.0

    def claim(self, invocation: dict, extend: bool = False) -> dict:
        """Write ``experiment.json``: this configuration and the grid (``invocation``: suite, problems,
        methods, seeds, episodes), and return the grid the folder now holds.

        A folder holds one experiment: the same configuration and the same grid.  A rerun of the same
        grid resumes it.  Another grid (more episodes, other methods, problems or seeds) is refused,
        naming the difference, unless ``extend``: then the folder's grid grows to the union of methods,
        problems and seeds at the larger episode count, every run of it is run (or found finished), and
        the summary covers all of it.  Another configuration (observer, prefix range, ...) or suite is
        always refused.

        Raises
        ------
        ExperimentError
            Another configuration or suite, or another grid without ``extend``.
        """
        path = self.out / "experiment.json"
        old = _load_json(path, "writing it anew from this command's settings (each run file's header is still "
                               "checked against them)")
        new = self.config.to_dict()
        if old is not None and as_read_back(old.get("config")) != as_read_back(new):
            was = old.get("config", {})
            # a key absent on one side is that side's default (ExperimentConfig.to_dict leaves defaults out)
            default = ExperimentConfig(observer=self.config.observer).to_dict() | {"prefix_by": "steps"}
            keys = list(new) + [k for k in was if k not in new]
            diff = [f"{k} {as_read_back(was.get(k, default.get(k)))!r} -> {as_read_back(new.get(k, default.get(k)))!r}"
                    for k in keys if as_read_back(was.get(k)) != as_read_back(new.get(k))]
            raise ExperimentError(f"{self.out} holds an experiment with other settings ({'; '.join(diff)}); "
                                  f"use another --out folder")
        grid = dict(invocation)
        before = (old or {}).get("invocation")
        if before:
            if before.get("suite") != grid["suite"]:
                raise ExperimentError(f"{self.out} holds an experiment of suite {before.get('suite')!r}, not "
                                      f"{grid['suite']!r}; use another --out folder")
            diff = grid_differences(before, grid)
            if diff and not extend:
                raise ExperimentError(
                    f"{self.out} holds another grid ({'; '.join(diff)}); use another --out folder, or --extend "
                    f"(extend=True) to grow the folder's grid on purpose: the union of methods, problems and seeds "
                    f"at the larger episode count, all run, one summary")
            if diff:
                grid = union_grid(before, grid)
        write_atomic(path, json_text(experiment_document(new, grid)))
        self.episodes = int(grid["episodes"])
        return grid

    def classify(self, runs: list[RunSpec], problem_of: Callable[[str], Problem], cache_dir: str
                 ) -> tuple[list[RunSpec], dict[RunSpec, dict], dict[RunSpec, dict | None]]:
        """Sort ``runs`` by their files (never by the index): ``(todo, metrics, checks)``.

        ``todo``: runs without a file or with fewer than ``K`` episodes (torn or short); ``metrics`` and
        ``checks``: the metrics and the observer check of each finished run (the metrics from the index
        when the file is unchanged since, else recomputed from the records).

        Raises
        ------
        ExperimentError
            A run file whose header names another run.
        """
        todo: list[RunSpec] = []
        results: dict[RunSpec, dict] = {}
        checks: dict[RunSpec, dict | None] = {}
        for spec in runs:
            path = run_file(self.out, spec)
            header, n = _file_state(path)
            if header is None:
                todo.append(spec)
                continue
            if as_read_back(header.get("experiment")) != as_read_back(_identity(spec, self.config)):
                raise ExperimentError(f"{path} holds another run ({header.get('experiment')!r}); move it away or use "
                                      f"another --out")
            if n < self.episodes:
                todo.append(spec)
                continue
            entry = self.runs.get(spec.run_id, {})
            checks[spec] = header.get("observer_check") or entry.get("observer_check")
            if checks[spec] is None and self.config.learned:  # a run written before runs recorded their check
                from observers.cache import cached_check, check_summary

                from ..observers import pretraining_recipe

                found = cached_check(problem_of(spec.problem), spec.seed, **pretraining_recipe(self.config.observer),
                                     cache_dir=cache_dir)
                checks[spec] = check_summary(found) if found else None
            stamp = self._stamp(spec)
            if entry.get("stamp") == stamp and entry.get("metrics"):
                results[spec] = entry["metrics"]
            else:
                _, records = read_records(path)
                results[spec] = run_metrics(records[: self.episodes], problem_of(spec.problem), self.config.prefix_range,
                                            prefix_by=self.config.prefix_by)
                self.runs[spec.run_id] = {**entry, "file": spec.relpath(), "status": "finished", "stamp": stamp,
                                          "metrics": results[spec]}
            self.runs[spec.run_id]["status"] = "finished"
            if header.get("observer_weights_sha256"):  # the file says which weights its episodes faced
                self.runs[spec.run_id]["observer_weights_sha256"] = header["observer_weights_sha256"]
            if checks[spec] is not None:
                self.runs[spec.run_id]["observer_check"] = checks[spec]
        return todo, results, checks

    def _stamp(self, spec: RunSpec) -> list:
        """What says a run file is unchanged since its metrics were booked: size, mtime, ``K``."""
        st = run_file(self.out, spec).stat()
        return [st.st_size, st.st_mtime_ns, self.episodes]

    def submitted(self, spec: RunSpec) -> None:
        self.runs.setdefault(spec.run_id, {}).update({"file": spec.relpath(), "status": "submitted"})

    def failed(self, spec: RunSpec, error: str) -> None:
        self.runs.setdefault(spec.run_id, {}).update({"file": spec.relpath(), "status": "failed", "error": error})

    def finished(self, spec: RunSpec, res: dict) -> None:
        """Book a run task's result (:func:`~dpp.game.experiment.tasks._run_task`)."""
        self.runs[spec.run_id] = {"file": spec.relpath(), "status": "finished", "host": res["host"], "pid": res["pid"],
                                  "wall_s": res["wall_s"], "cpu_s": res.get("cpu_s"),
                                  "episodes_before": res["episodes_before"],
                                  "observer_hash": res["observer_hash"],
                                  "observer_weights_sha256": res.get("observer_weights_sha256"),
                                  "observer_check": res.get("observer_check"),
                                  "stamp": self._stamp(spec), "metrics": res["metrics"]}

    def pretrained(self, spec: RunSpec, res: dict) -> None:
        """Book a pretraining task's result (:func:`~dpp.game.experiment.tasks._pretrain_task`) for the
        observer of ``spec``'s problem and seed, when it trained (not found in the cache)."""
        if res["trained"]:
            self.observers[res["observer_hash"]] = {"problem": spec.problem, "seed": spec.seed,
                                                    "observer_weights_sha256": res.get("observer_weights_sha256"),
                                                    "host": res["host"],
                                                    "pid": res["pid"], "wall_s": res["wall_s"], "cpu_s": res.get("cpu_s")}

    def write_index(self, force: bool = False) -> None:
        """Write ``index.json`` (at most every :data:`INDEX_WRITE_INTERVAL_S` seconds unless ``force``)."""
        if force or time.monotonic() - self._last_write > INDEX_WRITE_INTERVAL_S:
            write_atomic(self.out / "index.json",
                         json_text({"format": EXPERIMENT_FORMAT, "runs": self.runs, "observers": self.observers}))
            self._last_write = time.monotonic()
