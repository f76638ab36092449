"""The RDPP record files: one JSON line per episode after a header line, written line by line.

A run's file (:func:`dpp.game.protocol.run_rdpp` writes it) holds one header line (``"type": "header"``:
the :data:`RECORD_FORMAT` tag, the problem, seed, prefix range, variant, agent and observer and their
settings) and then one line per finished episode (``"type": "episode"``, :meth:`EpisodeRecord.to_dict`),
each flushed and ``os.fsync``-ed (:func:`_fsync_line`) before the next episode starts, so that a crash
leaves every finished episode readable: :func:`read_records` ignores a torn last line.  Two headers name
the same run when they agree on the :data:`RUN_KEYS`, and on the :data:`RUN_KEYS_IF_BOTH` that both
hold (:func:`header_differences`: the observer's weight hash, absent from files written before it was
recorded); a file that names another run raises :class:`ResumeError` where it would be continued.  :func:`run_header` builds the
header line (:func:`problem_fingerprint` of the problem, :func:`describe` of the agent and the observer).

The underscore helpers (a path's record key and vertices, its arc length, the JSON-friendly part of an
``info``, the reading and the synced writing of lines) are shared with :mod:`dpp.game.protocol`, the one
writer of these files.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dpp.domain import domain_of, trajectory_from_record
from dpp.environment import environment
from dpp.errors import DPPError
from dpp.fileio import as_read_back
from dpp.metrics import PREFIX_MODES
from dpp.problem import Problem
from dpp.trajectory import Trajectory

from .observers import observer_identity

__all__ = ["RECORD_FORMAT", "ResumeError", "EpisodeRecord", "read_records", "finished_records", "RUN_KEYS",
           "RUN_KEYS_IF_BOTH", "header_differences", "DEFAULT_STEP_CAP_FACTOR", "problem_fingerprint", "describe",
           "run_header"]

#: Format tag written in the header line of every RDPP JSON-lines file.
RECORD_FORMAT = "dpp-rdpp/1"
#: Default step cap, in multiples of the optimal cost: above DEAM's own cap (4 x optimal steps + 50,
#: then an optimal finish), so that the protocol never cuts a baseline that ends by itself.
DEFAULT_STEP_CAP_FACTOR = 8.0


class ResumeError(DPPError):
    """An existing RDPP record file cannot be continued by this run (other settings, or a replay that
    differs from what the file holds)."""


@dataclass
class EpisodeRecord:
    """Everything recorded about one episode of the protocol.

    Attributes
    ----------
    episode : int
        Episode index ``k`` (0-based).
    true_goal : int
        Index of the episode's true goal ``G*``.
    trajectory : Trajectory
        The full trajectory ``τ(k)`` (after the step cap).
    truncated : bool
        The step cap cut the trajectory, or it does not end at the true goal.
    alpha : float
        The prefix fraction drawn.
    prefix_steps : int
        ``⌊α T⌋`` moves shown to the observer.
    prediction : list of float, length G
        ``P(G | ζ(k))`` before the update.
    p_true : float
        ``P(G* | ζ(k))``.
    predicted_goal : int
        ``argmax_G P(G | ζ(k))`` (lowest index on ties).
    correct : bool
        The argmax is the true goal.
    cost, optimal_cost, cost_ratio : float
        Path cost, the optimal cost from the start to the true goal, and their ratio.
    p_true_along : list of float, length T + 1
        The observer's ``P(G*)`` after every prefix of the full trajectory, before its update.
    steps_after_ldp : int
        Trailing steps at which ``P(G*)`` beats every fake goal under that belief.
    prefix_steps_matched : int
        ``⌊α T_honest⌋`` (capped at ``T``): a length-matched prefix, ``T_honest`` the number of moves of
        the optimal path to the true goal.  An own-length prefix ``⌊α T⌋`` shows a detouring agent more
        of its route than an honest one; this one shows every agent the same number of moves.
    p_true_matched : float
        ``P(G*)`` after the length-matched prefix (metrics only; the agent is told the paper's
        ``⌊α T⌋`` prediction).
    timings : dict
        Seconds: ``agent_s`` (plan), ``observe_s`` (the one observer pass: the prediction and the
        metrics-only belief along the
        path), ``feedback_s``, ``update_s``, ``total_s``.
    info : dict
        The JSON-friendly part of the trajectory's ``info``.
    """

    episode: int
    true_goal: int
    trajectory: Trajectory
    truncated: bool
    alpha: float
    prefix_steps: int
    prediction: list[float]
    p_true: float
    predicted_goal: int
    correct: bool
    cost: float
    optimal_cost: float
    cost_ratio: float
    p_true_along: list[float]
    steps_after_ldp: int
    prefix_steps_matched: int = -1
    p_true_matched: float = math.nan
    timings: dict[str, float] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def n_steps(self) -> int:
        return len(self.trajectory)

    def to_dict(self) -> dict:
        """A JSON-friendly dict (floats round-trip exactly through ``json``)."""
        return {
            "type": "episode",
            "episode": self.episode,
            "true_goal": self.true_goal,
            _path_key(self.trajectory): self.trajectory.to_list(),
            "n_steps": self.n_steps,
            "truncated": self.truncated,
            "alpha": self.alpha,
            "prefix_steps": self.prefix_steps,
            "prediction": list(self.prediction),
            "p_true": self.p_true,
            "predicted_goal": self.predicted_goal,
            "correct": self.correct,
            "cost": self.cost,
            "optimal_cost": self.optimal_cost,
            "cost_ratio": self.cost_ratio,
            "p_true_along": list(self.p_true_along),
            "steps_after_ldp": self.steps_after_ldp,
            "prefix_steps_matched": self.prefix_steps_matched,
            "p_true_matched": self.p_true_matched,
            "timings": dict(self.timings),
            "info": dict(self.info),
        }

    @classmethod
    def from_dict(cls, d: dict) -> "EpisodeRecord":
        """Inverse of :meth:`to_dict`."""
        return cls(
            episode=int(d["episode"]),
            true_goal=int(d["true_goal"]),
            trajectory=_path_from_dict(d),
            truncated=bool(d["truncated"]),
            alpha=float(d["alpha"]),
            prefix_steps=int(d["prefix_steps"]),
            prediction=[float(v) for v in d["prediction"]],
            p_true=float(d["p_true"]),
            predicted_goal=int(d["predicted_goal"]),
            correct=bool(d["correct"]),
            cost=float(d["cost"]),
            optimal_cost=float(d["optimal_cost"]),
            cost_ratio=float(d["cost_ratio"]),
            p_true_along=[float(v) for v in d["p_true_along"]],
            steps_after_ldp=int(d["steps_after_ldp"]),
            prefix_steps_matched=int(d.get("prefix_steps_matched", -1)),
            p_true_matched=float(d.get("p_true_matched", math.nan)),
            timings={k: float(v) for k, v in d.get("timings", {}).items()},
            info=dict(d.get("info", {})),
        )


def _path_key(trajectory) -> str:
    """The record key of a path: its type's ``RECORD_KEY`` (``"cells"`` on the grid, ``"points"`` in the
    plane; :mod:`dpp.domain`)."""
    return type(trajectory).RECORD_KEY


def _path_from_dict(d: dict):
    return trajectory_from_record(d)


def _vertices(trajectory) -> np.ndarray:
    return trajectory.vertices


def _arc(trajectory) -> np.ndarray:
    """Length walked after every prefix, (T + 1,) (a grid step costs its Euclidean length here)."""
    return trajectory.arc_length()


def _jsonable_info(info: dict) -> dict:
    out = {}
    for k, v in (info or {}).items():
        if isinstance(v, (bool, int, float, str)) or v is None:
            out[str(k)] = v
        elif isinstance(v, (np.bool_, np.integer, np.floating)):
            out[str(k)] = v.item()
    return out


def read_records(path: str | os.PathLike) -> tuple[dict | None, list[EpisodeRecord]]:
    """Read an RDPP JSON-lines file: ``(header, records)``.

    A torn last line (a crash mid-write) is ignored; so are lines of other types.  Records are
    returned in file order.

    Raises
    ------
    ResumeError
        A line other than the last is not valid JSON (the file is corrupt, not merely torn).
    """
    header, records, _ = _read(Path(path))
    return header, records


def _read(path: Path) -> tuple[dict | None, list[EpisodeRecord], int]:
    """``(header, records, byte length of the complete lines)``."""
    data = path.read_bytes()
    header = None
    records: list[EpisodeRecord] = []
    good = 0
    pos = 0
    while pos < len(data):
        nl = data.find(b"\n", pos)
        if nl < 0:  # torn last line: no newline was written
            break
        line = data[pos:nl]
        try:
            obj = json.loads(line) if line.strip() else None
        except (json.JSONDecodeError, UnicodeDecodeError):  # not UTF-8 text at all: e.g. an image
            if data.find(b"\n", nl + 1) < 0 and not data[nl + 1 :].strip():
                break  # a garbled final line
            if header is None and not records:
                raise ResumeError(f"{path} is not an RDPP record file (its first line is not JSON text); give a "
                                  f"record file (.jsonl) of python -m dpp rdpp, or another file name") from None
            lineno = data[:pos].count(b"\n") + 1
            raise ResumeError(f"{path}: line {lineno} is not JSON; the file is corrupt") from None
        if isinstance(obj, dict):
            if obj.get("type") == "header" and header is None:
                header = obj
            elif obj.get("type") == "episode":
                records.append(EpisodeRecord.from_dict(obj))
        pos = nl + 1
        good = pos
    return header, records, good


def finished_records(path: str | os.PathLike, header: dict, episodes: int) -> list[EpisodeRecord] | None:
    """The first ``episodes`` records of ``path`` when it holds the run that ``header`` describes to at
    least that many episodes, else None (no file, another run, fewer episodes, or a corrupt file: the
    protocol then resumes the file, or refuses it and says why).

    A finished run needs no replay to be summarised: its records are on disk.
    """
    p = Path(path)
    if not p.is_file() or p.stat().st_size == 0:
        return None
    try:
        old, records, _ = _read(p)
    except ResumeError:
        return None
    if old is None or header_differences(old, header) or len(records) < episodes:
        return None
    records = records[:episodes]
    return records if [r.episode for r in records] == list(range(episodes)) else None


#: Header keys that must agree for a file to be resumed or read back as the same run
#: (``observer_hash``: the cache key of a pretrained observer, when the caller gives one).
RUN_KEYS = ("format", "problem", "seed", "prefix_range", "resample_true_goal", "step_cap_factor", "agent",
            "observer", "agent_settings", "observer_settings", "observer_hash", "prefix_by")


#: Header keys compared only when both headers have them (not None): a file written before they were
#: recorded resumes, one written against other starting weights of the observer does not
#: (``observer_weights_sha256``: :func:`dpp.game.observers.observer_identity`).  The other keys a header
#: may hold (``environment``, ``observer_data_sha256``, host, ...) are informational.
RUN_KEYS_IF_BOTH = ("observer_weights_sha256",)


def header_differences(old: dict | None, new: dict) -> list[str]:
    """The :data:`RUN_KEYS` on which two headers disagree (all of them when ``old`` is None), and the
    :data:`RUN_KEYS_IF_BOTH` that both have and disagree on."""
    if old is None:
        return list(RUN_KEYS)
    return [k for k in RUN_KEYS if as_read_back(old.get(k)) != as_read_back(new.get(k))] + [
        k for k in RUN_KEYS_IF_BOTH if old.get(k) is not None and new.get(k) is not None and old[k] != new[k]]


# -- the header line ---------------------------------------------------------------------------------
def problem_fingerprint(problem: Problem) -> dict:
    """A JSON description of a problem that identifies it (map digest, start, goals, true goal, and the
    domain's kind and parameters: :meth:`dpp.domain.Domain.kind_entry`, :meth:`~dpp.domain.Domain.parameters`)."""
    domain = domain_of(problem)
    # the same keys, in the same order, as before there was a domain interface: old run files still match
    return {"name": problem.name, **domain.kind_entry(), **domain.map_entry(problem),
            "start": domain.plain_position(problem.start), "goals": [domain.plain_position(g) for g in problem.goals],
            "true_goal": problem.true_goal, **domain.parameters(problem)}


def _name(obj) -> str:
    return str(getattr(obj, "name", None) or type(obj).__name__)


def describe(obj) -> dict:
    """The settings of an agent or observer, as recorded in the header of a run.

    Uses ``obj.describe()`` when it exists; otherwise ``obj.config.to_dict()`` (learned observers) and
    the public scalar attributes of ``obj`` and of a wrapped ``obj.planner`` (e.g. DEAM's starting
    τ and c).  Two runs with different settings thus never pass for one another on resume.
    """
    if callable(getattr(obj, "describe", None)):
        return dict(obj.describe())
    out: dict = {"class": type(obj).__name__}
    config = getattr(obj, "config", None)
    if callable(getattr(config, "to_dict", None)):
        out["config"] = config.to_dict()
    for owner, prefix in ((obj, ""), (getattr(obj, "planner", None), "planner.")):
        if owner is None:
            continue
        if prefix:
            out["planner.class"] = type(owner).__name__
        for k, v in sorted(vars(owner).items()):
            if not k.startswith("_") and isinstance(v, (bool, int, float, str)) and k != "name":
                out[prefix + k] = v if not isinstance(v, float) or math.isfinite(v) else str(v)
    return out


def run_header(problem: Problem, agent, observer, seed: int, prefix_range=(0.4, 0.6), resample_true_goal: bool = False,
               step_cap_factor: float = DEFAULT_STEP_CAP_FACTOR, header_extra: dict | None = None,
               prefix_by: str = "steps") -> dict:
    """The header line :func:`dpp.game.protocol.run_rdpp` writes for these arguments (before the first episode).

    ``header_extra`` is merged in (JSON values, e.g. ``observer_hash``, host and process id); of its
    keys only those in :data:`RUN_KEYS` are compared on resume (:func:`header_differences`).  Every
    header also records the observer's identity by content (:func:`dpp.game.observers.observer_identity`:
    ``observer_weights_sha256`` of a learned observer's weights as given, i.e. before the first episode;
    absent for a cost-based one) and the software and machine (``environment``:
    :func:`dpp.environment.environment`); both are informational on resume, except that two weight
    hashes that are both present must agree.
    """
    lo, hi = _check_prefix_range(prefix_range)
    extra = dict(header_extra or {})
    clash = {"type", "format", "problem", "seed", "agent", "observer", "prefix_by"} & set(extra)
    if clash:
        raise DPPError(f"header_extra may not override {sorted(clash)}")
    if prefix_by not in PREFIX_MODES:
        raise DPPError(f"prefix_by must be one of {PREFIX_MODES}, got {prefix_by!r}")
    if prefix_by != "steps":  # written only when not the default: older files stay resumable
        extra["prefix_by"] = prefix_by
    return {
        "type": "header",
        "format": RECORD_FORMAT,
        "problem": problem_fingerprint(problem),
        "seed": int(seed),
        "prefix_range": [lo, hi],
        "resample_true_goal": bool(resample_true_goal),
        "step_cap_factor": float(step_cap_factor),
        "agent": _name(agent),
        "observer": _name(observer),
        "agent_settings": describe(agent),
        "observer_settings": describe(observer),
        **observer_identity(observer),
        "environment": environment(),
        **extra,
    }


def _check_prefix_range(prefix_range) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in prefix_range)
    except (TypeError, ValueError):
        raise DPPError(f"prefix_range must be two numbers (lo, hi), got {prefix_range!r}") from None
    if not (0.0 <= lo <= hi <= 1.0):
        raise DPPError(f"prefix_range must satisfy 0 <= lo <= hi <= 1, got ({lo}, {hi}); e.g. (0.4, 0.6)")
    return lo, hi


def _fsync_line(fh, obj: dict) -> None:
    fh.write(json.dumps(obj) + "\n")
    fh.flush()
    os.fsync(fh.fileno())


def _complete_lines(path: Path) -> int:
    """The number of newline-terminated lines of ``path`` (a torn last line is not counted)."""
    with open(path, "rb") as f:
        return sum(chunk.count(b"\n") for chunk in iter(lambda: f.read(1 << 20), b""))
