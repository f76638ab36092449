"""Pictures of an environment's walk: an RGB array (matplotlib's Agg canvas) and a text picture (``ansi``).

Both draw the problem's map, its start and goals and the walk so far; the RGB picture colours each step of
the walk by the observer's ``P(G*)`` after the prefix that ends there (:data:`dpp.plotting.P_TRUE_LABEL`).
No pyplot figure is made (no window, no global figure state): the figure is drawn on its own canvas.

What each domain draws is found by the domain's name (:attr:`dpp.domain.Domain.name`) in :data:`PICTURES`:
the grid's map and cells, a graph's edges and nodes; a new domain adds its own with
:func:`register_picture` (its ``draw(ax, problem, trajectory, true_goal, p_true)`` and ``text(problem,
trajectory, true_goal, cost_ratio)``), and :func:`render_rgb` / :func:`render_ansi` need no change.
"""

from __future__ import annotations

from typing import Callable, NamedTuple

import numpy as np

from dpp.domain import domain_of
from dpp.errors import DPPError
from dpp.graphs import GraphProblem
from dpp.plotting import P_TRUE_LABEL, draw_map, draw_path

__all__ = ["render_rgb", "render_ansi", "RGB_SIZE", "Picture", "PICTURES", "register_picture"]

#: The RGB picture's size in pixels (width, height).
RGB_SIZE = (480, 480)


def _draw_graph(ax, problem: GraphProblem, true_goal: int) -> None:
    """A graph's edges (light grey), its goals (the true goal a star) and start, at the node coordinates
    (a graph without them is drawn on a circle, node ``i`` at angle ``2π i / N``)."""
    from matplotlib.collections import LineCollection

    g = problem.graph
    xy = _graph_xy(problem)
    tails = np.repeat(np.arange(g.n_nodes), g.out_degree)
    ax.add_collection(LineCollection(np.stack([xy[tails], xy[g.heads]], axis=1), colors="0.8", linewidths=0.6,
                                     zorder=1))
    for i, node in enumerate(problem.goals):
        real = i == true_goal
        ax.scatter(*xy[node], marker="*" if real else "o", s=160 if real else 70, c="crimson" if real else "royalblue",
                   edgecolors="k", zorder=5)
        ax.annotate(f"G{i}", tuple(xy[node]), textcoords="offset points", xytext=(5, 5), fontsize=8)
    ax.scatter(*xy[problem.start], marker="s", s=70, c="limegreen", edgecolors="k", zorder=5)
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.set_xticks([])
    ax.set_yticks([])


def _graph_xy(problem: GraphProblem) -> np.ndarray:
    g = problem.graph
    if g.coords is not None:
        return np.asarray(g.coords, dtype=float)
    angle = 2 * np.pi * np.arange(g.n_nodes) / max(1, g.n_nodes)
    return np.stack([np.cos(angle), np.sin(angle)], axis=1)


def _draw_graph_walk(ax, problem: GraphProblem, trajectory, true_goal: int, p_true: np.ndarray) -> None:
    """A graph's picture: its edges, goals and start, the walk through its nodes coloured by ``p_true``."""
    from matplotlib.collections import LineCollection
    from matplotlib.colors import Normalize

    _draw_graph(ax, problem, true_goal)
    pts = _graph_xy(problem)[trajectory.vertices]
    if len(pts) > 1:
        lc = LineCollection(np.stack([pts[:-1], pts[1:]], axis=1), cmap="viridis", norm=Normalize(0, 1),
                            linewidths=2.5, zorder=3)
        lc.set_array(0.5 * (p_true[:-1] + p_true[1:]))
        ax.add_collection(lc)
    ax.scatter(*pts[-1], marker="o", s=50, c="k", zorder=6)


def _draw_grid_walk(ax, problem, trajectory, true_goal: int, p_true: np.ndarray) -> None:
    """A grid's picture: the map, goals and start, the walk through its cells coloured by ``p_true``."""
    draw_map(ax, problem.grid, problem.goals, true_goal, problem.start)
    if len(trajectory) > 0:
        draw_path(ax, trajectory, values=p_true)
    end = trajectory.vertices[-1]
    ax.scatter([end[0]], [end[1]], marker="o", s=50, c="k", zorder=6)


