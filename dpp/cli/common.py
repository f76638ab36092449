"""Shared pieces of the CLI: problem arguments, method registry, error handling.

This module sits on top of every layer (it may import planners, observers, learners); nothing in
``dpp`` below the CLI imports it.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from dpp.errors import DPPError
from dpp.fileio import to_plain
from dpp.game.registry import COST_OBSERVERS, PLANNER_METHODS, make_cost_observer, make_planner
from dpp.grid import GridMap, read_map
from dpp.moves import SQRT2
from dpp.problem import Problem
from dpp.builtin_problems import GENERATED_PROBLEMS, builtin_map, builtin_problem

__all__ = [
    "CLIError",
    "add_problem_args",
    "problem_from_args",
    "parse_cell",
    "load_map",
    "problems_file",
    "make_planner",
    "METHODS",
    "make_cost_observer",
    "COST_OBSERVERS",
    "print_json",
    "output_file",
    "output_dir",
]


class CLIError(DPPError):
    """Bad command-line input (exit code 2)."""


def parse_cell(text: str) -> tuple[int, int]:
    """Parse ``"X,Y"`` into a cell."""
    try:
        x, y = text.split(",")
        return (int(x), int(y))
    except ValueError:
        raise CLIError(f"cell {text!r} must be written X,Y with integers, e.g. 3,40") from None


def load_map(spec: str) -> GridMap:
    """A ``.map`` path, a benchmark map name (``49_low``, ... shipped with the package) or a built-in map /
    built-in problem's name."""
    from dpp.drl import BENCHMARK_MAPS, benchmark_map

    p = Path(spec)
    if p.suffix == ".map" or p.exists():
        return read_map(p)
    if spec in BENCHMARK_MAPS:
        return benchmark_map(spec)
    return builtin_map(spec)


def problems_file(spec: str) -> Path:
    """A ``drl.GR``-style problem file: a path, or ``drl`` / ``drl.GR`` for the benchmark shipped with the package."""
    from dpp.drl import benchmark_dir

    p = Path(spec)
    if not p.exists() and spec in ("drl", "drl.GR"):
        return benchmark_dir() / "drl.GR"
    return p


def add_problem_args(parser: argparse.ArgumentParser, required: bool = True) -> None:
    """``--problem NAME`` (alias ``--scenario``) or ``--map MAP --start X,Y --goals X,Y ...``, plus ``--true-goal`` and ``--diagonal-cost``."""
    g = parser.add_argument_group("problem (a built-in problem, or a map with start and goals)")
    g.add_argument("--problem", "--scenario", dest="problem", metavar="NAME", help=f"built-in problem: {', '.join(GENERATED_PROBLEMS)}, drl-1 .. drl-40 (the drl.GR "
                   "benchmark), optionally NAME/gK for goal K as the true goal ('python -m dpp maps' lists them)")
    g.add_argument("--map", help="a MovingAI .map file, a benchmark map (49_low, 49_high, 100_island, 100_maze, empty) or a built-in map name")
    g.add_argument("--start", help="start cell X,Y (x = column, y = row, 0-based from the top left)")
    g.add_argument("--goals", nargs="+", metavar="X,Y", help="candidate goals")
    g.add_argument("--true-goal", type=int, default=None, help="index of the true goal among --goals (default 0)")
    g.add_argument(
        "--diagonal-cost",
        type=float,
        default=None,
        help="cost of a diagonal move (default sqrt(2); 1.414 for drl-N and with --problems, as drl.GR)",
    )
    parser.set_defaults(_problem_required=required)


def problem_from_args(args: argparse.Namespace) -> Problem:
    """Build the problem the arguments describe (raises :class:`CLIError` / domain errors)."""
    diag = SQRT2 if args.diagonal_cost is None else float(args.diagonal_cost)
    if not (math.isfinite(diag) and diag > 0):
        raise CLIError(f"--diagonal-cost must be a positive number, got {args.diagonal_cost}")
    if args.problem:
        if args.map or args.start or args.goals:
            raise CLIError("give either --problem or --map/--start/--goals, not both")
        p = builtin_problem(args.problem, args.diagonal_cost)  # None: the problem's own default
        if args.true_goal is not None:
            p = p.with_true_goal(args.true_goal)
        return p
    if not (args.map and args.start and args.goals):
        raise CLIError("a problem needs --problem NAME, or all of --map MAP --start X,Y --goals X,Y X,Y ...")
    grid = load_map(args.map)
    goals = tuple(parse_cell(g) for g in args.goals)
    return Problem(grid, parse_cell(args.start), goals, 0 if args.true_goal is None else args.true_goal, diag,
                   name=Path(args.map).stem)


# -- output paths ----------------------------------------------------------------------------------
def output_file(path: str | Path, option: str = "--out") -> Path:
    """An output file path, checked by the one rule of every command: its folder must already exist.

    Commands never create the parents of an output file (a typo would otherwise make folders anywhere,
    e.g. at the root of the file system); only a folder named as an output *directory* is created
    (:func:`output_dir`).

    Raises
    ------
    CLIError
        The folder does not exist or is a file (the message names it and how to fix it).
    """
    p = Path(path)
    folder = p.parent if str(p.parent) else Path(".")
    if not folder.is_dir():
        what = "is a file, not a folder" if folder.exists() else "does not exist"
        raise CLIError(f"{option} {str(p)!r}: folder {str(folder)!r} {what}; create it first (mkdir -p {folder}) "
                       f"or choose another path")
    if p.is_dir():
        raise CLIError(f"{option} {str(p)!r} is a folder; give a file name")
    return p


def output_dir(path: str | Path, option: str = "--out") -> Path:
    """An output directory: created if missing, but its parent folder must exist (see :func:`output_file`).

    Raises
    ------
    CLIError
        The parent does not exist, or the path is a file.
    """
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise CLIError(f"{option} {str(p)!r} is a file; give a folder")
    if not p.exists():
        output_file(p, option)  # the parent must exist
        p.mkdir()
    return p


# -- planners and cost-based observers: one registry, in dpp.game.registry ----------------------
METHODS = PLANNER_METHODS


def print_json(obj) -> None:
    """One JSON object on one line of stdout."""
    sys.stdout.write(json.dumps(to_plain(obj, unknown=None)) + "\n")
    sys.stdout.flush()
