"""The figures of the repeated game (paper, Figures 2, 5, 6 and 7), drawn with matplotlib.

Every function takes plain results (episode records of :func:`dpp.game.protocol.run_rdpp`, or the
compact :class:`RunSeries` made from them) and writes one PNG; every axis is labelled and every band or
error bar says in its legend or title what it is.

* :func:`plot_figure5`: the four panels of Figure 5 (P(G* | ζ) over episodes; P(G* | ζ) along the last
  episode's path; cost ratio; steps after the LDP).  With at least :data:`BAND_MIN_RUNS` runs per
  method, bands and error bars are the mean ± 95 % Student-t confidence interval over the N runs
  (:func:`ci_half_width`); with fewer, every run is drawn (a thin line beside the bold mean, a dot on
  the bar), since the t factor of 2–4 runs (12.7 at N = 2, 4.3 at 3, 3.2 at 4) makes bands that cover
  most of the axis and bury each other (:func:`spread_words` says which, for captions);
* :func:`plot_p_true_over_episodes`: panel (a) alone, e.g. for the ablation of DeMP's M;
* :func:`plot_pirate_capture`: capture probability after N interactions with 95 % Wilson intervals
  (and the omniscient and blind reference pirates beside it);
* :func:`plot_pirate_calibration`: per pirate rule, the capture of a pirate told the true goal after
  a share φ of the walk (the calibration of ``results/pirates/``);
* :func:`plot_learning_diagnostics`: how far each learned agent's policy moved, per episode.

The figures of the paths themselves (Figures 6 and 7: visit heatmaps on the map, a t-SNE of the paths)
are in :mod:`dpp.game.path_figures`, which draws with this module's helpers.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Mapping, Sequence

import numpy as np

from dpp.plotting import P_TRUE_LABEL

__all__ = [
    "CI_LABEL",
    "BAND_MIN_RUNS",
    "spread_words",
    "RunSeries",
    "ci_half_width",
    "band",
    "ci_title",
    "COINCIDE_ATOL",
    "coincident_curves",
    "coincidence_note",
    "moving_average",
    "plot_band",
    "plot_figure5",
    "plot_learning_diagnostics",
    "DIAGNOSTIC_PANELS",
    "plot_p_true_over_episodes",
    "plot_pirate_capture",
    "plot_pirate_calibration",
    "FIGURE5_FILES",
]

#: What the bands and error bars are (the legend titles say it on every figure).
CI_LABEL = "mean ± 95 % CI over {n} {units} (Student t)"
#: Runs per method from which a band (error bar) of the 95 % Student-t interval is drawn; below it
#: every run is drawn instead (thin lines, dots).  At N = 5 the t factor is 2.8; at N = 2 it is 12.7.
BAND_MIN_RUNS = 5
#: The file names of :func:`plot_figure5` (after an optional prefix).
FIGURE5_FILES = ("fig5a_p_true_over_episodes.png", "fig5b_last_episode.png", "fig5c_cost_ratio.png",
                 "fig5d_steps_after_ldp.png")


@dataclass(frozen=True)
class RunSeries:
    """What the Figure 5 panels need of one run, compactly (a 400-episode run is ~2 MB of records).

    Attributes
    ----------
    p_true : ndarray (K,)
        ``P(G* | ζ)`` of every episode.
    last_along : ndarray (T + 1,)
        ``P(G*)`` after every prefix of the last episode's path (before the observer's last update).
    cost_ratio, steps_after_ldp : ndarray (K,)
    """

    p_true: np.ndarray
    last_along: np.ndarray
    cost_ratio: np.ndarray
    steps_after_ldp: np.ndarray

    @classmethod
    def from_records(cls, records: Sequence) -> "RunSeries":
        """From a run's :class:`~dpp.game.protocol.EpisodeRecord` list (at least one)."""
        if not records:
            raise ValueError("a run needs at least one episode record")
        return cls(np.array([r.p_true for r in records], dtype=np.float64),
                   np.asarray(records[-1].p_true_along, dtype=np.float64),
                   np.array([r.cost_ratio for r in records], dtype=np.float64),
                   np.array([r.steps_after_ldp for r in records], dtype=np.float64))


def _series(run) -> RunSeries:
    return run if isinstance(run, RunSeries) else RunSeries.from_records(run)


