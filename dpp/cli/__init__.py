"""The command-line interface: ``python -m dpp <command> ...``.

Each command lives in its own module with a ``register(subparsers)`` function.  Bad input exits
with code 2 and a one-line message on stderr (no traceback).
"""

from __future__ import annotations

import argparse
import importlib
import sys
import warnings

from dpp.errors import DPPError

__all__ = ["main", "build_parser"]

#: Modules that register subcommands, in help order.  A module that is absent is skipped.
COMMAND_MODULES = ("dpp.cli.plan", "dpp.cli.observer", "dpp.cli.rdpp", "dpp.cli.experiment")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m dpp",
        description="Deceptive path planning against learning observers: plan, observe, repeat.",
    )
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


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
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
    except BrokenPipeError:  # e.g. piped into head
        return 0
