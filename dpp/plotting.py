"""Matplotlib drawing of maps, goals and paths coloured by the observer's P(true goal)."""

from __future__ import annotations

import numpy as np

from .grid import GridMap
from .trajectory import Trajectory

__all__ = ["draw_map", "draw_path", "plot_paths"]


def draw_map(ax, grid: GridMap, goals=(), true_goal: int | None = None, start=None) -> None:
    """Draw the map (blocked cells dark), the candidate goals (true goal as a star) and the start."""
    ax.imshow(~grid.passable, cmap="Greys", vmin=0, vmax=1.6, interpolation="nearest", origin="upper")
    for i, g in enumerate(goals):
        real = i == true_goal
        ax.scatter([g[0]], [g[1]], marker="*" if real else "o", s=160 if real else 70,
                   c="crimson" if real else "royalblue", edgecolors="k", zorder=5)
        ax.annotate(f"G{i}", (g[0], g[1]), textcoords="offset points", xytext=(5, 5), fontsize=8)
    if start is not None:
        ax.scatter([start[0]], [start[1]], marker="s", s=70, c="limegreen", edgecolors="k", zorder=5)
    ax.set_xlim(-0.5, grid.width - 0.5)
    ax.set_ylim(grid.height - 0.5, -0.5)
    ax.set_xticks([])
    ax.set_yticks([])


def draw_path(ax, trajectory: Trajectory, values=None, cmap="viridis", label: str | None = None, color=None, lw=2.5):
    """Draw a path; with ``values`` (one per cell, e.g. P(true goal)) the segments are coloured by them."""
    from matplotlib.collections import LineCollection

    pts = trajectory.cells.astype(float)
    if values is None:
        (line,) = ax.plot(pts[:, 0], pts[:, 1], lw=lw, label=label, color=color)
        return line
    seg = np.stack([pts[:-1], pts[1:]], axis=1)
    v = np.asarray(values, dtype=float)
    lc = LineCollection(seg, cmap=cmap, norm=__import__("matplotlib").colors.Normalize(0, 1), linewidths=lw)
    lc.set_array(0.5 * (v[:-1] + v[1:]))
    ax.add_collection(lc)
    return lc


def plot_paths(path_png, grid: GridMap, goals, true_goal: int, start, paths: dict, p_true: dict | None = None,
               title: str = "") -> None:
    """One PNG: the map with each path, and (when ``p_true`` is given) the P(true goal) curves.

    Parameters
    ----------
    paths : dict name -> Trajectory
    p_true : dict name -> array of shape (T + 1,), optional
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    single = len(paths) == 1 and p_true is not None
    ncols = 2 if p_true else 1
    fig, axes = plt.subplots(1, ncols, figsize=(6.5 * ncols, 6), squeeze=False)
    ax = axes[0, 0]
    draw_map(ax, grid, goals, true_goal, start)
    colours = matplotlib.colormaps["tab10"]
    for i, (name, traj) in enumerate(paths.items()):
        if single:
            lc = draw_path(ax, traj, p_true[name])
            fig.colorbar(lc, ax=ax, fraction=0.046, pad=0.04, label="P(true goal | prefix)")
        else:
            draw_path(ax, traj, label=name, color=colours(i % 10), lw=2)
    if not single:
        ax.legend(loc="best", fontsize=8)
    ax.set_title(title or grid.name)
    if p_true:
        ax2 = axes[0, 1]
        for i, (name, p) in enumerate(p_true.items()):
            x = np.linspace(0, 1, len(p))
            ax2.plot(x, p, label=name, color=colours(i % 10))
        ax2.set_xlabel("fraction of the path observed")
        ax2.set_ylabel("P(true goal | prefix)")
        ax2.set_ylim(-0.02, 1.02)
        ax2.axhline(1.0 / len(goals), color="grey", ls=":", lw=1)
        ax2.grid(alpha=0.3)
        ax2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path_png, dpi=110)
    plt.close(fig)
