"""Regenerate the shipped road networks ``dpp/data/roads/NAME.npz`` from the OSM extracts beside them.

Run ``python -m dpp.data.roads.build`` (writes the ``.npz`` files; ``--out DIR`` elsewhere, ``--check`` only
compares), or ``--layouts`` to print the problem layouts of :func:`dpp.roads.road_problem_layout` as the
lines of :data:`dpp.roads.ROAD_PROBLEMS`.  The conversion is :func:`dpp.roads.read_osm` (its rules are in
the docstring of :mod:`dpp.roads`); it needs the standard library, numpy and scipy only.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from dpp.roads import (ROAD_NETWORKS, RoadNetwork, load_network, read_osm, road_problem_layout, roads_dir,
                       save_network)

__all__ = ["SOURCES", "build_network", "same_network", "main"]

#: Where each extract comes from (the osmnx repository's test data) and when it was taken from there.
SOURCES = {
    "West-Oakland.osm.bz2": {
        "source": "github.com/gboeing/osmnx tests/input_data/West-Oakland.osm.bz2 (branch main, "
                  "commit 74e68ce2200b23c04f6ec2a864a6c24859bbf08d; file added 2017-10-13)",
    },
    "aguascalientes.osm.bz2": {
        "source": "github.com/gboeing/osmnx tests/input_data/aguascalientes.osm.bz2 (branch pbf, "
                  "commit d64274ff5e22c10d7bf5df08cbdfd29705b6da46; file added 2026-05-16)",
    },
}

_LICENSE = {"license": "ODbL-1.0 (Open Database License 1.0, https://opendatacommons.org/licenses/odbl/1-0/)",
            "attribution": "© OpenStreetMap contributors (https://www.openstreetmap.org/copyright)"}


def build_network(name: str, folder: Path | None = None) -> RoadNetwork:
    """Network ``name`` of :data:`dpp.roads.ROAD_NETWORKS`, read from its extract in ``folder`` (default the
    package's ``dpp/data/roads``)."""
    spec = ROAD_NETWORKS[name]
    path = (folder or roads_dir()) / spec.source_file
    meta = {"title": spec.title, **SOURCES[spec.source_file], **_LICENSE}
    return read_osm(path, name, meta)


def same_network(a: RoadNetwork, b: RoadNetwork) -> bool:
    """Whether two networks have equal arrays (CSR, weights, OSM ids, lat/lon, coordinates) and metadata."""
    ga, gb = a.graph, b.graph
    pairs = [(ga.indptr, gb.indptr), (ga.heads, gb.heads), (ga.weights, gb.weights), (ga.coords, gb.coords),
             (a.osm_ids, b.osm_ids), (a.latlon, b.latlon)]
    return all(x.shape == y.shape and np.array_equal(x, y) for x, y in pairs) and a.meta == b.meta


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m dpp.data.roads.build", description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=None, help="folder of the .npz files (default dpp/data/roads)")
    parser.add_argument("--check", action="store_true", help="compare with the files there; exit 1 on a difference")
    parser.add_argument("--layouts", action="store_true", help="print the problem layouts (ROAD_PROBLEMS lines)")
    args = parser.parse_args(argv)
    out = args.out or roads_dir()
    bad = 0
    for name, spec in ROAD_NETWORKS.items():
        net = build_network(name)
        g = net.graph
        target = out / f"{name}.npz"
        if args.check:
            same = target.exists() and same_network(net, load_network(target, name))
            bad += not same
            print(f"{name}: {'same' if same else 'DIFFERENT'} ({target})")
        elif not args.layouts:
            out.mkdir(parents=True, exist_ok=True)
            save_network(net, target)
            print(f"{name}: {g.n_nodes} nodes, {g.n_edges} edges, {target.stat().st_size} bytes -> {target}")
        if args.layouts:
            from scipy.sparse import csr_matrix
            from scipy.sparse.csgraph import dijkstra

            m = csr_matrix((g.weights, g.heads, g.indptr), shape=(g.n_nodes,) * 2)
            for k in range(1, spec.n_problems + 1):
                s, goals, tg = road_problem_layout(g, k, spec.n_problems, spec.n_goals)
                cost = float(dijkstra(m, indices=s)[goals[tg]])
                print(f"    _spec({name!r}, {k}, {s}, {goals}, {tg}, {cost:.3f}),")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
