"""Shared pieces of the CLI: problem arguments, method registry, error handling.

This module sits on top of every layer (it may import planners, observers, learners); nothing in
``dpp`` below the CLI imports it.
"""

from __future__ import annotations

import argparse
import errno
import json
import math
import os
import shutil
import sys
import tempfile
from pathlib import Path

from dpp.errors import DPPError
from dpp.text import table_width, text_table
from dpp.fileio import to_plain
from dpp.game.observers import COST_OBSERVERS, is_cost_observer, make_cost_observer
from dpp.game.registry import PLANNER_METHODS, make_planner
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
    "is_cost_observer",
    "print_json",
    "output_file",
    "output_dir",
    "writable_folder",
    "cache_folder",
    "parse_seeds",
    "MAX_EPISODES",
    "MAX_SEEDS",
    "check_episodes",
    "check_free_space",
    "add_quiet_arg",
    "add_seeds_arg",
    "refuse_inapplicable",
    "text_table",
    "table_width",
    "elapsed_bar",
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
                   "benchmark), road-NAME-K (OpenStreetMap roads), optionally NAME/gK for goal K as the true goal ('python -m dpp maps' lists them)")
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
    if p.exists() and not os.access(p, os.W_OK):
        raise CLIError(f"{option} {str(p)!r} is read-only; choose another path")
    writable_folder(folder, option, p)
    return p


def writable_folder(folder: str | Path, option: str = "--out", named: str | Path | None = None) -> Path:
    """``folder`` if a file can be created in it, checked by creating (and removing) one.

    ``os.access`` is not enough: it says yes on a read-only file system for root, and some virtual
    folders (``/proc``) refuse files with "not found".  The check runs before any long work, so an
    output that cannot be written fails at once, not after an hour of training.

    Raises
    ------
    CLIError
        The folder is not writable (the message names the option, the path and the reason).
    """
    folder = Path(folder)
    try:
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".dpp-write-check-"):
            pass
    except OSError as exc:
        what = f"{str(named)!r}: folder {str(folder)!r}" if named is not None else f"folder {str(folder)!r}"
        if exc.errno == errno.ENOENT and folder.is_dir():  # /proc, /sys: the folder is there, files are not allowed
            reason = "it does not allow creating files, e.g. a virtual folder of the system"
        else:
            reason = exc.strerror or str(exc)
        raise CLIError(f"{option} {what} is not writable ({reason}); choose another path") from None
    return folder


#: The most episodes one run takes: 250 times the paper's 400, below what fills a disk before it says so.
MAX_EPISODES = 100_000
#: The most seeds one command takes (the paper's grids have 5 to 10): a larger count is a typo.
MAX_SEEDS = 10_000
#: Record bytes one episode needs at most on the built-in maps (about 2 KB on drl-N), for the disk check.
RECORD_BYTES_PER_EPISODE = 4096


def check_episodes(episodes: int, option: str = "--episodes") -> int:
    """``episodes``, checked to lie in ``1 .. MAX_EPISODES``.

    Raises
    ------
    CLIError
        Fewer than one episode, or more than :data:`MAX_EPISODES` (the message names the bound).
    """
    if episodes < 1:
        raise CLIError(f"{option} must be at least 1, got {episodes}")
    if episodes > MAX_EPISODES:
        raise CLIError(f"{option} {episodes} is more than {MAX_EPISODES:,}, the most one run takes (the paper's runs "
                       f"have 400); give at most {MAX_EPISODES}")
    return episodes


def check_free_space(folder: str | Path, episodes: int, option: str = "--out") -> None:
    """Refuse a run whose records would not fit on the disk of ``folder`` (:data:`RECORD_BYTES_PER_EPISODE`
    per episode), before any work.

    Raises
    ------
    CLIError
        The folder's file system has less room than the run needs (the message gives both sizes).
    """
    need = int(episodes) * RECORD_BYTES_PER_EPISODE
    try:
        free = shutil.disk_usage(folder).free
    except OSError:  # no answer (a special file system): the write itself reports a full disk
        return
    if free < need:
        raise CLIError(f"{option}: {episodes} episodes need about {need / 1e6:.1f} MB of records, but {str(folder)!r} "
                       f"has {free / 1e6:.1f} MB free; free some space or run fewer episodes")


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
        output_file(p, option)  # the parent must exist and be writable
        try:
            p.mkdir()
        except OSError as exc:
            raise CLIError(f"{option} {str(p)!r}: cannot create the folder ({exc.strerror or exc}); choose another path") from None
    return writable_folder(p, option)


def cache_folder(path: str | Path | None, option: str = "--cache-dir") -> Path:
    """The pretrained-observer cache: ``path`` (created like an output folder, :func:`output_dir`) or,
    with None, the default (:func:`observers.cache.default_cache_dir`, created with its parents);
    checked writable before anything is pretrained into it.

    Raises
    ------
    CLIError
        The folder cannot be created or written (the message says how to pick another one).
    """
    if path is not None:
        return output_dir(path, option)
    from observers.cache import default_cache_dir

    d = default_cache_dir()
    hint = "give --cache-dir DIR, set DPP_CACHE_DIR, or pass --no-cache"
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CLIError(f"the observer cache {str(d)!r} cannot be created ({exc.strerror or exc}); {hint}") from None
    try:
        return writable_folder(d, "the observer cache")
    except CLIError:
        raise CLIError(f"the observer cache {str(d)!r} is not writable; {hint}") from None


# -- shared options --------------------------------------------------------------------------------
def add_quiet_arg(parser: argparse.ArgumentParser, what: str = "no progress bars or messages on stderr") -> None:
    """``--quiet`` and its alias ``--no-progress`` (one spelling of one thing in every command)."""
    parser.add_argument("--quiet", "--no-progress", dest="quiet", action="store_true",
                        help=f"{what} (they never go to stdout); --no-progress is the same")


