"""Metrics of deceptive paths, as used in this literature.

All belief-based metrics take a posterior array of shape (T + 1, G): row ``i`` is the observer's
P(G | cells 0..i) (row 0: the start only), and the index of the true goal.

Every metric that takes a path takes a grid :class:`~dpp.trajectory.Trajectory` or a continuous
:class:`~dpp.continuous.PointTrajectory` (points; cost = Euclidean length, ``diagonal_cost`` ignored).
A prefix is ``floor(f T)`` steps; :func:`prefix_index_by_length` gives the prefix by arc length instead
(the steps walked within ``f L``), which a walk of many short steps cannot game.
"""

from __future__ import annotations

import numpy as np

from .moves import SQRT2
from .trajectory import Trajectory

__all__ = [
    "FRACTIONS",
    "path_cost",
    "cost_ratio",
    "p_true_along",
    "prefix_index",
    "prefix_index_by_length",
    "PREFIX_MODES",
    "path_points",
    "p_true_at_fractions",
    "accumulated_deceptiveness",
    "steps_after_ldp",
    "last_deceptive_point",
    "truthful_fractions",
    "path_waypoints",
    "path_spread",
]

#: The ten observation points 0, 0.1, ..., 0.9 of the literature.
FRACTIONS: tuple[float, ...] = tuple(round(0.1 * i, 1) for i in range(10))


def path_cost(trajectory: Trajectory, diagonal_cost: float = SQRT2) -> float:
    """Cost of a path (straight step 1, diagonal step ``diagonal_cost``)."""
    return trajectory.cost(diagonal_cost)


def cost_ratio(trajectory: Trajectory, optimal_cost: float, diagonal_cost: float = SQRT2) -> float:
    """Path cost divided by the optimal cost (≥ 1 for a path between the same cells)."""
    if not optimal_cost > 0:
        raise ValueError(f"optimal_cost must be positive, got {optimal_cost!r}")
    return trajectory.cost(diagonal_cost) / float(optimal_cost)


def _check(posterior: np.ndarray, true_goal: int) -> np.ndarray:
    p = np.asarray(posterior, dtype=np.float64)
    if p.ndim != 2 or not 0 <= int(true_goal) < p.shape[1]:
        raise ValueError(f"posterior must be (T + 1, G) and true_goal in [0, G); got {p.shape}, {true_goal}")
    return p


def p_true_along(posterior: np.ndarray, true_goal: int) -> np.ndarray:
    """P(true goal | prefix) after every prefix, shape (T + 1,)."""
    return _check(posterior, true_goal)[:, int(true_goal)].copy()


def prefix_index(n_steps: int, fraction: float) -> int:
    """Number of observed steps at path fraction ``fraction``: ``floor(fraction * T)``."""
    return int(np.floor(float(fraction) * n_steps + 1e-9))


#: How a prefix fraction is turned into a number of observed steps: ``"steps"`` (``floor(f T)``) or
#: ``"length"`` (the whole steps within arc length ``f L``).
PREFIX_MODES = ("steps", "length")


def path_points(trajectory) -> np.ndarray:
    """The path's vertices as float (T + 1, 2): a grid path's cells (cell coordinates), a point
    trajectory's points (map units), a graph walk's node coordinates (its vertices are node indices)."""
    vertices = getattr(trajectory, "vertices", None)  # a walk of any domain, or a plain (T + 1, 2) array
    if vertices is not None and np.ndim(vertices) == 1:
        return np.asarray(trajectory.positions(), dtype=np.float64)
    return np.asarray(trajectory if vertices is None else vertices, dtype=np.float64)


def prefix_index_by_length(trajectory, fraction: float) -> int:
    """Number of whole steps walked within arc length ``fraction · L`` (``L`` the path's length).

    Examples
    --------
    >>> prefix_index_by_length([(0, 0), (0.1, 0), (0.2, 0), (2.2, 0)], 0.5)   # L = 2.2: only 0.2 walked by 1.1
    2
    """
    p = path_points(trajectory)
    seg = np.hypot(*np.diff(p, axis=0).T) if len(p) > 1 else np.zeros(0)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    return int(np.searchsorted(s, float(fraction) * s[-1] + 1e-9, side="right") - 1)


def p_true_at_fractions(posterior: np.ndarray, true_goal: int, fractions=FRACTIONS) -> np.ndarray:
    """P(true goal) after observing ``floor(f * T)`` steps, for each fraction f."""
    p = _check(posterior, true_goal)
    t = p.shape[0] - 1
    return np.array([p[prefix_index(t, f), int(true_goal)] for f in fractions])


def accumulated_deceptiveness(posterior: np.ndarray, true_goal: int, fractions=FRACTIONS) -> float:
    """Σ (1 − P(true goal)) over the observation points (0, 0.1, ..., 0.9 by default)."""
    return float(np.sum(1.0 - p_true_at_fractions(posterior, true_goal, fractions)))


