"""The command-line interface: ``python -m dpp <command> ...``.

Each command lives in its own module with a ``register(subparsers)`` function.  Bad input exits
with code 2 and a one-line message on stderr (no traceback); so does an output or cache folder that
cannot be written.  Ctrl-C exits with code 130 and one line (a resumable command says how far it
got and that rerunning it resumes).  ``python -m dpp`` alone prints the help on stderr and exits 2,
as every command with subcommands does.  ``python -m dpp --version`` prints the version; with
``--verbose`` also the software and machine (:func:`dpp.environment.environment`, what run headers
record as ``environment``).
"""

from __future__ import annotations

import argparse
import errno
import importlib
import sys
import warnings

from dpp import __version__
from dpp.errors import DPPError, Interrupted

__all__ = ["main", "build_parser"]

#: Modules that register subcommands, in help order.  A module that is absent is skipped.
COMMAND_MODULES = ("dpp.cli.plan", "dpp.cli.observer", "dpp.cli.rdpp", "dpp.cli.experiment", "dpp.cli.figures",
                   "dpp.cli.study")
COMMAND_MODULES += ("dpp.cli.frontier",)  # the static deception-cost frontier (issue 29)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m dpp",
        description="Deceptive path planning against learning observers: plan, observe, repeat.",
    )
    parser.add_argument("--version", action="store_true",
                        help="print the version and exit (with --verbose: also the software and machine)")
    parser.add_argument("--verbose", action="store_true", help="with --version: the environment block of run headers")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:
                continue
            raise
        module.register(sub)
    return parser


#: ``OSError`` numbers that are the user's to fix (a path), reported in one line with exit code 2.
_USER_ERRNOS = {errno.EACCES, errno.EPERM, errno.EROFS, errno.ENOSPC, errno.EDQUOT, errno.ENOTDIR, errno.EISDIR}


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.version:
        text = f"dpp {__version__}"
        if args.verbose:
            from dpp.environment import format_environment

            text += "\n" + format_environment()
        print(text)
        parser.exit(0)
    if not getattr(args, "func", None):
        parser.print_help(sys.stderr)
        return 2
    def one_line_warning(message, category, filename, lineno, file=None, line=None):
        print(f"warning: {message}", file=sys.stderr)

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("default")
            warnings.showwarning = one_line_warning
            return int(args.func(args) or 0)
    except DPPError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except FileNotFoundError as exc:
        print(f"error: file not found: {exc.filename}", file=sys.stderr)
        return 2
    except OSError as exc:
        if isinstance(exc, BrokenPipeError):  # e.g. piped into head
            return 0
        if exc.errno not in _USER_ERRNOS:
            raise
        print(f"error: cannot write or read {exc.filename or 'a file'}: {exc.strerror}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        sys.stderr.write("\n")  # past a progress bar's line
        what = str(exc) if isinstance(exc, Interrupted) else "interrupted"
        hint = "; rerun the same command to resume" if getattr(args, "resumable", False) else ""
        print(f"{what}{hint}", file=sys.stderr)
        return 130
