"""The learned observer's per-step features of walks on a graph (the graph domain's part of
:meth:`dpp.domain.Domain.observer_features`; pure numpy, beside the cost fields it reads).

The groups keep the meaning they have on the grid and in the plane (:mod:`observers.lstm`); on a graph:

``cell``      the node's coordinates, ``2 (xy - lo) / S - 1`` with ``lo`` the lower corner of the
              coordinates' bounding box and ``S`` = :attr:`dpp.graphs.RoadGraph.scale` (its larger side), so
              the longer axis spans [-1, 1] (2 numbers);
``move``      the last step's coordinate delta / ``m``, ``m`` the median coordinate length of the graph's
              edges, so that a typical step has length about 1 (2; zero in row 0);
``offsets``   ``(g - s_i) / S`` for every candidate goal, in coordinates (2G);
``distance``  the straight-line distance from ``s_i`` to every goal / S (G);
``progress``  the decrease of the *cost-to-go* to every goal over the last step / the step's cost,
              ``(d_g(s_{i-1}) - d_g(s_i)) / c``, clipped to [-1, 1] (G; 0 in row 0).  It is ``1 - q / c`` for
              the step's Q-difference ``q``: 1 on an optimal step towards ``g``.  The grid and the plane use
              the obstacle-free distance here, a map-agnostic proxy; a road graph has no such distance (one-way
              streets, bridges, coordinates in degrees while weights are metres), so the exact cost-to-go
              is used.  A step into the region from which ``g`` cannot be reached gives -1;
``costs``     the cost-to-go to every goal / ``C``, ``C`` the largest finite cost-to-go of any node to any
              candidate goal (the graph's extent as the goals see it, :func:`graph_size_scale`; one
              normaliser for every goal keeps their order), 1.5 where ``g`` is unreachable (G);
``edges``     (graphs only) the Q-difference of every out-edge of ``s_i`` for every goal divided by the
              edge's cost, ``(c + d_g(s') - d_g(s_i)) / c`` clipped to [0, 2] (2 where ``g`` is unreachable
              through it), for the ``D`` out-edge slots of the graph's largest out-degree ``D`` (slot ``k``
              the ``k``-th out-edge by head index, the domain's action order), slot-major (``D G``
              numbers), then a mask of the slots that hold an edge (``D``): ``D (G + 1)`` numbers.  It tells
              the network which goals the node's options serve, the choice the agent faces before taking it.

A graph *without coordinates* has no geometry: its ``cell`` and ``move`` columns (every configuration
has them) are zeros, and ``offsets`` and ``distance`` are refused (:class:`~dpp.errors.TrainingError`
naming the groups that work: ``progress``, ``costs``, ``edges``).

The head's per-goal features (T + 1, G, 5) are the goal's normalised coordinates (2), its offset (2)
and its straight-line distance / S (1); without coordinates the first four are 0 and the distance is
the normalised cost-to-go (the only distance such a graph has).

Every row ``i`` depends on nodes ``0..i`` only (``move`` and ``progress`` on ``s_{i-1}`` and ``s_i``, the
others on ``s_i``).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from dpp.errors import InvalidTrajectoryError, TrainingError
from dpp.graphs import GraphProblem, GraphTrajectory

from .. import kernels as K
from .fields import graph_fields

__all__ = ["GRAPH_FEATURE_GROUPS", "GraphFeatureTables", "graph_size_scale", "graph_step_width",
           "graph_trajectory_features"]

#: The feature groups a graph offers (the grid's and the plane's, and ``edges``).
GRAPH_FEATURE_GROUPS: tuple[str, ...] = ("cell", "move", "offsets", "distance", "progress", "costs", "edges")
#: The groups that need node coordinates.
_GEOMETRIC = ("offsets", "distance")
#: Where a normalised cost-to-go stands for "unreachable" (the grid's value).
_UNREACHABLE = 1.5
#: The cap of a normalised out-edge Q-difference (2: stepping to a neighbour and back on an undirected graph).
_EDGE_CAP = 2.0


def graph_size_scale(problem: GraphProblem) -> float:
    """The largest finite cost-to-go of any node to any candidate goal (the graph's cost unit; 1 when every
    node is a goal or none reaches one): the graph's size as the goals see it, the counterpart of a grid's
    ``max(width, height)``."""
    d = graph_fields(problem).dist
    finite = d[np.isfinite(d)]
    return float(finite.max()) if finite.size and finite.max() > 0 else 1.0


class GraphFeatureTables:
    """Constants of the features of one graph problem.

    Attributes
    ----------
    graph : RoadGraph
    dist : ndarray of float64, shape (G, N)
        The cost-to-go fields (:func:`planners.graph.graph_fields`).
    goals : ndarray of int64, shape (G,)
        Goal node indices.
    has_coords : bool
    lo : ndarray, shape (2,)
        Lower corner of the coordinates' bounding box.
    scale : float
        :attr:`dpp.graphs.RoadGraph.scale` (coordinate units).
    move_scale : float
        Median coordinate length of the edges (coordinate units; ``scale`` when every edge has length 0).
    cost_scale : float
        :func:`graph_size_scale` (cost units).
    max_degree : int
        ``D``, the width of the padded out-edges.
    """

    def __init__(self, problem: GraphProblem, need_costs: bool = True) -> None:
        # need_costs is not needed here: progress and edges read the cost-to-go too, and the fields are
        # the ones the honest walks use (memoised per graph and goal set)
        g = problem.graph
        self.graph = g
        self.dist = graph_fields(problem).dist
        self.goals = np.asarray(problem.goals, dtype=np.int64)
        self.has_coords = g.coords is not None
        self.max_degree = int(g.padded[0].shape[1])
        self.cost_scale = graph_size_scale(problem)
        x0, y0, _, _ = g.extent
        self.lo = np.array([x0, y0], dtype=np.float64)
        self.scale = float(g.scale)
        self.move_scale = self.scale
        if self.has_coords and g.n_edges:
            tails = np.repeat(np.arange(g.n_nodes), g.out_degree)
            lengths = np.hypot(*(g.coords[g.heads] - g.coords[tails]).T)
            med = float(np.median(lengths))
            self.move_scale = med if med > 0 else self.scale


def graph_step_width(features: Sequence[str], n_goals: int, max_degree: int) -> int:
    """Width F of the per-step feature rows of a graph problem whose largest out-degree is ``max_degree``."""
    per = {"cell": 2, "move": 2, "offsets": 2 * n_goals, "distance": n_goals, "progress": n_goals,
           "costs": n_goals, "edges": max_degree * (n_goals + 1)}
    unknown = [f for f in features if f not in per]
    if unknown:
        raise TrainingError(f"feature groups {unknown} are not offered on graphs; choose from {', '.join(per)}")
    return sum(per[f] for f in features)


def _checked_nodes(tables: GraphFeatureTables, trajectory) -> tuple[np.ndarray, np.ndarray]:
    """The walk's node indices and step costs, checked to be nodes and edges of the graph."""
    g = tables.graph
    if not isinstance(trajectory, GraphTrajectory):
        raise InvalidTrajectoryError(f"a graph problem's observer reads GraphTrajectory walks, got {type(trajectory).__name__}")
    v = trajectory.vertices
    bad = (v < 0) | (v >= g.n_nodes)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise InvalidTrajectoryError(f"node index {int(v[i])} (position {i}) is outside 0..{g.n_nodes - 1} of graph {g.name!r}")
    return v, trajectory.on(g).step_costs()  # raises for a step along no edge


