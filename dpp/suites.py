"""Named suites of problems: the sets of problems an experiment runs on.

Suite names
-----------
``drl-49``
    The paper's 49 × 49 setting with five candidate goals: ``drl-13`` .. ``drl-16`` (map ``49_low``)
    and ``drl-21`` .. ``drl-24`` (map ``49_high``) of the ``drl.GR`` benchmark.
``drl-100``
    The 100 × 100 setting with five candidate goals: ``drl-29`` .. ``drl-32`` (``100_island``) and
    ``drl-37`` .. ``drl-40`` (``100_maze``).
``drl-all``
    All 40 benchmark problems.
``drl-49-c``, ``drl-100-c``, ``drl-all-c``
    The same problems in the continuous domain (``drl-N-c``, :mod:`dpp.continuous`).
``roads``
    The road problems on the shipped OpenStreetMap networks, ``road-oakland-1`` .. ``road-oakland-3`` and
    ``road-aguascalientes-1`` .. ``road-aguascalientes-3`` (the graph domain, :mod:`dpp.roads`).
any problem name
    A one-problem suite: a generated problem (``standard-49``, ``standard-100``, ``pirate-49``),
    ``drl-N``, or either with a ``/gK`` true-goal suffix (see :func:`dpp.builtin_problems.builtin_problem`).
``goals:NAME``
    Every candidate goal as the true goal: each problem of suite ``NAME`` (a named suite or a problem)
    once per candidate goal, named ``PROBLEM/g0`` .. ``PROBLEM/g{G-1}``; e.g. ``goals:drl-13`` is
    ``drl-13/g0`` .. ``drl-13/g4`` and ``goals:drl-49`` has 40 problems.

A suite expands to problem names in a fixed order (:func:`suite_problems`); build each problem with
:func:`dpp.builtin_problems.builtin_problem`.
"""

from __future__ import annotations

from .errors import DPPError
from .builtin_problems import GENERATED_PROBLEMS, builtin_problem, parse_problem_name, problem_names
from .roads import ROAD_PROBLEMS

__all__ = ["SUITES", "GOALS_PREFIX", "suite_problems", "list_suites", "UnknownSuiteError"]

#: The named suites: name -> (problem names, description).
SUITES: dict[str, tuple[tuple[str, ...], str]] = {
    "drl-49": (
        tuple(f"drl-{n}" for n in (*range(13, 17), *range(21, 25))),
        "49x49, five candidate goals: drl-13..16 (49_low) and drl-21..24 (49_high), as in the paper",
    ),
    "drl-100": (
        tuple(f"drl-{n}" for n in (*range(29, 33), *range(37, 41))),
        "100x100, five candidate goals: drl-29..32 (100_island) and drl-37..40 (100_maze), as in the paper",
    ),
    "drl-all": (tuple(f"drl-{n}" for n in range(1, 41)), "all 40 problems of drl.GR"),
    "drl-49-c": (
        tuple(f"drl-{n}-c" for n in (*range(13, 17), *range(21, 25))),
        "drl-49 in the continuous domain: points at the cells' centres, step length 1",
    ),
    "drl-100-c": (
        tuple(f"drl-{n}-c" for n in (*range(29, 33), *range(37, 41))),
        "drl-100 in the continuous domain: points at the cells' centres, step length 1",
    ),
    "drl-all-c": (tuple(f"drl-{n}-c" for n in range(1, 41)), "all 40 problems of drl.GR in the continuous domain"),
    "roads": (tuple(ROAD_PROBLEMS), "OpenStreetMap road networks (graph domain): road-oakland-1..3, "
                                    "road-aguascalientes-1..3"),
}

#: Prefix of the "every candidate goal as the true goal" suites: ``goals:NAME``.
GOALS_PREFIX = "goals:"


class UnknownSuiteError(DPPError):
    """A suite name that is neither a named suite, a problem name, nor ``goals:`` of one."""


def suite_problems(name: str) -> tuple[str, ...]:
    """The problem names of a suite (see the module docstring), in a fixed order.

    Raises
    ------
    UnknownSuiteError
        The name is not a suite, a problem, or ``goals:`` of either (the message lists the choices).

    Examples
    --------
    >>> suite_problems("drl-49")[:2], len(suite_problems("drl-100"))
    (('drl-13', 'drl-14'), 8)
    >>> suite_problems("goals:drl-13")
    ('drl-13/g0', 'drl-13/g1', 'drl-13/g2', 'drl-13/g3', 'drl-13/g4')
    """
    name = str(name).strip()
    if name.startswith(GOALS_PREFIX):
        inner = suite_problems(name[len(GOALS_PREFIX):])
        out = []
        for problem in inner:
            base, goal = parse_problem_name(problem)
            if goal is not None:
                raise UnknownSuiteError(
                    f"suite {name!r}: {problem!r} already fixes its true goal; write goals:{base} to vary it"
                )
            out.extend(f"{base}/g{k}" for k in range(builtin_problem(base).n_goals))
        return tuple(out)
    if name in SUITES:
        return SUITES[name][0]
    base, _ = parse_problem_name(name)
    if base in problem_names():
        builtin_problem(name)  # raises for a /gK that is not a goal
        return (name,)
    raise UnknownSuiteError(
        f"unknown suite {name!r}; choose one of {', '.join(SUITES)}, a problem name ({', '.join(GENERATED_PROBLEMS)}, "
        f"drl-1 .. drl-40, drl-1-c .. drl-40-c, road-NAME-K, optionally NAME/gK), or goals:NAME for every candidate goal as the "
        f"true goal"
    )


def list_suites() -> list[dict]:
    """One record per named suite: ``name``, ``problems``, ``description``."""
    return [{"name": n, "problems": list(p), "description": d} for n, (p, d) in SUITES.items()]
