"""One colour per method, shared by every figure of the project.

Before this module each figure coloured its methods by their order in that figure (matplotlib's colour
cycle), so the same method had different colours in Figure 5 and in the learning-diagnostics figure of the
same runs.  Every figure function of :mod:`dpp.game.figures` (and the M ablation's figure) now takes its
colours from :func:`method_colours`: a method named here always gets its colour of :data:`METHOD_COLOURS`;
a method not named here gets the first cycle colour that no named method of the same figure uses, in the
order given.

The colours of the evaluation's methods are those of the committed Figure 5 of the learning evaluation
(``results/learning/figures-drl-49``, ``figures-drl-100``: frozen blue, naive (adaptive) orange, DeMP
(adaptive) green, its β = 0 control red), so those figures, whose run records are not committed, already
agree with every figure drawn from now on.
"""

from __future__ import annotations

from typing import Iterable, Mapping

__all__ = ["CYCLE", "METHOD_COLOURS", "LABEL_COLOURS", "method_colour", "method_colours"]

#: Matplotlib's default colour cycle ("tab10"), in its order: the colours the figures used before.
CYCLE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22",
         "#17becf")

#: Method (as the runner spells it) -> colour.  The first four are Figure 5's of the learning evaluation.
METHOD_COLOURS = {
    "frozen": CYCLE[0],
    "naive:profile=adaptive": CYCLE[1],
    "demp:profile=adaptive:meta_query=next": CYCLE[2],
    "demp:profile=adaptive:meta_query=next:beta=0": CYCLE[3],
    "am": CYCLE[4],
    "deam": CYCLE[5],
    "naive": CYCLE[6],
    "honest": CYCLE[7],
    "demp": CYCLE[8],
    "demp:profile=adaptive": CYCLE[9],
}

#: The display labels of :data:`dpp.studies.learning_claims.LABELS` (and the figures' legends) -> colour, so
#: that a figure keyed by labels colours alike.
LABEL_COLOURS = {
    "frozen (AM clone)": CYCLE[0], "naive (adaptive)": CYCLE[1], "DeMP (adaptive)": CYCLE[2],
    "DeMP β=0 (adaptive)": CYCLE[3], "DeMP, β = 0 (adaptive)": CYCLE[3], "AM": CYCLE[4], "DEAM": CYCLE[5],
    "naive (paper)": CYCLE[6], "DeMP (paper)": CYCLE[8], "DeMP (adaptive, query = block)": CYCLE[9],
}


def method_colour(name: str) -> str | None:
    """The fixed colour of a method spec or label, or None for a method this palette does not name."""
    return METHOD_COLOURS.get(name) or LABEL_COLOURS.get(name)


def method_colours(names: Iterable[str], overrides: Mapping[str, object] | None = None) -> dict:
    """``{name: colour}`` for the methods of one figure.

    Parameters
    ----------
    names : iterable of str
        Method specs (``naive:profile=adaptive``) or display labels, in the figure's order.
    overrides : mapping, optional
        Colours given by the caller, which win.

    Returns
    -------
    dict
        A named method's fixed colour; every other method the next colour of :data:`CYCLE` that no named
        method of this figure uses (cycling again when all ten are taken).

    Examples
    --------
    >>> c = method_colours(["naive:profile=adaptive", "frozen", "my-agent"])
    >>> c["frozen"] == CYCLE[0], c["naive:profile=adaptive"] == CYCLE[1], c["my-agent"] == CYCLE[2]
    (True, True, True)
    """
    names = list(names)
    out = {m: method_colour(m) for m in names}
    free = [c for c in CYCLE if c not in out.values()] or list(CYCLE)
    k = 0
    for m in names:
        if out[m] is None:
            out[m] = free[k % len(free)]
            k += 1
    out.update(overrides or {})
    return out
