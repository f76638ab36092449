"""The public deceptive path planning benchmark ``drl.GR`` (Lewis and Miller), shipped with the package.

The maps ``49_low``, ``49_high``, ``100_island``, ``100_maze``, ``empty`` (MovingAI format) and the
40 problems of ``drl.GR`` come from the public repository of Lewis and Miller, "Deceptive
reinforcement learning in model-free domains" (``alanlewis764/deceptive-rl``,
``gym_minigrid/maps/drl/``), released under the MIT license; the license text and this attribution
travel with the copy in ``dpp/data/drl/`` (``LICENSE``, ``README.md``).  ``reference_sample.json``
holds the original AM and Masters–Sardina ds1–ds4 paths for five of the problems.

Problems are named ``drl-N``, ``N`` the 1-based row of ``drl.GR`` (1–8 ``empty``, 9–16 ``49_low``,
17–24 ``49_high``, 25–32 ``100_island``, 33–40 ``100_maze``); the true goal is the file's goal 0 and
the diagonal cost is 1.414, which reproduces every recorded optimal cost.
"""

from __future__ import annotations

import dataclasses
import json
import warnings
from functools import lru_cache
from pathlib import Path

from .errors import InvalidProblemError
from .grid import GridMap, read_map
from .problem import ProblemRecord, read_problems

__all__ = [
    "BENCHMARK_DIAGONAL_COST",
    "BENCHMARK_MAPS",
    "benchmark_dir",
    "benchmark_map",
    "benchmark_records",
    "benchmark_problem",
    "reference_sample",
]

#: The diagonal move cost of ``drl.GR`` (literally 1.414, not √2).
BENCHMARK_DIAGONAL_COST = 1.414
#: The benchmark's maps, in the order of ``drl.GR``.
BENCHMARK_MAPS = ("empty", "49_low", "49_high", "100_island", "100_maze")


def benchmark_dir() -> Path:
    """The folder holding the benchmark files (``drl.GR``, the ``.map`` files, ``LICENSE``)."""
    return Path(__file__).resolve().parent / "data" / "drl"


@lru_cache(maxsize=None)
def benchmark_map(name: str) -> GridMap:
    """One benchmark map by name (``100_island``'s header/body mismatch warning is silenced)."""
    if name not in BENCHMARK_MAPS:
        raise InvalidProblemError(f"unknown benchmark map {name!r}; choose one of {', '.join(BENCHMARK_MAPS)}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return read_map(benchmark_dir() / f"{name}.map")


@lru_cache(maxsize=4)
def benchmark_records(diagonal_cost: float = BENCHMARK_DIAGONAL_COST) -> tuple[ProblemRecord, ...]:
    """The 40 problems of ``drl.GR`` (with their recorded optimal costs), in file order."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return tuple(read_problems(benchmark_dir() / "drl.GR", diagonal_cost=diagonal_cost))


def benchmark_problem(n: int, diagonal_cost: float = BENCHMARK_DIAGONAL_COST):
    """Problem ``drl-N`` (``N`` 1-based, the row of ``drl.GR``), named ``"drl-N"``.

    Raises
    ------
    InvalidProblemError
        ``N`` is not in 1..40.
    """
    records = benchmark_records(float(diagonal_cost))
    if not (isinstance(n, int) and 1 <= n <= len(records)):
        raise InvalidProblemError(f"benchmark problem drl-{n} does not exist; N runs from 1 to {len(records)}")
    return dataclasses.replace(records[n - 1].problem, name=f"drl-{n}")


def reference_sample() -> list[dict]:
    """The original AM and ds1–ds4 outputs for five benchmark problems (``reference_sample.json``)."""
    return json.loads((benchmark_dir() / "reference_sample.json").read_text())["problems"]