def steps_after_ldp(posterior: np.ndarray, true_goal: int) -> int:
    """Steps after the last deceptive point: the number of trailing steps at which the true goal's
    probability exceeds that of every fake goal (rows 1..T, i.e. after each move)."""
    p = _check(posterior, true_goal)[1:]
    if p.shape[0] == 0:
        return 0
    fakes = np.delete(p, int(true_goal), axis=1)
    truthful = p[:, int(true_goal)] > fakes.max(axis=1)
    deceptive_steps = np.flatnonzero(~truthful)
    return int(p.shape[0] if deceptive_steps.size == 0 else p.shape[0] - 1 - deceptive_steps[-1])


def last_deceptive_point(posterior: np.ndarray, true_goal: int) -> int:
    """Step index (number of moves) of the last deceptive point; 0 if no step is deceptive."""
    p = _check(posterior, true_goal)
    return int(p.shape[0] - 1 - steps_after_ldp(p, true_goal))


def truthful_fractions(truthful: np.ndarray) -> tuple[float, float]:
    """Masters & Sardina's (truthful, deceptive) fractions of a path's steps.

    Parameters
    ----------
    truthful : bool array, shape (T,)
        Whether the cell reached by each step is truthful (``planners.masters_sardina``).
    """
    t = np.asarray(truthful, dtype=bool)
    if t.size == 0:
        return (0.0, 0.0)
    f = float(t.mean())
    return (f, 1.0 - f)


def path_waypoints(cells, k: int = 16, shape: tuple[int, int] | None = None) -> np.ndarray:
    """``k`` waypoints spaced uniformly along a path's length, in normalised coordinates.

    The path is the polyline through its cell centres; waypoint ``j`` lies at arc length
    ``j · L / (k − 1)`` (``L`` the Euclidean length: a diagonal step counts √2), linearly interpolated
    between cells, so the first is the start and the last the end.  Flattened, this is the trajectory
    encoding of the paper's t-SNE figure ("a trajectory encoded by uniformly sampled 2D waypoints").

    Parameters
    ----------
    cells : Trajectory, PointTrajectory or array (T + 1, 2) of (x, y)
    k : int
        Number of waypoints, at least 2.
    shape : (width, height), optional
        The map's size: coordinates are divided by ``(width − 1, height − 1)`` so that they lie in
        [0, 1] (default: left as cell coordinates).

    Returns
    -------
    ndarray, shape (k, 2)
        ``(x, y)`` of every waypoint.

    Examples
    --------
    >>> path_waypoints([(0, 0), (1, 0), (2, 0), (2, 1), (2, 2)], k=3)
    array([[0., 0.],
           [2., 0.],
           [2., 2.]])
    """
    c = path_points(cells)
    if c.ndim != 2 or c.shape[1] != 2 or c.shape[0] < 1:
        raise ValueError(f"cells must be a non-empty (n, 2) array of (x, y), got shape {c.shape}")
    if int(k) != k or k < 2:
        raise ValueError(f"k must be an integer >= 2, got {k!r}")
    seg = np.hypot(*np.diff(c, axis=0).T) if c.shape[0] > 1 else np.zeros(0)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] == 0.0:  # a path that never moves: every waypoint is its cell
        out = np.repeat(c[:1], int(k), axis=0)
    else:
        t = np.linspace(0.0, s[-1], int(k))
        out = np.stack([np.interp(t, s, c[:, 0]), np.interp(t, s, c[:, 1])], axis=1)
    if shape is not None:
        w, h = shape
        out = out / np.array([max(w - 1, 1), max(h - 1, 1)], dtype=np.float64)
    return out


def path_spread(paths, k: int = 16, shape: tuple[int, int] | None = None) -> float:
    """Mean distance between the paths of a set: how varied an agent's routes are.

    Every path is encoded by :func:`path_waypoints` (``k`` waypoints uniformly along its length, the
    encoding of the paper's t-SNE figure); the distance of two paths is the root mean square, over the
    ``k`` waypoints, of the Euclidean distance between corresponding waypoints; the spread is its mean
    over all unordered pairs.  0 for a set of identical paths; a fixed route (AM) gives 0, a policy
    that keeps changing its route a large value.

    Parameters
    ----------
    paths : sequence of Trajectory or arrays (T + 1, 2) of (x, y)
        At least two paths.
    k : int
        Waypoints per path.
    shape : (width, height), optional
        The map's size; with it the spread is in normalised map units (a fraction of the map's side),
        comparable between maps of different sizes; without it in cells.

    Returns
    -------
    float

    Examples
    --------
    >>> path_spread([[(0, 0), (4, 0)], [(0, 1), (4, 1)], [(0, 2), (4, 2)]], k=3)  # pairs 1, 1 and 2 apart
    1.3333333333333333
    """
    if len(paths) < 2:
        raise ValueError(f"path_spread needs at least two paths, got {len(paths)}")
    w = np.stack([path_waypoints(p, k, shape) for p in paths])  # (n, k, 2)
    total, n = 0.0, len(w)
    for i in range(n - 1):  # row by row: memory O(n k), not O(n^2 k)
        d = np.sqrt(((w[i + 1:] - w[i]) ** 2).sum(axis=2).mean(axis=1))
        total += float(d.sum())
    return total / (n * (n - 1) / 2)
