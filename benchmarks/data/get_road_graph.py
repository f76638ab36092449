"""Fetch the road graphs of ``bench_graph_fields.py`` into ``benchmarks/data/`` and check their SHA-256.

    python benchmarks/data/get_road_graph.py                   # usroads-48 (1.3 MB)
    python benchmarks/data/get_road_graph.py NY                # the DIMACS New York graph (5.7 MB)
    python benchmarks/data/get_road_graph.py usroads-48 --from /path/to/usroads-48.mat   # a copy you have

The files are not committed (``.gitignore``); ``README.md`` beside this script names their sources
and licences.  A file whose SHA-256 differs from the one recorded here is kept as ``NAME.mismatch``
and the script fails; ``--no-verify`` accepts it.
"""

from __future__ import annotations

import argparse
import hashlib
import shutil
import sys
import urllib.request
from pathlib import Path

HERE = Path(__file__).resolve().parent

#: name -> [(file, url, sha256, bytes)]
SOURCES = {
    "usroads-48": [
        ("usroads-48.mat", "https://sparse.tamu.edu/mat/Gleich/usroads-48.mat",
         "6232a173a099ea682bb17b4e4fc63dc7389e70f8475120017e2ae38b8af00a57", 1343347),
    ],
    "NY": [
        ("USA-road-d.NY.gr.gz", "https://www.diag.uniroma1.it/challenge9/data/USA-road-d/USA-road-d.NY.gr.gz",
         "7b2446c7ffe6179efbc42af6812448e8cb782f12968ca2bb1d50d979343056d4", 3667907),
        ("USA-road-d.NY.co.gz", "https://www.diag.uniroma1.it/challenge9/data/USA-road-d/USA-road-d.NY.co.gz",
         "02547a628742164e02bd73f59e33a65d23dfac8fc54c09275c8b9169c38eafdf", 2058598),
    ],
}


def digest(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("graph", nargs="?", default="usroads-48", choices=sorted(SOURCES))
    ap.add_argument("--from", dest="source", type=Path, action="append",
                    help="copy this local file instead of downloading (once per file of the graph, in order)")
    ap.add_argument("--no-verify", action="store_true", help="accept a file whose SHA-256 differs")
    args = ap.parse_args(argv)
    files = SOURCES[args.graph]
    if args.source and len(args.source) != len(files):
        ap.error(f"{args.graph} has {len(files)} file(s): give --from once for each of {[f for f, *_ in files]}")
    ok = True
    for k, (name, url, want, size) in enumerate(files):
        dest = HERE / name
        if dest.is_file() and digest(dest) == want:
            print(f"{name}: present, SHA-256 ok")
            continue
        tmp = dest.with_suffix(dest.suffix + ".part")
        if args.source:
            shutil.copyfile(args.source[k], tmp)
        else:
            print(f"{name}: downloading {url} ({size:,} bytes)")
            with urllib.request.urlopen(url, timeout=120) as r, open(tmp, "wb") as f:
                shutil.copyfileobj(r, f)
        got = digest(tmp)
        if got != want and not args.no_verify:
            bad = dest.with_suffix(dest.suffix + ".mismatch")
            tmp.replace(bad)
            print(f"{name}: SHA-256 {got} differs from the recorded {want}; kept as {bad.name} "
                  f"(rename it and pass --no-verify to use it anyway)", file=sys.stderr)
            ok = False
            continue
        tmp.replace(dest)
        print(f"{name}: {dest.stat().st_size:,} bytes, SHA-256 {got}{'' if got == want else ' (NOT the recorded one)'}")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
