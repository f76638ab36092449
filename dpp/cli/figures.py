"""``python -m dpp figures``: draw the figures of finished runs again, from an experiment folder or from
record files (``dpp.game.redraw``)."""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

from .common import CLIError, output_dir, print_json

__all__ = ["register"]


def register(sub) -> None:
    p = sub.add_parser(
        "figures",
        help="draw the figures of an experiment folder or of rdpp record files",
        description="Draw Figure 5 (P(G*|ζ) over the episodes, along the last episode's path, cost ratio, steps "
        "after the LDP) and the state-visit heatmaps of finished runs: every finished run of an experiment folder "
        "(python -m dpp experiment --out DIR; several folders of one grid are pooled run by run), or the record files "
        "of python -m dpp rdpp (one curve per agent; "
        "several files of one agent are its runs). Bands are the 95 %% Student-t interval from 5 runs per "
        "method; with fewer, every run is drawn. Writes the PNGs and captions.json (what each figure shows, "
        "what its bands are, the data).",
        epilog="examples:\n  python -m dpp figures out/exp49                      # -> out/exp49/figures/\n"
        "  python -m dpp figures out/am.jsonl out/deam.jsonl --out out/figs\n"
        "  python -m dpp figures out/rdpp_compare/*-seed*.jsonl --smooth 20\n"
        "  python -m dpp figures out/eval-a out/eval-b --methods frozen,naive:profile=adaptive \\\n"
        "      --label 'naive:profile=adaptive=naive (adaptive)' --out out/figs",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("sources", nargs="+", metavar="SOURCE",
                   help="an experiment folder (holding experiment.json; several folders of one suite, episodes and "
                        "observer are pooled), or one or more .jsonl record files")
    p.add_argument("--out", metavar="DIR",
                   help="where the PNGs go (created, its parent must exist; default SOURCE/figures for a folder, "
                        "the first file's folder/figures for record files)")
    p.add_argument("--smooth", type=int, default=10, metavar="N",
                   help="episodes of the moving average of P(G*|ζ) over the episodes (default 10)")
    p.add_argument("--window", type=int, default=None, metavar="W",
                   help="episodes of the heatmaps' first and last window (default 50, at most half a run)")
    p.add_argument("--methods", metavar="M,M",
                   help="experiment folders: the methods to draw, in this order (default every method)")
    p.add_argument("--label", action="append", default=[], metavar="METHOD=TEXT",
                   help="experiment folders: the legend label of a method (repeatable)")
    p.add_argument("--json", action="store_true", help="print one JSON object: out, figures (captions), notes")
    p.set_defaults(func=_cmd_figures)


def _cmd_figures(args) -> int:
    from dpp.game.redraw import draw_experiment, draw_run_files

    if args.smooth < 1:
        raise CLIError(f"--smooth must be at least 1, got {args.smooth}")
    if args.window is not None and args.window < 1:
        raise CLIError(f"--window must be at least 1, got {args.window}")
    sources = [Path(s) for s in args.sources]
    missing = [str(s) for s in sources if not s.exists()]
    if missing:  # before any other check, which would otherwise blame an option for a typo in a path
        raise CLIError(f"no such folder or record file: {', '.join(missing)}")
    folders = [s for s in sources if s.is_dir()]
    if folders:
        if len(folders) < len(sources):
            raise CLIError("give experiment folders, or record files (.jsonl), not both")
        if len({s.resolve() for s in folders}) < len(folders):
            raise CLIError("an experiment folder is given twice: give each once")
        for src in folders:
            if not (src / "experiment.json").is_file():
                raise CLIError(f"{src} holds no experiment.json: not an experiment folder (python -m dpp experiment "
                               f"--out {src} makes one); give record files (.jsonl) instead")
        methods = [m.strip() for m in args.methods.split(",") if m.strip()] if args.methods else None
        if args.methods is not None and not methods:
            raise CLIError("--methods is empty: name at least one method, or leave it out for all")
        labels = {}
        for item in args.label:
            # METHOD is name(:key=value)* (naive:profile=adaptive): the label follows the '=' after it, and
            # may hold '=' and ':' itself
            match = re.match(r"([^:=]+(?::[^:=]+=[^:=]*)*)=(.+)$", item, re.S)
            if not match or not match.group(1).strip() or not match.group(2).strip():
                raise CLIError(f"--label {item!r}: write METHOD=TEXT, e.g. --label 'naive:profile=adaptive=naive (adaptive)'")
            labels[match.group(1).strip()] = match.group(2).strip()
        out = output_dir(args.out or folders[0] / "figures", "--out")
        captions, notes = draw_experiment(folders if len(folders) > 1 else folders[0], out, args.smooth, args.window,
                                          methods, labels)
    else:
        if args.methods or args.label:
            raise CLIError("--methods and --label apply to experiment folders; record files are drawn per agent")
        missing = [str(s) for s in sources if not s.is_file()]
        if missing:
            raise CLIError(f"not a record file: {', '.join(missing)}")
        out = output_dir(args.out or sources[0].parent / "figures", "--out")
        captions, notes = draw_run_files(sources, out, args.smooth, args.window)
    (out / "captions.json").write_text(json.dumps({"sources": [str(s) for s in sources], "figures": captions,
                                                   "notes": notes}, indent=1) + "\n")
    if args.json:
        print_json({"out": str(out), "figures": captions, "notes": notes})
        return 0
    for c in captions:
        print(f"{out / c['file']}: {c['shows']} ({c['bands']})")
    for n in notes:
        print(f"note: {n}")
    print(f"{len(captions)} figure(s) in {out}; captions in {out / 'captions.json'}")
    return 0