def ci_half_width(values: np.ndarray) -> np.ndarray:
    """Half-width of the 95 % Student-t confidence interval of the mean over the first axis
    (``t(0.975, n − 1) · sd / √n``; 0 for one value)."""
    values = np.asarray(values, dtype=np.float64)
    n = values.shape[0]
    if n < 2:
        return np.zeros(values.shape[1:])
    from scipy.stats import t

    return t.ppf(0.975, n - 1) * values.std(axis=0, ddof=1) / np.sqrt(n)


def band(curves: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean and its 95 % confidence band over the first axis (runs); no band for one curve."""
    curves = np.asarray(curves, dtype=np.float64)
    m = curves.mean(axis=0)
    half = ci_half_width(curves)
    return m, m - half, m + half


def ci_title(n: int, unit: str = "seed") -> str:
    """The legend title that says what the bands are (``unit``: what one of the N curves is)."""
    if n >= BAND_MIN_RUNS:
        return CI_LABEL.format(n=n, units=unit + "s")
    if n > 1:
        return f"bold: mean over {n} {unit}s; thin: each {unit}\n(too few {unit}s for a useful interval)"
    return f"one {unit}: no confidence interval"


#: Curves closer than this everywhere (on the 0-1 axis of P(G*), a tenth of a pixel) are drawn on top of
#: each other: the figure says so, or one of them would look missing.
COINCIDE_ATOL = 1e-3


def coincident_curves(curves: Mapping[str, np.ndarray], atol: float = COINCIDE_ATOL) -> list[list[str]]:
    """The groups (two or more, in the order given) of the labels whose curves agree within ``atol`` at
    every point (curves of different lengths never coincide).

    Examples
    --------
    >>> coincident_curves({"frozen": np.array([0.5, 0.4]), "naive": np.array([0.5, 0.4]), "am": np.array([0.9, 0.8])})
    [['frozen', 'naive']]
    """
    groups: list[list[str]] = []
    for name, y in curves.items():
        y = np.asarray(y, dtype=np.float64)
        for g in groups:
            ref = np.asarray(curves[g[0]], dtype=np.float64)
            if ref.shape == y.shape and np.allclose(ref, y, rtol=0.0, atol=atol, equal_nan=True):
                g.append(name)
                break
        else:
            groups.append([name])
    return [g for g in groups if len(g) > 1]


def coincidence_note(curves: Mapping[str, np.ndarray], atol: float = COINCIDE_ATOL) -> str:
    """A line for a legend that names the coinciding curves of :func:`coincident_curves` ('' if none)."""
    groups = coincident_curves(curves, atol)
    if not groups:
        return ""
    return f"coincide (within {atol:g}), drawn on top of each other:\n" + "\n".join(" = ".join(g) for g in groups)


def _legend_title(title: str, curves: Mapping[str, np.ndarray]) -> str:
    note = coincidence_note(curves)
    return f"{title}\n{note}" if note else title


def spread_words(n: int, unit: str = "run", kind: str = "bands", detail: str = "") -> str:
    """A caption's words on the bands (``kind="bands"``) or error bars of a figure of ``n`` runs per method."""
    detail = f" ({detail})" if detail else ""
    if n >= BAND_MIN_RUNS:
        return f"{kind}: mean ± 95 % Student-t confidence interval of the mean over N = {n} {unit}s{detail}"
    if n > 1:
        each = "every run a thin line beside the bold mean" if kind == "bands" else "every run a dot on its bar"
        return (f"{kind}: none; N = {n} {unit}s{detail} are too few for a readable interval (t factor "
                f"{_t975(n):.1f}), so {each}")
    return f"{kind}: none (one {unit})"


def _t975(n: int) -> float:
    from scipy.stats import t

    return float(t.ppf(0.975, n - 1))


def moving_average(x: np.ndarray, w: int) -> np.ndarray:
    """Trailing moving average over the last axis (the first ``w − 1`` points average what there is)."""
    x = np.asarray(x, dtype=np.float64)
    if w <= 1 or x.shape[-1] < w:
        return x
    c = np.cumsum(np.insert(x, 0, 0.0, axis=-1), axis=-1)
    out = (c[..., w:] - c[..., :-w]) / w
    head = np.stack([x[..., : i + 1].mean(axis=-1) for i in range(w - 1)], axis=-1)
    return np.concatenate([head, out], axis=-1)


def plot_band(ax, x: np.ndarray, curves: np.ndarray, label: str, colour) -> None:
    """The mean of ``curves`` (runs × points): with at least :data:`BAND_MIN_RUNS` runs, with its 95 %
    confidence band (edged, so that overlapping bands of several methods stay apart); with fewer, with
    every run as a thin line (:func:`ci_title` says which)."""
    curves = np.asarray(curves, dtype=np.float64)
    n = curves.shape[0]
    mean, lo, hi = band(curves)
    ax.plot(x, mean, label=label, color=colour, lw=1.8 if 1 < n < BAND_MIN_RUNS else 1.5, zorder=3)
    if n >= BAND_MIN_RUNS:
        ax.fill_between(x, lo, hi, color=colour, alpha=0.15, lw=0)
        for edge in (lo, hi):
            ax.plot(x, edge, color=colour, lw=0.6, alpha=0.7)
    elif n > 1:
        for c in curves:
            ax.plot(x, c, color=colour, lw=0.7, alpha=0.45, zorder=2)


#: A legend right of the axes, off the curves (constrained layout makes room for it).
_OUTSIDE = {"loc": "upper left", "bbox_to_anchor": (1.02, 1.0), "borderaxespad": 0.0, "fontsize": 8, "title_fontsize": 8}


def _save(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt

    fig.savefig(path, dpi=120)  # the figures use constrained layout: nothing is clipped
    plt.close(fig)
    return Path(path)


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def _colours(names: Iterable[str], colours: Mapping[str, object] | None = None) -> dict:
    """Every method's colour from the one palette of the project (:func:`dpp.game.palette.method_colours`):
    a method has one colour in every figure, whatever the figure's order of methods."""
    from .palette import method_colours

    return method_colours(names, colours)


def _label(labels: Mapping[str, str] | None, m: str) -> str:
    return (labels or {}).get(m, m)


def _n_runs(results: Mapping) -> int:
    return max((len(by_run) for by_run in results.values()), default=0)


def plot_p_true_over_episodes(results: Mapping[str, Mapping], path: str | Path, title: str = "", smooth: int = 10,
                              unit: str = "seed", labels: Mapping[str, str] | None = None,
                              colours: Mapping[str, object] | None = None, note: str = "") -> Path:
    """Figure 5(a): ``P(G* | ζ)`` per episode (trailing moving average), mean ± 95 % CI over the runs.

    Parameters
    ----------
    results : {method: {run key: records or RunSeries}}
    path : path of the PNG
    smooth : int
        Episodes of the moving average (each run is smoothed before the mean and the interval).
    unit : str
        What one run is, for the legend title (``seed``, ``run``).
    labels, colours : dict, optional
        Legend label and colour per method.
    note : str
        A last line for the title (e.g. the observer).
    """
    plt = _pyplot()
    colours = _colours(results, colours)
    fig, ax = plt.subplots(figsize=(8.2, 4.6), layout="constrained")
    shortest = None
    drawn: dict[str, np.ndarray] = {}
    for m, by_run in results.items():
        runs = [_series(r) for r in by_run.values()]
        if not runs:
            continue
        k = min(r.p_true.size for r in runs)
        shortest = k if shortest is None else min(shortest, k)
        p = moving_average(np.array([r.p_true[:k] for r in runs]), smooth)
        plot_band(ax, np.arange(1, k + 1), p, _label(labels, m), colours[m])
        drawn[_label(labels, m)] = p.mean(axis=0)  # the bold line of the method
    smoothed = smooth > 1 and shortest is not None and shortest >= smooth  # moving_average leaves shorter runs as they are
    how = f"moving average over {smooth} episodes" if smoothed else "per episode"
    lines = [f"{title} deceptiveness across episodes".strip(), f"({how}; lower deceives more)"] + ([note] if note else [])
    ax.set(xlabel="episode", ylabel=f"{P_TRUE_LABEL}  (ζ: the observed prefix)", ylim=(0, 1.02))
    ax.set_title("\n".join(lines), fontsize=10)
    ax.legend(title=_legend_title(ci_title(_n_runs(results), unit), drawn), **_OUTSIDE)
    return _save(fig, Path(path))


def plot_figure5(results: Mapping[str, Mapping], out_dir: str | Path, title: str = "", smooth: int = 10,
                 unit: str = "seed", prefix: str = "", labels: Mapping[str, str] | None = None,
                 note: str = "") -> list[Path]:
    """Write the four Figure 5 panels as PNGs in ``out_dir`` (:data:`FIGURE5_FILES`, after ``prefix``).

    Parameters
    ----------
    results : {method: {run key: records or RunSeries}}
        A run's key is anything (a seed, a (problem, seed) pair); each run is one curve of the mean.
    out_dir : path
        An existing folder.
    title : str
        Leads every panel's title (e.g. the problem or suite).
    smooth : int
        Moving average of panel (a), in episodes.
    unit : str
        What one run is, in the legend titles (``"seed"``, ``"run"``).
    prefix : str
        Prepended to the file names (one set of panels per suite in one folder).
    labels : dict, optional
        Legend label per method.
    note : str
        A last title line for panel (a) (e.g. the observer).

    Returns
    -------
    list of Path
        The four PNGs: (a) ``P(G* | ζ)`` over episodes; (b) ``P(G* | ζ)`` along the last episode's path
        (observer before its last update) against the fraction of the path that ζ covers; (c) path cost
        / optimal cost; (d) steps after the last deceptive point.  Bands (a, b) and error bars (c, d):
        the mean over the runs ± the 95 % Student-t interval of that mean (:func:`ci_half_width`).
    """
    plt = _pyplot()
    out = Path(out_dir)
    series = {m: {k: _series(r) for k, r in by_run.items()} for m, by_run in results.items()}
    series = {m: by_run for m, by_run in series.items() if by_run}
    colours = _colours(series)
    n_runs = _n_runs(series)
    paths = [plot_p_true_over_episodes(series, out / f"{prefix}{FIGURE5_FILES[0]}", title, smooth, unit, labels, colours,
                                       note)]

    fig, ax = plt.subplots(figsize=(8.2, 4.6), layout="constrained")
    grid = np.linspace(0, 1, 101)
    drawn = {}
    for m, by_run in series.items():
        curves = np.array([np.interp(grid, np.linspace(0, 1, r.last_along.size), r.last_along) for r in by_run.values()])
        plot_band(ax, grid, curves, _label(labels, m), colours[m])
        drawn[_label(labels, m)] = curves.mean(axis=0)
    ax.set(xlabel="fraction of the last episode's path observed by ζ", ylabel=P_TRUE_LABEL, ylim=(0, 1.02))
    ax.set_title(f"{title} deceptiveness along the last episode's path".strip(), fontsize=10)
    ax.legend(title=_legend_title(ci_title(n_runs, unit), drawn), **_OUTSIDE)
    paths.append(_save(fig, out / f"{prefix}{FIGURE5_FILES[1]}"))

    for key, label, short, name in (
        ("cost_ratio", "path cost / optimal cost", "cost ratio", FIGURE5_FILES[2]),
        ("steps_after_ldp", "steps after the LDP\n(last deceptive point: the last step at which\n"
         "some fake goal is at least as probable as G*)", "steps after LDP", FIGURE5_FILES[3]),
    ):
        fig, ax = plt.subplots(figsize=(5.6, 4.6), layout="constrained")
        names = list(series)
        per_run = [np.array([getattr(r, key).mean() for r in series[m].values()]) for m in names]
        means = [v.mean() for v in per_run]
        errs = [float(ci_half_width(v)) for v in per_run]
        bars = n_runs >= BAND_MIN_RUNS
        ticks = [_label(labels, m) for m in names]
        ax.bar(ticks, means, yerr=errs if bars else None, color=[colours[m] for m in names], capsize=4)
        if 1 < n_runs < BAND_MIN_RUNS:  # every run, spread a little across the bar
            for i, v in enumerate(per_run):
                ax.scatter(i + np.linspace(-0.18, 0.18, v.size), v, s=14, color="k", zorder=3,
                           label="one run" if i == 0 else "_nolegend_")
        ax.set_ylabel(label)
        ax.set_xlabel("method")
        if len(names) > 4 or sum(len(t) for t in ticks) > 40:  # long labels would overlap side by side
            ax.tick_params(axis="x", labelrotation=30)
            plt.setp(ax.get_xticklabels(), ha="right", rotation_mode="anchor")
        note_ = (f"error bars: {ci_title(n_runs, unit)}" if bars else
                 f"bar: mean over {n_runs} {unit}s; dots: each {unit}" if n_runs > 1 else ci_title(n_runs, unit))
        ax.set_title(f"{title} {short}, mean per episode\n{note_}".strip(), fontsize=10)
        if key == "cost_ratio":
            ax.axhline(1.0, color="k", lw=0.8, ls=":", label="optimal (1)")
            ax.legend(fontsize=8, loc="lower right")
        paths.append(_save(fig, out / f"{prefix}{name}"))
    return paths


# -- pirates ----------------------------------------------------------------------------------------
def plot_pirate_capture(studies: Mapping[str, Mapping[int, tuple[float, float, float]]], path: str | Path,
                        trials: int, title: str = "", labels: Mapping[str, str] | None = None,
                        note: str = "", references: Mapping[str, Mapping[int, Mapping[str, float]]] | None = None,
                        interval: str | None = None) -> Path:
    """Capture probability after each number of interactions, per method, with its 95 % interval (by default
    the Wilson interval over the pooled trials; :func:`dpp.game.pirate_calibration.capture_for_figure`
    gives the Student-t interval over the seeds and its words).

    Parameters
    ----------
    studies : {method: {interactions: (probability, ci_lo, ci_hi)}}
    path : path of the PNG
    trials : int
        Trials behind each probability (in the legend title).
    note : str
        A last title line (e.g. the pirate rule and the observer).
    references : {method: {interactions: {"omniscient": p, "blind": p}}}, optional
        The reference pirates on the same trials, drawn beside each method's point (open triangles:
        ▲ omniscient, ▼ blind).
    interval : str, optional
        The legend title saying what the error bars are (default: the 95 % Wilson interval over ``trials``
        trials).
    """
    plt = _pyplot()
    colours = _colours(studies)
    points = sorted({int(n) for s in studies.values() for n in s})
    x = np.arange(len(points), dtype=float)
    width = 0.8 / max(len(studies), 1)
    fig, ax = plt.subplots(figsize=(8.6, 4.8), layout="constrained")
    for i, (m, s) in enumerate(studies.items()):
        ns = [n for n in points if n in s]
        xi = np.array([x[points.index(n)] for n in ns]) + (i - (len(studies) - 1) / 2) * width
        p = np.array([s[n][0] for n in ns])
        lo = np.array([s[n][1] for n in ns])
        hi = np.array([s[n][2] for n in ns])
        # clipped: a Wilson bound can miss p = 0 or 1 by a rounding error
        ax.errorbar(xi, p, yerr=[np.clip(p - lo, 0, None), np.clip(hi - p, 0, None)], fmt="o-", capsize=3, color=colours[m], label=_label(labels, m), lw=1)
        ref = (references or {}).get(m)
        if ref:
            for name, marker in (("omniscient", "^"), ("blind", "v")):
                ax.plot(xi, [ref[n][name] for n in ns], marker, mfc="none", color=colours[m], ms=6, ls="none")
    if references:
        ax.plot([], [], "^", mfc="none", color="0.3", ls="none", label="omniscient pirate")
        ax.plot([], [], "v", mfc="none", color="0.3", ls="none", label="blind pirate")
    ax.set_xticks(x, [str(n) for n in points])
    ax.set(xlabel="interactions (RDPP episodes) before the trials; agent and observer then frozen",
           ylabel="capture probability", ylim=(-0.02, 1.02))
    ax.set_title("\n".join(filter(None, [f"{title} pirate capture probability".strip(), note])), fontsize=10)
    ax.set_xlim(-0.5, len(points) - 0.5)
    ax.legend(title=interval or f"error bars: 95 % Wilson\ninterval over {trials} trials", **_OUTSIDE)
    ax.grid(alpha=0.3, axis="y")
    return _save(fig, Path(path))


def plot_pirate_calibration(rows: Sequence[Mapping], path: str | Path, title: str = "",
                            labels: Mapping[str, str] | None = None) -> Path:
    """One panel per pirate rule: the capture of the pirate told G* after a fraction φ of the walk.

    Parameters
    ----------
    rows : sequence of dict
        :func:`dpp.game.pirate_calibration.calibration_rows` (``rule``, ``method``, ``told`` {φ: p},
        ``observer`` (p, lo, hi), ``phi_half``).
    path : path of the PNG
    title : str

    Each method is a line over φ (φ = 0: the omniscient pirate, φ = 1: the blind one), with its φ½ as
    a dotted vertical line; its observer-guided capture is a dot in the right margin.
    """
    plt = _pyplot()
    rules = list(dict.fromkeys(r["rule"] for r in rows))
    methods = list(dict.fromkeys(r["method"] for r in rows))
    colours = _colours(methods)
    cols = min(3, len(rules))
    nrows = int(np.ceil(len(rules) / cols))
    fig, axes = plt.subplots(nrows, cols, figsize=(3.6 * cols + 1.8, 2.9 * nrows), sharex=True, sharey=True,
                             layout="constrained", squeeze=False)
    for ax, rule in zip(axes.ravel(), rules):
        for r in (r for r in rows if r["rule"] == rule):
            phis = sorted(r["told"])
            c = colours[r["method"]]
            ax.plot(phis, [r["told"][p] for p in phis], "-", color=c, lw=1.2, label=_label(labels, r["method"]))
            ax.plot([1.04], [r["observer"][0]], "o", color=c, ms=4, clip_on=False)
            if r.get("phi_half") is not None:
                ax.axvline(r["phi_half"], color=c, lw=0.6, ls=":")
        ax.set_title(rule, fontsize=9)
        ax.grid(alpha=0.3)
        ax.set_ylim(-0.02, 1.02)
        ax.set_xlim(0, 1.06)
    for ax in axes.ravel()[len(rules):]:
        ax.set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel("φ: share of the walk before the pirate is told G*")
    for ax in axes[:, 0]:
        ax.set_ylabel("capture probability")
    handles, names = axes.ravel()[0].get_legend_handles_labels()
    fig.legend(handles, names, title="dotted: φ½; dot at right:\nobserver-guided capture",
               loc="outside right upper", fontsize=8, title_fontsize=8)
    fig.suptitle(title or "pirate rules: capture of a pirate told the true goal after a share φ of the walk",
                 fontsize=10)
    return _save(fig, Path(path))


#: The panels of :func:`plot_learning_diagnostics`: record ``info`` key (or ``p_true``) -> axis label.
DIAGNOSTIC_PANELS = {"p_true": "P(G*|ζ)", "tv_init": "TV from the initial policy", "kl_init": "KL from the initial policy (nats)",
                     "tv_prev": "TV from the previous episode's policy", "critic_ev": "critics' explained variance",
                     "temperature": "SAC temperature α_H"}


def plot_learning_diagnostics(runs: Mapping[str, Sequence[Sequence]], path: str | Path, title: str = "",
                              smooth: int = 10, labels: Mapping[str, str] | None = None) -> Path:
    """How far each learned agent's policy moved, per episode: one panel per :data:`DIAGNOSTIC_PANELS`.

    Parameters
    ----------
    runs : mapping method -> list of runs
        Each run is its list of :class:`~dpp.game.protocol.EpisodeRecord` (the learned agents record
        their diagnostics in ``info``; see ``learners.agents``).  Methods whose records lack a key are
        left out of that panel.
    path : path
        The PNG to write.
    smooth : int
        Trailing moving-average window (episodes) of every curve.

    Returns
    -------
    Path
    """
    plt = _pyplot()
    colours = _colours(runs)
    fig, axes = plt.subplots(2, 3, figsize=(13, 6.5), layout="constrained")
    n_runs = max((len(v) for v in runs.values()), default=0)
    for ax, (key, ylabel) in zip(axes.ravel(), DIAGNOSTIC_PANELS.items()):
        for m, rs in runs.items():
            curves = []
            for rec in rs:
                if key == "p_true":
                    x = [r.p_true for r in rec]
                else:
                    x = [r.info.get(key) for r in rec]
                    if any(v is None for v in x):
                        curves = []
                        break
                curves.append(moving_average(np.asarray(x, dtype=np.float64), smooth))
            if curves:
                n = min(c.size for c in curves)  # runs of unequal length: their common episodes
                c = np.vstack([c[:n] for c in curves])
                x = np.arange(1, c.shape[1] + 1)
                # every run as a thin line and their mean thick: readable at few seeds, where a t band
                # (t = 12.7 at two runs) would cover the whole axis
                for run in c:
                    ax.plot(x, run, color=colours[m], lw=0.5, alpha=0.3)
                ax.plot(x, np.nanmean(c, axis=0), color=colours[m], lw=1.8, label=_label(labels, m))
        if key in ("p_true", "tv_init", "tv_prev"):
            ax.set_ylim(-0.02, 1.02)
        ax.set_xlabel("episode")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
    handles, names = [], []
    for ax in axes.ravel():
        for h, n in zip(*ax.get_legend_handles_labels()):
            if n not in names:
                handles.append(h)
                names.append(n)
    if handles:
        fig.legend(handles, names, loc="outside lower center", ncols=min(4, len(names)), fontsize=8,
                   title=f"thick: mean over {n_runs} runs; thin: each run", title_fontsize=8)
    fig.suptitle(title or f"learning diagnostics (moving average over {smooth} episodes)")
    return _save(fig, Path(path))
