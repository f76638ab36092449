"""Matplotlib drawing of maps, goals and paths coloured by the observer's P(true goal).

Paths are grid :class:`~dpp.trajectory.Trajectory` objects (drawn through the cells, a cell's centre at
its integer coordinates) or continuous :class:`~dpp.continuous.PointTrajectory` objects (drawn in map
units, cell ``(i, j)`` the square ``[i, i+1] x [j, j+1]``); a figure with point trajectories draws its map
in map units.  Walks on a graph (:class:`~dpp.graphs.GraphTrajectory`) are drawn through their nodes'
coordinates over the graph's edges (thin grey lines, :func:`draw_graph`).  :func:`plot_problem_paths`
draws any problem: a problem with a ``graph`` (a road network) or with a ``grid``.

Labels follow one convention in every figure of the project: ``G*`` is the true goal, ``ζ`` the
observed prefix of a path, and ``P(G* | ζ)`` the observer's probability of the true goal after it.
"""

from __future__ import annotations

import numpy as np

from .grid import GridMap
from .trajectory import Trajectory

__all__ = ["P_TRUE_LABEL", "MAX_PATH_OFFSET", "draw_map", "draw_graph", "draw_path", "path_offsets", "group_identical",
           "paths_figure", "plot_paths", "graph_paths_figure", "problem_paths_figure", "plot_problem_paths"]

#: Axis label of the observer's probability of the true goal after a prefix ζ.
P_TRUE_LABEL = "P(G* | ζ)"


def _in_map_units(trajectory) -> bool:
    """Whether a walk's vertices are in map units (a point trajectory) rather than cell coordinates."""
    return bool(getattr(trajectory, "MAP_UNITS", False))


def _vertices(trajectory) -> np.ndarray:
    return np.asarray(trajectory.vertices, dtype=float)


def _points(trajectory) -> np.ndarray:
    """Where a walk is drawn: a graph walk through its nodes' coordinates, any other through its vertices
    (cells, or points in map units)."""
    if getattr(trajectory, "graph", None) is not None:
        return np.asarray(trajectory.positions(), dtype=float)
    return _vertices(trajectory)


def draw_map(ax, grid: GridMap, goals=(), true_goal: int | None = None, start=None, ticks: bool = False,
             continuous: bool = False) -> None:
    """Draw the map (blocked cells dark), the candidate goals (true goal as a star) and the start.

    The markers carry legend labels (``start``, ``true goal G*``, ``other candidate goals``).  With
    ``ticks``, the axes carry cell coordinates (x = column, y = row from the top, as in the cells of a
    problem); without, none (small panels).  With ``continuous`` the axes are in map units (cell
    ``(i, j)`` spans ``[i, i+1] x [j, j+1]``), else in cell coordinates (a cell's centre at its integer
    coordinates).
    """
    extent = (0, grid.width, grid.height, 0) if continuous else None
    ax.imshow(~grid.passable, cmap="Greys", vmin=0, vmax=1.6, interpolation="nearest", origin="upper", extent=extent)
    _draw_markers(ax, goals, true_goal, start)
    shift = 0.0 if continuous else -0.5
    ax.set_xlim(shift, grid.width + shift)
    ax.set_ylim(grid.height + shift, shift)
    if ticks:
        from matplotlib.ticker import MaxNLocator

        for axis in (ax.xaxis, ax.yaxis):
            axis.set_major_locator(MaxNLocator(nbins=6, integer=True))
        ax.tick_params(labelsize=7, length=2)
        ax.set_xlabel("x (column)", fontsize=8)
        ax.set_ylabel("y (row)", fontsize=8)
    else:
        ax.set_xticks([])
        ax.set_yticks([])


def _draw_markers(ax, goals, true_goal: int | None, start) -> None:
    """The candidate goals (the true goal a red star, the others blue dots, labelled ``G0`` ..) and the
    start (a green square), at their drawing coordinates, with their legend labels."""
    fake_labelled = False
    for i, g in enumerate(goals):
        real = i == true_goal
        if real:
            label = "true goal G*"
        else:
            label = "_nolegend_" if fake_labelled else "other candidate goals"
            fake_labelled = True
        ax.scatter([g[0]], [g[1]], marker="*" if real else "o", s=160 if real else 70,
                   c="crimson" if real else "royalblue", edgecolors="k", zorder=5, label=label)
        ax.annotate(f"G{i}", (g[0], g[1]), textcoords="offset points", xytext=(5, 5), fontsize=8)
    if start is not None:
        ax.scatter([start[0]], [start[1]], marker="s", s=70, c="limegreen", edgecolors="k", zorder=5, label="start")


