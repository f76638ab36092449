"""Package data: real road networks (OpenStreetMap, © OpenStreetMap contributors, ODbL 1.0; see ``README.md``).

``NAME.npz`` is network ``NAME`` of :mod:`dpp.roads`; :mod:`dpp.data.roads.build` regenerates them from the
``.osm.bz2`` extracts beside them (``python -m dpp.data.roads.build``).
"""
