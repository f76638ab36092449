"""``python -m dpp figures``: draw the figures of finished runs again, from an experiment folder or from
record files (``dpp.game.redraw``)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from .common import CLIError, output_dir, print_json

__all__ = ["register"]


def register(sub) -> None:
    p = sub.add_parser(
        "figures",
        help="draw the figures of an experiment folder or of rdpp record files",
        description="Draw Figure 5 (P(G*|ζ) over the episodes, along the last episode's path, cost ratio, steps "
        "after the LDP) and the state-visit heatmaps of finished runs: every finished run of an experiment folder "
        "(python -m dpp experiment --out DIR), or the record files of python -m dpp rdpp (one curve per agent; "
        "several files of one agent are its runs). Bands are the 95 %% Student-t interval from 5 runs per "
        "method; with fewer, every run is drawn. Writes the PNGs and captions.json (what each figure shows, "
        "what its bands are, the data).",
        epilog="examples:\n  python -m dpp figures out/exp49                      # -> out/exp49/figures/\n"
        "  python -m dpp figures out/am.jsonl out/deam.jsonl --out out/figs\n"
        "  python -m dpp figures out/rdpp_compare/*-seed*.jsonl --smooth 20",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("sources", nargs="+", metavar="SOURCE",
                   help="an experiment folder (holding experiment.json), or one or more .jsonl record files")
    p.add_argument("--out", metavar="DIR",
                   help="where the PNGs go (created, its parent must exist; default SOURCE/figures for a folder, "
                        "the first file's folder/figures for record files)")
    p.add_argument("--smooth", type=int, default=10, metavar="N",
                   help="episodes of the moving average of P(G*|ζ) over the episodes (default 10)")
    p.add_argument("--window", type=int, default=None, metavar="W",
                   help="episodes of the heatmaps' first and last window (default 50, at most half a run)")
    p.add_argument("--json", action="store_true", help="print one JSON object: out, figures (captions), notes")
    p.set_defaults(func=_cmd_figures)


def _cmd_figures(args) -> int:
    from dpp.game.redraw import draw_experiment, draw_run_files

    if args.smooth < 1:
        raise CLIError(f"--smooth must be at least 1, got {args.smooth}")
    if args.window is not None and args.window < 1:
        raise CLIError(f"--window must be at least 1, got {args.window}")
    sources = [Path(s) for s in args.sources]
    folders = [s for s in sources if s.is_dir()]
    if folders:
        if len(sources) > 1:
            raise CLIError("give one experiment folder, or record files (.jsonl), not both or several folders")
        src = folders[0]
        if not (src / "experiment.json").is_file():
            raise CLIError(f"{src} holds no experiment.json: not an experiment folder (python -m dpp experiment "
                           f"--out {src} makes one); give record files (.jsonl) instead")
        out = output_dir(args.out or src / "figures", "--out")
        captions, notes = draw_experiment(src, out, args.smooth, args.window)
    else:
        missing = [str(s) for s in sources if not s.is_file()]
        if missing:
            raise CLIError(f"no such folder or record file: {', '.join(missing)}")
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
