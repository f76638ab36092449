"""What an experiment is, in one object (:class:`ExperimentSpec`): the suite and its problems, the
methods, the seeds, the episodes, the observer and the protocol settings.

The command line (``python -m dpp experiment``, ``--spec FILE.json``), the Python API
(:func:`dpp.game.experiment.run_experiment`), the reproduction plans (:mod:`dpp.game.profiles`) and
the runner's tasks all take one.  Its JSON form is the experiment folder's ``experiment.json``
(format :data:`~dpp.game.experiment.config.EXPERIMENT_FORMAT`: ``config`` holds the observer and protocol
settings, ``invocation`` the grid), so every folder made so far holds its spec, and a spec file is
rerun or resumed with ``python -m dpp experiment --spec DIR/experiment.json``.

A learned agent's own settings (its learner settings) are part of its method name
(``demp:profile=adaptive:M=4``, :class:`~dpp.game.registry.MethodSpec`), so the methods carry them.
How an experiment is run (workers, a Dask scheduler, the observer cache folder) is not part of it.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Iterable

import numpy as np

from dpp.fileio import json_text, write_atomic
from dpp.suites import suite_problems

from ..registry import MethodSpec
from .config import EXPERIMENT_FORMAT, ExperimentConfig, ExperimentError, RunSpec

__all__ = ["ExperimentSpec", "plan_runs", "experiment_document"]

#: The keys of a spec's grid (``invocation`` in ``experiment.json``), in their order there.
GRID_KEYS = ("suite", "problems", "methods", "seeds", "episodes")


def experiment_document(config: dict, grid: dict) -> dict:
    """The JSON object of ``experiment.json`` (and of a spec file): format, configuration and grid."""
    return {"format": EXPERIMENT_FORMAT, "config": config, "invocation": grid}


def _grid(suite: str, methods: Iterable, seeds, problems: Iterable[str] | None
          ) -> tuple[list[str], list[MethodSpec], list[int]]:
    """The validated grid: ``(problems, methods, seeds)`` (see :func:`plan_runs`)."""
    names = list(suite_problems(suite))
    if problems is not None:
        wanted = [p.strip() for p in problems if p.strip()]
        unknown = [p for p in wanted if p not in names]
        if unknown:
            raise ExperimentError(f"problem(s) {', '.join(unknown)} are not in suite {suite!r} ({', '.join(names)})")
        if not wanted:
            raise ExperimentError("--problems lists no problem")
        names = [p for p in names if p in wanted]
    texts = [m for m in (str(m).strip() for m in methods) if m]
    if not texts:
        raise ExperimentError("no methods given; e.g. --methods honest,am,deam")
    if len(set(texts)) != len(texts):
        raise ExperimentError(f"methods {texts} repeat a name")
    specs = [MethodSpec.parse(m) for m in texts]  # raises UnknownMethodError by name (and for bad settings)
    files: dict[str, str] = {}
    for m in specs:
        other = files.setdefault(m.file_name, m.text)
        if other != m.text:
            raise ExperimentError(f"methods {other!r} and {m.text!r} would share the run file name "
                                  f"{m.file_name!r}; rename one")
    if isinstance(seeds, (int, np.integer)):
        if seeds < 1:
            raise ExperimentError(f"seeds must be at least 1, got {seeds}")
        seeds = list(range(int(seeds)))
    else:
        seeds = [int(s) for s in seeds]
        if not seeds or len(set(seeds)) != len(seeds) or min(seeds) < 0:
            raise ExperimentError(f"seeds {seeds} must be distinct non-negative integers")
    return names, specs, seeds


def plan_runs(suite: str, methods: Iterable, seeds: int | Iterable[int], problems: Iterable[str] | None = None
              ) -> tuple[list[str], list[str], list[int], list[RunSpec]]:
    """The grid of an experiment: ``(problems, methods, seeds, runs)``.

    ``methods`` are names or :class:`~dpp.game.registry.MethodSpec` (returned as names); ``seeds`` is a
    count ``N`` (seeds ``0 .. N-1``) or a list of seeds; ``problems`` restricts the suite to those of
    its problems.

    Raises
    ------
    UnknownSuiteError, UnknownMethodError, ExperimentError
        An unknown suite or method, a problem not in the suite, an empty or repeated list.
    """
    names, specs, seeds = _grid(suite, methods, seeds, problems)
    texts = [m.text for m in specs]
    return names, texts, seeds, [RunSpec(p, m, s) for p in names for s in seeds for m in texts]


@dataclass(frozen=True)
class ExperimentSpec:
    """One experiment: every (problem, method, seed) of its grid is one RDPP run of ``episodes`` episodes
    against the observer and protocol of ``config``.

    Parameters
    ----------
    suite : str
        A suite name (:func:`dpp.suites.suite_problems`).
    methods : iterable of str or MethodSpec
        The agents (names with settings, ``demp:M=4``), each parsed once into a
        :class:`~dpp.game.registry.MethodSpec`.
    seeds : int or iterable of int
        ``N`` (seeds ``0 .. N-1``) or the seeds.
    episodes : int
        ``K`` episodes per run.
    problems : iterable of str, optional
        Those of the suite's problems to run (default all), kept in the suite's order.
    config : ExperimentConfig, optional
        The observer, its online-update settings and the protocol settings (prefix range and rule, step
        cap, DEAM's warm-up); default the learned ``lstm`` observer, α ∈ [0.4, 0.6].

    Raises
    ------
    UnknownSuiteError, UnknownMethodError, ExperimentError
        A bad grid or episode count (the message names it).

    Examples
    --------
    >>> spec = ExperimentSpec("drl-13", ["honest", "demp:M=4"], 2, 50, config=ExperimentConfig(observer="am"))
    >>> spec.problems, [m.text for m in spec.methods], spec.seeds, len(spec.runs)
    (('drl-13',), ['honest', 'demp:M=4'], (0, 1), 4)
    >>> ExperimentSpec.from_dict(spec.to_dict()) == spec
    True
    """

    suite: str
    methods: tuple[MethodSpec, ...]
    seeds: tuple[int, ...]
    episodes: int
    problems: tuple[str, ...] | None = None
    config: ExperimentConfig = field(default_factory=ExperimentConfig)

    def __post_init__(self) -> None:
        if not isinstance(self.config, ExperimentConfig):
            raise ExperimentError(f"config must be an ExperimentConfig, got {type(self.config).__name__}")
        episodes = self.episodes
        if isinstance(episodes, bool) or not isinstance(episodes, (int, float, np.integer)) \
                or int(episodes) != episodes or episodes < 1:
            raise ExperimentError(f"episodes must be a positive integer, got {episodes!r}")
        names, specs, seeds = _grid(str(self.suite), self.methods, self.seeds, self.problems)
        object.__setattr__(self, "suite", str(self.suite))
        object.__setattr__(self, "episodes", int(episodes))
        object.__setattr__(self, "problems", tuple(names))
        object.__setattr__(self, "methods", tuple(specs))
        object.__setattr__(self, "seeds", tuple(seeds))

    @property
    def method_names(self) -> list[str]:
        """The methods' canonical names (:attr:`MethodSpec.text`), in order."""
        return [m.text for m in self.methods]

    @property
    def runs(self) -> list[RunSpec]:
        """Every run of the grid: problems, then seeds, then methods."""
        return [RunSpec(p, m, s) for p in self.problems for s in self.seeds for m in self.method_names]

    def grid(self) -> dict:
        """The grid as ``experiment.json`` holds it (``invocation``: suite, problems, methods, seeds, episodes)."""
        return {"suite": self.suite, "problems": list(self.problems), "methods": self.method_names,
                "seeds": list(self.seeds), "episodes": self.episodes}

    def with_grid(self, grid: dict) -> "ExperimentSpec":
        """This experiment with the grid ``grid`` (a dict as :meth:`grid` gives; e.g. a folder's, extended)."""
        return ExperimentSpec(grid["suite"], grid["methods"], grid["seeds"], grid["episodes"], grid["problems"],
                              self.config)

    def to_dict(self) -> dict:
        """The JSON object of this spec: ``experiment.json``'s (:func:`experiment_document`)."""
        return experiment_document(self.config.to_dict(), self.grid())

    @classmethod
    def from_dict(cls, data, source: str = "the spec") -> "ExperimentSpec":
        """The spec of a JSON object as :meth:`to_dict` writes it (an ``experiment.json``).

        Keys left out of ``config`` take their defaults (older folders leave some out).

        Raises
        ------
        ExperimentError
            Not such an object: another format, a missing or unknown key, a bad value (the message
            names ``source`` and the key).
        UnknownSuiteError, UnknownMethodError
            An unknown suite or method in the grid.
        """
        if not isinstance(data, dict):
            raise ExperimentError(f"{source} is not a JSON object of an experiment")
        if data.get("format") != EXPERIMENT_FORMAT:
            raise ExperimentError(f"{source} has format {data.get('format')!r}, not {EXPERIMENT_FORMAT!r}")
        config, grid = data.get("config"), data.get("invocation")
        if not isinstance(config, dict) or not isinstance(grid, dict):
            raise ExperimentError(f"{source} needs the objects 'config' (observer and protocol settings) and "
                                  f"'invocation' (the grid: {', '.join(GRID_KEYS)})")
        known = {f.name for f in fields(ExperimentConfig)}
        for what, got, keys in (("config", config, known), ("invocation", grid, set(GRID_KEYS))):
            unknown = sorted(set(got) - keys)
            if unknown:
                raise ExperimentError(f"{source}: unknown key(s) {', '.join(unknown)} in {what!r}; known: "
                                      f"{', '.join(sorted(keys))}")
        missing = [k for k in GRID_KEYS if k not in grid]
        if missing:
            raise ExperimentError(f"{source}: 'invocation' lacks {', '.join(missing)}")
        try:
            cfg = ExperimentConfig(**config)
            if not isinstance(grid["methods"], list) or not isinstance(grid["problems"], (list, type(None))):
                raise TypeError("methods and problems must be lists")
            return cls(grid["suite"], grid["methods"], grid["seeds"], grid["episodes"], grid["problems"], cfg)
        except ExperimentError as exc:
            raise ExperimentError(f"{source}: {exc}") from None
        except (TypeError, ValueError) as exc:
            raise ExperimentError(f"{source}: a value of the wrong type ({exc})") from None

    def save(self, path: str | os.PathLike) -> Path:
        """Write the spec as JSON to ``path`` (atomically); returns the path."""
        path = Path(path)
        write_atomic(path, json_text(self.to_dict()))
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> "ExperimentSpec":
        """The spec in a JSON file, or in an experiment folder's ``experiment.json``.

        Raises
        ------
        FileNotFoundError
            No such file.
        ExperimentError
            Not valid JSON, or not a spec (:meth:`from_dict`).
        """
        path = Path(path)
        if path.is_dir():
            path = path / "experiment.json"
        try:
            data = json.loads(path.read_bytes())
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ExperimentError(f"{path} is not a JSON spec of an experiment ({exc})") from None
        return cls.from_dict(data, str(path))