def draw_graph(ax, graph, goals=(), true_goal: int | None = None, start=None, ticks: bool = True) -> None:
    """Draw a graph with coordinates: every edge a thin grey line between its nodes, the candidate goals and
    the start (node indices) as in :func:`draw_map`; north up, equal scales.

    Parameters
    ----------
    graph : dpp.graphs.RoadGraph
        With coordinates (``graph.coords``, (N, 2), e.g. metres for the shipped roads).
    goals : sequence of int
        Node indices of the candidate goals.
    true_goal : int, optional
        Index into ``goals`` of the true goal.
    start : int, optional
        Node index of the start.
    ticks : bool
        Coordinates on the axes (else none).

    Raises
    ------
    InvalidTrajectoryError
        The graph has no coordinates.
    """
    from matplotlib.collections import LineCollection

    from .errors import InvalidTrajectoryError

    if graph.coords is None:
        raise InvalidTrajectoryError(f"graph {graph.name!r} has no node coordinates; it cannot be drawn")
    xy = graph.coords
    tails = np.repeat(np.arange(graph.n_nodes), graph.out_degree)
    ax.add_collection(LineCollection(np.stack([xy[tails], xy[graph.heads]], axis=1), colors="0.6", linewidths=0.6,
                                     zorder=1))
    _draw_markers(ax, [xy[int(g)] for g in goals], true_goal, None if start is None else xy[int(start)])
    x0, y0, x1, y1 = graph.extent
    pad = 0.03 * graph.scale
    ax.set_xlim(x0 - pad, x1 + pad)
    ax.set_ylim(y0 - pad, y1 + pad)
    ax.set_aspect("equal")
    if ticks:
        ax.tick_params(labelsize=7, length=2)
        ax.set_xlabel("x (east)", fontsize=8)
        ax.set_ylabel("y (north)", fontsize=8)
    else:
        ax.set_xticks([])
        ax.set_yticks([])


#: Largest sideways shift (in cells) of a path drawn among others (:func:`path_offsets`).
MAX_PATH_OFFSET = 0.45


def path_offsets(n: int, largest: float = MAX_PATH_OFFSET) -> np.ndarray:
    """Sideways shifts (cells) of ``n`` paths drawn on one map: evenly spread over ``±largest``, so that
    paths sharing cells (near the start, where most routes agree) run side by side instead of on top
    of each other; 0 for a single path."""
    if n <= 1:
        return np.zeros(max(n, 0))
    return np.linspace(-largest, largest, n)


def draw_path(ax, trajectory: Trajectory, values=None, cmap="viridis", label: str | None = None, color=None, lw=2.5,
              ls="-", offset: float = 0.0):
    """Draw a path; with ``values`` (one per cell, e.g. P(true goal)) the segments are coloured by them.

    ``offset`` shifts the drawn line by that many cells along the anti-diagonal (up-right for > 0), so
    that paths on the same cells stay visible side by side (:func:`path_offsets`)."""
    from matplotlib.collections import LineCollection
    from matplotlib.colors import Normalize

    pts = _points(trajectory) + np.array([offset, -offset]) / np.sqrt(2.0)
    if values is None:
        (line,) = ax.plot(pts[:, 0], pts[:, 1], lw=lw, label=label, color=color, ls=ls)
        return line
    seg = np.stack([pts[:-1], pts[1:]], axis=1)
    v = np.asarray(values, dtype=float)
    lc = LineCollection(seg, cmap=cmap, norm=Normalize(0, 1), linewidths=lw)
    lc.set_array(0.5 * (v[:-1] + v[1:]))
    ax.add_collection(lc)
    return lc