def parse_seeds(text: str | int, option: str = "--seeds") -> list[int]:
    """Seeds as every command writes them: a count ``N`` (seeds ``0 .. N-1``), a list ``0,3,7`` or a range
    ``2-4`` (both ends included), or lists of ranges (``0-2,5``).  One seed ``s`` alone is ``s-s`` (or
    ``s,``), since a bare number is a count.

    Raises
    ------
    CLIError
        Not of that form, a negative or repeated seed, or no seed at all.
    """
    s = str(text).strip()
    form = f"{option} {s!r}: give a count N (seeds 0..N-1), a list 0,3,7 or a range 2-4"
    try:
        if "," not in s and "-" not in s:
            n = int(s)
            if n < 1:
                raise CLIError(f"{option} {s}: a bare number is a count of seeds (0..N-1), at least 1; for seed "
                               f"{n} alone write {n}-{n} or {n},")
            if n > MAX_SEEDS:
                raise CLIError(f"{option} {s}: more than {MAX_SEEDS:,} seeds, the most one command takes; give fewer")
            return list(range(n))
        seeds: list[int] = []
        for part in (t.strip() for t in s.split(",")):
            if not part:
                continue
            if "-" in part:
                a, b = (int(v) for v in part.split("-"))
                if b < a:
                    raise CLIError(f"{option} {s!r}: range {part} runs backwards")
                if len(seeds) + b - a + 1 > MAX_SEEDS:
                    raise CLIError(f"{option} {s!r}: more than {MAX_SEEDS:,} seeds, the most one command takes; give fewer")
                seeds.extend(range(a, b + 1))
            else:
                seeds.append(int(part))
    except CLIError:  # a CLIError is a ValueError too: keep its own message
        raise
    except ValueError:
        raise CLIError(form) from None
    if not seeds:
        raise CLIError(form)
    if len(set(seeds)) != len(seeds):
        raise CLIError(f"{option} {s!r} repeats a seed")
    return seeds


def add_seeds_arg(parser: argparse.ArgumentParser, default: str | None = None, required: bool = False,
                  extra: str = "") -> None:
    """``--seeds``: a count ``N`` or a list / range (:func:`parse_seeds`), the same in every command."""
    d = f" (default {default})" if default is not None else ""
    parser.add_argument("--seeds", default=default, required=required, metavar="N|LIST",
                        help=f"seeds: a count N (0..N-1), a list 0,3,7 or a range 2-4{d}{extra}")


def refuse_inapplicable(given: dict[str, bool], applies: dict[str, tuple[bool, str]], context: str) -> None:
    """Refuse options that do not apply: ``given`` option -> given?; ``applies`` option -> (applies?, to
    what); ``context`` names the choice they do not apply to (e.g. ``--method am``).

    Raises
    ------
    CLIError
        One line naming every given option that does not apply, and what each applies to.
    """
    by_target: dict[str, list[str]] = {}
    for opt, was in given.items():
        if was and not applies[opt][0]:
            by_target.setdefault(applies[opt][1], []).append(opt)
    if by_target:
        parts = [f"{', '.join(opts)} {'does' if len(opts) == 1 else 'do'} not apply to {context} "
                 f"({'an option' if len(opts) == 1 else 'options'} of {to})" for to, opts in by_target.items()]
        n = sum(len(v) for v in by_target.values())
        raise CLIError("; ".join(parts) + f"; drop {'it' if n == 1 else 'them'}")


class elapsed_bar:
    """A line on stderr that counts the seconds of work whose length is unknown in advance (``with
    elapsed_bar("preparing ..."):``), so that it is not silent; it ends with the seconds it took.
    Nothing is printed when ``enabled`` is false.  With ``ticking=False`` no counting line is drawn
    (the work draws its own bar) and only the closing line with the seconds is printed."""

    def __init__(self, desc: str, enabled: bool = True, ticking: bool = True) -> None:
        self.desc, self.enabled, self.ticking = desc, enabled, ticking
        self._t0 = 0.0
        self.bar = self._thread = None

    def __enter__(self) -> "elapsed_bar":
        if not self.enabled:
            return self
        import threading
        import time

        self._t0 = time.perf_counter()
        if not self.ticking:
            return self

        from tqdm import tqdm

        self.bar = tqdm(total=None, desc=self.desc, bar_format="{desc}: {elapsed}", file=sys.stderr, leave=False)
        self._stop = threading.Event()

        def tick() -> None:
            while not self._stop.wait(0.5):
                self.bar.refresh()

        self._thread = threading.Thread(target=tick, daemon=True)
        self._thread.start()
        return self

    def __exit__(self, exc_type, *_exc) -> None:
        if self.enabled and not self.ticking:
            import time

            if exc_type is None:
                print(f"{self.desc}: done in {time.perf_counter() - self._t0:.1f} s", file=sys.stderr, flush=True)
            return
        if self.bar is None:
            return
        self._stop.set()
        self._thread.join()
        seconds = self.bar.format_dict["elapsed"]
        self.bar.close()
        if exc_type is None:
            print(f"{self.desc}: done in {seconds:.1f} s", file=sys.stderr, flush=True)


# -- text tables: dpp.text (the game layer prints them too) -------------------------------------


# -- planners and cost-based observers: one registry, in dpp.game.registry ----------------------
METHODS = PLANNER_METHODS


def print_json(obj) -> None:
    """One JSON object on one line of stdout."""
    sys.stdout.write(json.dumps(to_plain(obj, unknown=None)) + "\n")
    sys.stdout.flush()