def _graph_text(problem: GraphProblem, trajectory, true_goal: int, cost_ratio: float) -> str:
    """A graph's text picture: the walk's node ids and the goals'."""
    g = problem.graph
    nodes = " -> ".join(repr(g.plain_id(i)) for i in trajectory.vertices)
    goals = ", ".join(f"G{i}{'*' if i == true_goal else ''}={g.plain_id(x)!r}" for i, x in enumerate(problem.goals))
    return f"walk: {nodes}\ngoals: {goals}\nsteps {len(trajectory)}, cost ratio {cost_ratio:.3f}\n"


def _grid_text(problem, trajectory, true_goal: int, cost_ratio: float) -> str:
    """A grid's text picture: the map with the walk, the start, the goals and the agent."""
    grid = problem.grid
    rows = [["." if free else "#" for free in row] for row in grid.passable]
    for x, y in trajectory.vertices[:-1]:
        rows[y][x] = "*"
    for i, (x, y) in enumerate(problem.goals):
        rows[y][x] = str(i % 10)
    sx, sy = problem.start
    rows[sy][sx] = "S"
    ex, ey = trajectory.vertices[-1]
    rows[ey][ex] = "@"
    return ("\n".join("".join(r) for r in rows)
            + f"\ntrue goal G{true_goal}, steps {len(trajectory)}, cost ratio {cost_ratio:.3f}\n")


class Picture(NamedTuple):
    """How one domain's walk is drawn: ``draw(ax, problem, trajectory, true_goal, p_true)`` on a matplotlib
    axes (``p_true`` float (T + 1,)), and ``text(problem, trajectory, true_goal, cost_ratio)``, the text
    picture (its last line the steps and the cost ratio)."""

    draw: Callable
    text: Callable


#: The pictures of each domain by its name (module docstring).
PICTURES: dict[str, Picture] = {"grid": Picture(_draw_grid_walk, _grid_text),
                                "graph": Picture(_draw_graph_walk, _graph_text)}


def register_picture(domain: str, draw: Callable, text: Callable) -> None:
    """Make ``draw`` and ``text`` (see :class:`Picture`) the pictures of the walks of the domain named ``domain``."""
    PICTURES[str(domain)] = Picture(draw, text)


def _picture(problem) -> Picture:
    name = domain_of(problem).name
    picture = PICTURES.get(name)
    if picture is None:
        raise DPPError(f"the environments have no picture of the {name} domain's walks; register one with "
                       f"dpp.envs.render.register_picture({name!r}, draw, text)")
    return picture


def render_rgb(problem, trajectory, true_goal: int, p_true: np.ndarray, title: str = "") -> np.ndarray:
    """The map and the walk coloured by ``p_true`` (float (T + 1,), ``P(G*)`` after each prefix), as
    uint8 (H, W, 3), ``(H, W)`` = :data:`RGB_SIZE` reversed."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure

    fig = Figure(figsize=(RGB_SIZE[0] / 100, RGB_SIZE[1] / 100), dpi=100)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes((0.02, 0.02, 0.80, 0.88))
    cax = fig.add_axes((0.86, 0.1, 0.04, 0.72))
    _picture(problem).draw(ax, problem, trajectory, true_goal, np.asarray(p_true, dtype=float))
    from matplotlib.cm import ScalarMappable

    fig.colorbar(ScalarMappable(Normalize(0, 1), "viridis"), cax=cax, label=P_TRUE_LABEL)
    if title:
        fig.suptitle(title, fontsize=9)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[:, :, :3].copy()


def render_ansi(problem, trajectory, true_goal: int, cost_ratio: float) -> str:
    """A text picture of the walk: on a grid the map (``#`` blocked, ``.`` free, ``S`` start, goal indices,
    ``*`` the walk, ``@`` the agent), on a graph the walk's node ids; then a line with the cost ratio."""
    return _picture(problem).text(problem, trajectory, true_goal, cost_ratio)