def group_identical(items: dict, same=None) -> list[list[str]]:
    """Names whose items are identical, grouped, in first-appearance order.

    Parameters
    ----------
    items : dict name -> Trajectory or array
    same : callable (a, b) -> bool, optional
        Equality; default: equal cells for trajectories, exactly equal arrays otherwise.

    Returns
    -------
    list of list of str
        Every name once; names in a group have identical items (e.g. ``[["ds2", "ds3", "ds4"]]``).

    Examples
    --------
    >>> group_identical({"a": np.zeros(3), "b": np.ones(3), "c": np.zeros(3)})
    [['a', 'c'], ['b']]
    """
    def default(a, b) -> bool:
        a = _vertices(a) if hasattr(a, "vertices") else np.asarray(a)  # a walk, or a plain array
        b = _vertices(b) if hasattr(b, "vertices") else np.asarray(b)
        return a.shape == b.shape and bool(np.array_equal(a, b))

    same = same or default
    groups: list[list[str]] = []
    for name, item in items.items():
        for g in groups:
            if same(items[g[0]], item):
                g.append(name)
                break
        else:
            groups.append([name])
    return groups


def _group_label(names: list[str], what: str) -> str:
    return names[0] if len(names) == 1 else f"{' = '.join(names)} (identical {what})"


def plot_paths(path_png, grid: GridMap, goals, true_goal: int, start, paths: dict, p_true: dict | None = None,
               title: str = "") -> None:
    """Write :func:`paths_figure` as a PNG (``path_png``; same parameters)."""
    import matplotlib.pyplot as plt

    fig = paths_figure(grid, goals, true_goal, start, paths, p_true, title)
    fig.savefig(path_png, dpi=110)
    plt.close(fig)


def paths_figure(grid: GridMap, goals, true_goal: int, start, paths: dict, p_true: dict | None = None,
                 title: str = ""):
    """The map with each path, and (when ``p_true`` is given) the P(G* | ζ) curves: a Figure.

    Identical paths (and identical curves) are drawn once, under one legend entry naming them all
    (``ds2 = ds3 = ds4 (identical paths)``).  A single path with ``p_true`` is coloured by it (colour
    bar under the map).  The legend (start, goals, paths, the uniform prior) sits under the panels,
    off the map.

    Parameters
    ----------
    grid, goals, true_goal, start
        The problem drawn.
    paths : dict name -> Trajectory
    p_true : dict name -> array of shape (T + 1,), optional
        ``P(G* | ζ)`` after every prefix ζ of the named path.
    title : str
        Title of the map panel (default the map's name).

    Returns
    -------
    matplotlib.figure.Figure
        Constrained layout; its one figure legend (``fig.legends[0]``) holds every entry.
    """
    continuous = any(_in_map_units(t) for t in paths.values())
    return _paths_figure(
        lambda ax: draw_map(ax, grid, goals, true_goal, start, ticks=True, continuous=continuous),
        len(goals), paths, p_true, title or grid.name, "point" if continuous else "cell", 1.0, "cell")


def graph_paths_figure(problem, paths: dict, p_true: dict | None = None, title: str = ""):
    """:func:`paths_figure` for a problem on a graph with coordinates (a road network): its edges as thin grey
    lines, the goals and start marked, each walk drawn through its nodes' coordinates.

    Parameters
    ----------
    problem : dpp.graphs.GraphProblem
        Its graph must have coordinates.
    paths : dict name -> GraphTrajectory
    p_true : dict name -> array of shape (T + 1,), optional
        ``P(G* | ζ)`` after every prefix; a single path is coloured by it.
    title : str
        Title of the map panel (default the graph's name).

    Returns
    -------
    matplotlib.figure.Figure
    """
    g = problem.graph
    paths = {k: t.on(g) for k, t in paths.items()}  # a walk read back from a record has no graph yet
    # paths side by side: shifted by a small fraction of the network's size (its coordinates' unit)
    unit = 0.01 * g.scale
    return _paths_figure(lambda ax: draw_graph(ax, g, problem.goals, problem.true_goal, problem.start),
                         problem.n_goals, paths, p_true, title or g.name, "node", unit, "(the coordinates' unit)")


