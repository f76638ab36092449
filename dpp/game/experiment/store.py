"""The run store: record files read without parsing every line, a lock per run file, and the output
folder's ``experiment.json`` / ``index.json`` read back (:func:`read_experiment`); files are written with
:func:`dpp.fileio.write_atomic`."""

from __future__ import annotations

import json
import os
import socket
import time
from pathlib import Path

from ..protocol import read_records
from .config import ExperimentError, RunSpec, run_file

__all__ = ["LOCK_WAIT_S", "read_experiment"]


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
