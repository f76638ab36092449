"""The research studies: the analyses behind ``results/``, one module each, run as
``python -m dpp study NAME [options]`` (``python -m dpp study --help`` lists them).

Each study is a module of this package with a ``main(argv) -> int`` that parses its own options (so
``python -m dpp study NAME --help`` shows them) and functions a test or another study can import
(``from dpp.studies import m_ablation``).  They sit above the repeated game: they run experiments
with :mod:`dpp.game` and read its records, and they write the tables and verdicts that
``results/README.md`` indexes.

>>> STUDIES[:3]  # in the order they were added (a new study goes at the end)
('learning_check', 'learning_claims', 'm8_check')
>>> summary("m_ablation")
"DeMP's meta-episodes M, judged by the rule of ``results/learning/M-ABLATION.md``."
"""

from __future__ import annotations

import argparse
import ast
import importlib
import importlib.util
from pathlib import Path

from dpp.errors import DPPError

__all__ = ["STUDIES", "summary", "run_study", "study_parser"]

#: The studies by name (the module of this package that holds each).
STUDIES: tuple[str, ...] = (
    "learning_check", "learning_claims", "m8_check", "m_ablation", "tune_learners", "observer_agreement",
    "observer_check_study", "pirate_study", "readme_numbers", "compare", "pairing_audit", "learning_frontier",
    "family_matrix", "cross_capability", "held_out",
)


def _name(name: str) -> str:
    """``name``, checked to be one of :data:`STUDIES`.

    Raises
    ------
    DPPError
        No such study.
    """
    if name not in STUDIES:
        raise DPPError(f"unknown study {name!r}; choose one of {', '.join(STUDIES)} (python -m dpp study --help)")
    return name


def summary(name: str) -> str:
    """The first line of study ``name``'s docstring, read from its source without importing it (so the
    CLI's help costs no import of the heavy packages).

    Parameters
    ----------
    name : str
        A study of :data:`STUDIES`.

    Returns
    -------
    str
        The summary line.
    """
    origin = importlib.util.find_spec(f"{__name__}.{_name(name)}").origin
    doc = ast.get_docstring(ast.parse(Path(origin).read_text(encoding="utf-8"))) or ""
    return doc.split("\n", 1)[0].strip()


def run_study(name: str, argv: list[str] | None = None) -> int:
    """Run study ``name`` with its own options ``argv`` (as ``python -m dpp study NAME ARGV...``).

    Parameters
    ----------
    name : str
        A study of :data:`STUDIES`.
    argv : list of str, optional
        The study's options.

    Returns
    -------
    int
        The study's exit status (0 done, 2 bad input).

    Raises
    ------
    DPPError
        No such study.
    """
    module = importlib.import_module(f"{__name__}.{_name(name)}")
    return int(module.main(list(argv or [])) or 0)


def study_parser(name: str, doc: str) -> tuple[argparse.ArgumentParser, argparse._SubParsersAction]:
    """The option parser of a study with subcommands: ``python -m dpp study NAME``, its docstring's first line as
    the description and the whole docstring as the epilog (so ``--help`` shows the study's rule), and its
    required subcommand parsers (``dest="what"``).

    >>> ap, sub = study_parser("held_out", "The held-out check.\\n\\nMore.")
    >>> ap.prog, ap.description
    ('python -m dpp study held_out', 'The held-out check.')
    """
    ap = argparse.ArgumentParser(prog=f"python -m dpp study {name}", description=doc.split("\n", 1)[0],
                                 epilog=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    return ap, ap.add_subparsers(dest="what", required=True)
