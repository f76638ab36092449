"""``python -m dpp study NAME [options]``: run one of the research studies of :mod:`dpp.studies`.

``python -m dpp study --help`` lists them; ``python -m dpp study NAME --help`` shows a study's options.
"""

from __future__ import annotations

import argparse

from dpp.studies import STUDIES, run_study, summary

__all__ = ["register"]


def register(sub) -> None:
    """Add the ``study`` command to the subparsers ``sub`` of :func:`dpp.cli.build_parser`."""
    listing = "\n".join(f"  {name:<22} {summary(name)}" for name in STUDIES)
    p = sub.add_parser(
        "study", help="run a research study (the analyses behind results/)",
        description="Run a research study of dpp.studies with its own options.",
        epilog=f"studies:\n{listing}\n\nexamples:\n  python -m dpp study m_ablation --help\n"
               "  python -m dpp study learning_claims --runs results/paper/experiments/drl-49/runs.csv --out out/claims",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("name", metavar="NAME", choices=STUDIES,
                   help="the study (see the list below)")
    p.add_argument("argv", nargs=argparse.REMAINDER, metavar="...", help="the study's own options (NAME --help)")
    p.set_defaults(func=lambda args: run_study(args.name, args.argv))
