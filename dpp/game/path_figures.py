"""The figures of the repeated game's paths (paper, Figures 6 and 7), drawn with matplotlib.

* :func:`plot_visit_heatmaps`: the cells each method visits in two episode windows, on the map
  (:func:`visit_shares`);
* :func:`plot_tsne`: a t-SNE (scikit-learn, :func:`tsne_embedding`) of the paths encoded by waypoints
  (:func:`dpp.metrics.path_waypoints`), methods side by side, coloured by episode.

They share the drawing helpers (figure saving, labels) of :mod:`dpp.game.figures`, which holds the
other figures (Figure 5, the pirates, the learning diagnostics).
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from dpp.grid import GridMap
from dpp.metrics import path_waypoints
from dpp.plotting import draw_map

from .figures import _label, _pyplot, _save

__all__ = ["visit_shares", "plot_visit_heatmaps", "tsne_embedding", "plot_tsne"]


# -- state-visit heatmaps ---------------------------------------------------------------------------
def visit_shares(trajectories: Sequence, shape: tuple[int, int]) -> np.ndarray:
    """Share of ``trajectories`` that visit each cell (a cell counts once per path), shape (height, width).

    A continuous :class:`~dpp.continuous.PointTrajectory` visits the cells its points lie in.

    Examples
    --------
    >>> from dpp.trajectory import Trajectory
    >>> a, b = Trajectory.from_cells([(0, 0), (1, 0), (0, 0)]), Trajectory.from_cells([(0, 0), (0, 1)])
    >>> visit_shares([a, b], (2, 2)).tolist()
    [[1.0, 0.5], [0.5, 0.0]]
    """
    w, h = shape
    counts = np.zeros((h, w), dtype=np.float64)
    for t in trajectories:
        # a walk: the cells its positions lie in (a point trajectory's steps are at most a cell long)
        c = t.visited_cells(w, h) if hasattr(t, "visited_cells") else np.asarray(t, dtype=np.int64)
        flat = np.unique(c[:, 1] * w + c[:, 0])
        counts.flat[flat] += 1.0
    return counts / max(len(trajectories), 1)


def plot_visit_heatmaps(grid: GridMap, goals, true_goal: int, start, paths: Mapping[str, Mapping[str, Sequence]],
                        path: str | Path, title: str = "", labels: Mapping[str, str] | None = None) -> Path:
    """State-visit heatmaps: one panel per method (columns) and episode window (rows), on one map.

    Parameters
    ----------
    grid, goals, true_goal, start
        The problem (obstacles drawn dark, goals and start marked).
    paths : {method: {window label: [trajectories]}}
        E.g. ``{"demp": {"episodes 1-50": [...], "episodes 351-400": [...]}}``; the colour of a cell is
        the share of the window's paths that visit it (0 to 1, one scale for all panels), and the
        window's last path is drawn dashed.
    path : path of the PNG
    """
    plt = _pyplot()
    import matplotlib

    methods = list(paths)
    windows = list(dict.fromkeys(w for m in methods for w in paths[m]))
    fig, axes = plt.subplots(len(windows), len(methods), figsize=(2.7 * len(methods) + 0.4, 3.2 * len(windows) + 1.5),
                             squeeze=False, layout="constrained")
    fig.get_layout_engine().set(h_pad=0.08, w_pad=0.04)  # room for each panel's two-line title
    cmap = matplotlib.colormaps["viridis"]
    image = None
    # continuous runs: their points are in map units, the panels in cell coordinates (centres on integers)
    shift = 0.5 if any(getattr(t, "MAP_UNITS", False) for m in methods for ts in paths[m].values() for t in ts) else 0.0
    goals = [(g[0] - shift, g[1] - shift) for g in goals]
    start = None if start is None else (start[0] - shift, start[1] - shift)
    for j, m in enumerate(methods):
        for i, w in enumerate(windows):
            ax = axes[i, j]
            trajs = list(paths[m].get(w, []))
            draw_map(ax, grid, goals, true_goal, start)
            if trajs:
                share = visit_shares(trajs, (grid.width, grid.height))
                image = ax.imshow(np.ma.masked_equal(share, 0.0), cmap=cmap, vmin=0.0, vmax=1.0,
                                  interpolation="nearest", origin="upper", zorder=2)
                # in the panel's cell coordinates (a cell's centre at its integer coordinates)
                last = trajs[-1].positions()
                ax.plot(last[:, 0], last[:, 1], lw=1.6, color="white", zorder=3, alpha=0.8)  # a halo under the dashes
                ax.plot(last[:, 0], last[:, 1], lw=1.0, color="crimson", zorder=3, dashes=(2, 1.5),
                        label="the window's last path (dashed)")
            ax.set_title(f"{_label(labels, m)}\n{w} ({len(trajs)} path{'s' if len(trajs) != 1 else ''})", fontsize=8)
            if j == 0:
                ax.set_ylabel(w, fontsize=8)
    handles, names = axes[0, 0].get_legend_handles_labels()
    keep = dict(zip(names, handles))
    fig.legend(list(keep.values()), list(keep), loc="outside lower center", ncols=4, fontsize=8, frameon=False)
    if image is not None:
        fig.colorbar(image, ax=axes, location="bottom", fraction=0.04, pad=0.01, aspect=50,
                     label="share of the window's paths that visit the cell (dark cells: obstacles)")
    if title:
        fig.suptitle(title, fontsize=10)
    return _save(fig, Path(path))


# -- t-SNE of path features -------------------------------------------------------------------------
def tsne_embedding(features: np.ndarray, seed: int = 0, perplexity: float | None = None) -> np.ndarray:
    """A seeded 2-D t-SNE (scikit-learn, PCA initialisation) of the rows of ``features``.

    ``perplexity`` defaults to ``min(30, (n − 1) / 3)`` (at least 1), which scikit-learn accepts for any
    ``n >= 2`` rows.  Rows that are all one point (every path the same) embed at the origin: scikit-learn's
    PCA initialisation divides by their zero spread (and its Barnes–Hut step then crashes the process).
    """
    from sklearn.manifold import TSNE

    x = np.asarray(features, dtype=np.float64)
    n = x.shape[0]
    if n < 2 or np.ptp(x, axis=0).max() == 0.0:
        return np.zeros((n, 2))
    perp = perplexity if perplexity is not None else max(1.0, min(30.0, (n - 1) / 3.0))
    perp = min(perp, n - 1 - 1e-6)
    return TSNE(n_components=2, perplexity=perp, init="pca", random_state=int(seed)).fit_transform(x)


def plot_tsne(paths: Mapping[str, Sequence], shape: tuple[int, int], path: str | Path, waypoints: int = 16,
              seed: int = 0, title: str = "", labels: Mapping[str, str] | None = None) -> Path:
    """t-SNE of path features, one panel per method side by side, points coloured by episode.

    Each path is encoded by ``waypoints`` 2-D waypoints spaced uniformly along its length in normalised
    map coordinates (:func:`dpp.metrics.path_waypoints`); the paths of all methods are embedded in one
    seeded t-SNE (so that distances compare across the panels), then drawn per method.

    Parameters
    ----------
    paths : {method: [trajectories in episode order]}
    shape : (width, height) of the map
    path : path of the PNG
    """
    plt = _pyplot()
    methods = [m for m in paths if len(paths[m])]
    feats, owner, episode = [], [], []
    for m in methods:
        for k, t in enumerate(paths[m]):
            feats.append(path_waypoints(t, waypoints, shape).ravel())
            owner.append(m)
            episode.append(k + 1)
    emb = tsne_embedding(np.array(feats), seed) if feats else np.zeros((0, 2))
    owner, episode = np.array(owner), np.array(episode)
    k_max = int(episode.max()) if episode.size else 1
    fig, axes = plt.subplots(1, max(len(methods), 1), figsize=(4.6 * max(len(methods), 1) + 0.6, 4.8),
                             squeeze=False, sharex=True, sharey=True, layout="constrained")
    sc = None
    for j, m in enumerate(methods):
        ax = axes[0, j]
        sel = owner == m
        sc = ax.scatter(emb[sel, 0], emb[sel, 1], c=episode[sel], cmap="viridis", vmin=1, vmax=max(k_max, 2), s=12,
                        edgecolors="none")
        ax.set_title(f"{_label(labels, m)}: {int(sel.sum())} paths", fontsize=10)
        ax.set_xlabel("t-SNE 1")
        if j == 0:
            ax.set_ylabel("t-SNE 2")
    if sc is not None:
        fig.colorbar(sc, ax=axes, location="right", label="episode")
    fig.suptitle((f"{title}\n" if title else "") + f"t-SNE of path features ({waypoints} waypoints uniformly along "
                 f"each path, normalised coordinates; one embedding, seed {seed})", fontsize=9)
    return _save(fig, Path(path))