def graph_trajectory_features(problem: GraphProblem, trajectory: GraphTrajectory, features: Sequence[str],
                              tables: GraphFeatureTables) -> tuple[np.ndarray, np.ndarray]:
    """Per-step and per-goal features of a walk on a graph (see the module docstring).

    Parameters
    ----------
    problem : GraphProblem
    trajectory : GraphTrajectory
        T steps, T + 1 nodes.
    features : sequence of str
        Feature groups, in any order; the output follows :data:`GRAPH_FEATURE_GROUPS` order.
    tables : GraphFeatureTables
        The problem's constants.

    Returns
    -------
    step : ndarray of float32, shape (T + 1, F)
        Row ``i`` depends only on nodes ``0..i``.
    goal : ndarray of float32, shape (T + 1, G, 5)
        Per goal: normalised position (2), offset from the node (2), distance (1).

    Raises
    ------
    InvalidTrajectoryError
        A node outside the graph or a step along no edge.
    TrainingError
        ``offsets`` or ``distance`` on a graph without coordinates, or a group graphs do not offer.
    """
    graph_step_width(features, len(tables.goals), tables.max_degree)  # refuses unknown groups
    if not tables.has_coords:
        geometric = [f for f in features if f in _GEOMETRIC]
        if geometric:
            offered = [f for f in GRAPH_FEATURE_GROUPS if f not in _GEOMETRIC]
            raise TrainingError(f"graph {tables.graph.name!r} has no node coordinates, so the feature groups {geometric} "
                                f"(straight-line offsets and distances) do not exist on it; use the groups "
                                f"{offered} (cell and move are zeros there)")
    v, step_cost = _checked_nodes(tables, trajectory)
    n, n_goals = v.size, tables.goals.size
    d = tables.dist[:, v].T  # (n, G) cost-to-go
    if tables.has_coords:
        coords = tables.graph.coords
        xy = coords[v]
        gxy = coords[tables.goals]
        norm = 2.0 * (xy - tables.lo) / tables.scale - 1.0
        off = (gxy[None, :, :] - xy[:, None, :]) / tables.scale  # (n, G, 2)
        dist = np.hypot(off[..., 0], off[..., 1])  # (n, G), in units of S
        gpos = 2.0 * (gxy - tables.lo) / tables.scale - 1.0
    else:
        xy = np.zeros((n, 2))
        norm = np.zeros((n, 2))
        off = np.zeros((n, n_goals, 2))
        dist = np.where(np.isfinite(d), d / tables.cost_scale, _UNREACHABLE)
        gpos = np.zeros((n_goals, 2))
    parts = []
    if "cell" in features:
        parts.append(norm)
    if "move" in features:
        mv = np.zeros((n, 2))
        mv[1:] = np.diff(xy, axis=0) / tables.move_scale
        parts.append(mv)
    if "offsets" in features:
        parts.append(off.reshape(n, -1))
    if "distance" in features:
        parts.append(dist)
    if "progress" in features:
        prog = np.zeros((n, n_goals))
        if n > 1:
            with np.errstate(invalid="ignore"):
                p = (d[:-1] - d[1:]) / step_cost[:, None]
            # inf - inf (both unreachable): no progress; finite - inf: stepped out of g's region
            p = np.where(np.isinf(d[:-1]) & np.isinf(d[1:]), 0.0, p)
            p = np.where(np.isfinite(d[:-1]) & np.isinf(d[1:]), -1.0, p)
            prog[1:] = np.clip(p, -1.0, 1.0)
        parts.append(prog)
    if "costs" in features:
        parts.append(np.where(np.isfinite(d), d / tables.cost_scale, _UNREACHABLE))
    if "edges" in features:
        parts.append(_edge_features(tables, v))
    step = np.concatenate(parts, axis=1).astype(np.float32)
    goal = np.concatenate([np.broadcast_to(gpos[None], off.shape), off, dist[..., None]], axis=2).astype(np.float32)
    return step, goal


def _edge_features(tables: GraphFeatureTables, v: np.ndarray) -> np.ndarray:
    """The ``edges`` group at nodes ``v``: float64 (n, D (G + 1))."""
    nbr, cost = tables.graph.padded
    nb, c = nbr[v], cost[v]  # (n, D)
    ok = nb >= 0
    d = tables.dist  # (G, N)
    here = d[:, v]  # (G, n)
    there = d[:, np.where(ok, nb, 0)]  # (G, n, D)
    with np.errstate(invalid="ignore", divide="ignore"):
        q = np.rint((c[None] + there - here[:, :, None]) * K.SNAP) / K.SNAP  # the fields' snapped Q-differences
        rel = q / np.where(ok, c, 1.0)[None]
    rel = np.where(np.isfinite(rel), np.clip(rel, 0.0, _EDGE_CAP), _EDGE_CAP)
    rel = np.where(ok[None], rel, 0.0)  # padding slots: 0, masked
    n = v.size
    return np.concatenate([rel.transpose(1, 2, 0).reshape(n, -1), ok.astype(np.float64)], axis=1)