def problem_paths_figure(problem, paths: dict, p_true: dict | None = None, title: str = ""):
    """The paths figure of any problem: :func:`graph_paths_figure` for a problem on a graph (one with a
    ``graph``), else :func:`paths_figure` of its ``grid``, goals and start."""
    if getattr(problem, "graph", None) is not None:
        return graph_paths_figure(problem, paths, p_true, title)
    return paths_figure(problem.grid, problem.goals, problem.true_goal, problem.start, paths, p_true, title)


def plot_problem_paths(path_png, problem, paths: dict, p_true: dict | None = None, title: str = "") -> None:
    """Write :func:`problem_paths_figure` as a PNG (``path_png``; same parameters)."""
    import matplotlib.pyplot as plt

    fig = problem_paths_figure(problem, paths, p_true, title)
    fig.savefig(path_png, dpi=110)
    plt.close(fig)


def _paths_figure(draw_background, n_goals: int, paths: dict, p_true: dict | None, title: str, where: str,
                  offset_unit: float, offset_name: str):
    """The body of :func:`paths_figure` and :func:`graph_paths_figure`: ``draw_background(ax)`` draws the
    map, goals and start; ``where`` names what a path's colour is at (cell, point, node); paths are
    shifted sideways by up to ``MAX_PATH_OFFSET * offset_unit`` (``offset_name``: the unit in words)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    single = len(paths) == 1 and p_true is not None
    ncols = 2 if p_true else 1
    fig, axes = plt.subplots(1, ncols, figsize=(6.2 * ncols, 6.6), squeeze=False, layout="constrained")
    ax = axes[0, 0]
    draw_background(ax)
    palette = matplotlib.colormaps["tab10"]
    names = list(dict.fromkeys([*paths, *(p_true or {})]))
    colour = {n: palette(i % 10) for i, n in enumerate(names)}
    path_groups = group_identical(paths)
    # Paths share cells (near the start most routes agree): each is drawn shifted sideways by its own
    # fraction of a cell, so that every one stays visible beside the others.
    shifts = path_offsets(len(path_groups)) * offset_unit
    for k, group in enumerate(path_groups):
        traj = paths[group[0]]
        if single:
            lc = draw_path(ax, traj, p_true[group[0]])
            fig.colorbar(lc, ax=ax, location="bottom", fraction=0.05, pad=0.02, aspect=40,
                         label=f"path colour: {P_TRUE_LABEL} on reaching the {where}")
        else:
            # identical paths: one line, dashed so that the group reads as several methods
            draw_path(ax, traj, label=_group_label(group, "paths"), color=colour[group[0]], lw=1.6,
                      ls="-" if len(group) == 1 else "--", offset=float(shifts[k]))
    ax.set_title(title + ("" if len(path_groups) < 2 else
                          f"\n(paths drawn side by side, shifted up to ±{MAX_PATH_OFFSET * offset_unit:.3g} {offset_name})"), fontsize=10)
    handles, labels = ax.get_legend_handles_labels()
    if p_true:
        ax2 = axes[0, 1]
        for group in group_identical(p_true):
            p = np.asarray(p_true[group[0]])
            x = np.linspace(0, 1, len(p))
            what = "paths" if group in path_groups else "curves"
            ax2.plot(x, p, color=colour[group[0]], ls="-" if len(group) == 1 else "--",
                     label=_group_label(group, what))
        ax2.axhline(1.0 / n_goals, color="grey", ls=":", lw=1, label=f"uniform prior 1/{n_goals} = {1.0 / n_goals:.2f}")
        ax2.set_xlabel("fraction of the path observed by ζ")
        ax2.set_ylabel(P_TRUE_LABEL)
        ax2.set_ylim(-0.02, 1.02)
        ax2.grid(alpha=0.3)
        ax2.set_title(f"{P_TRUE_LABEL}: the observer's belief in the true goal")
        h2, l2 = ax2.get_legend_handles_labels()
        if not single:  # the path entries are already there, same colours
            keep = [i for i, lab in enumerate(l2) if lab.startswith("uniform prior") or lab not in labels]
            h2, l2 = [h2[i] for i in keep], [l2[i] for i in keep]
        handles, labels = handles + h2, labels + l2
    fig.legend(handles, labels, loc="outside lower center", ncols=min(4, len(labels)), fontsize=8, frameon=False)
    return fig
