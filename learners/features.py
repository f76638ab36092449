"""State features of the learned agents, from the problem's exact Dijkstra fields.

A state of the deceptive MDP is the agent's cell together with what the walk has done so far.  Its
feature vector has ``n_features(G) = 11 + 10 G`` entries (G candidate goals), in this order:

===================  =====  ==================================================================
block                size   value
===================  =====  ==================================================================
cell                 2      ``x / (W - 1)``, ``y / (H - 1)`` (the normalised cell)
cost-to-go           G      ``d_g(s) / d_g(s_0)``: each goal's cost-to-go over its cost from the
                            walk's start ``s_0``
Q-differences        8 G    ``c(s, a) + d_g(s') - d_g(s)`` of each move ``a`` for each goal ``g``,
                            snapped to 1e-6 exactly as the AM observer's (``planners.kernels``);
                            0 for an illegal move
legal moves          8      1 for a move the agent may take (legal on the map and able to reach
                            the true goal), else 0
cost walked          1      cost of the moves so far over the optimal cost ``C* = d_{G*}(s_0)``
divergence           G      ``Σ_t [c(s_t, a_t) + d_g(s_{t+1}) - d_g(s_t)] / C*``, the accumulated
                            snapped Q-differences of the moves so far (``-Δ_g / C*``, the AM
                            observer's sufficient statistic)
===================  =====  ==================================================================

The goal blocks are ordered **true goal first**, then the fake goals in index order, so one network
serves every choice of true goal (the behaviour-cloning data walk to every candidate).  The first four
blocks depend on the cell only and are tabulated once per true goal as an ``(N, 9 G + 10)`` array
(the start enters as one scale per goal); the last two depend on the history and are computed along the walk.  The divergence block is
an addition to the features listed in the method description: AM's choices depend on these sums, and
without them a Markov policy on the cell alone cannot tell two visits of one cell apart.
"""

from __future__ import annotations

import numpy as np

from dpp.problem import Problem
from planners.kernels import SNAP
from planners.fields import CostFields, problem_fields

__all__ = ["n_features", "StateFeatures", "FeatureCache", "feature_names"]


def n_features(n_goals: int) -> int:
    """Length of a state's feature vector for ``n_goals`` candidate goals: ``11 + 10 * n_goals``."""
    return 11 + 10 * int(n_goals)


def feature_names(n_goals: int) -> list[str]:
    """Names of the features, in order (goal ``k`` is the k-th of the true-goal-first ordering)."""
    g = range(int(n_goals))
    return (["x", "y"] + [f"ctg_{k}" for k in g] + [f"qdiff_{a}_{k}" for a in range(8) for k in g]
            + [f"legal_{a}" for a in range(8)] + ["walked"] + [f"div_{k}" for k in g])


def _snap(x: np.ndarray) -> np.ndarray:
    return np.rint(x * SNAP) / SNAP


class _GoalTables:
    """The start-independent tables of one true goal (shared by every start)."""

    def __init__(self, fields: CostFields, true_goal: int) -> None:
        grid = fields.grid
        g_count = len(fields.goals)
        self.order = np.array([true_goal] + [g for g in range(g_count) if g != true_goal], dtype=np.int64)
        dist = fields.dist[self.order]  # (G, N) in feature order
        self.dist_true = fields.dist[true_goal]
        n = grid.n_cells
        nbr = fields.nbr
        finite = np.isfinite(dist)
        safe = np.where(finite, dist, 0.0)
        nxt = np.where(nbr >= 0, nbr, 0)
        # moves that are legal on the map and keep the true goal reachable
        self.legal = (nbr >= 0) & np.isfinite(self.dist_true[nxt]) & np.isfinite(self.dist_true)[:, None]
        q = fields.costs[None, :, None] + safe.T[nxt] - safe.T[:, None, :]  # (N, 8, G)
        ok = self.legal[:, :, None] & finite.T[nxt] & finite.T[:, None, :]
        self.qdiff = np.where(ok, _snap(q), 0.0)
        xs = np.arange(n) % grid.width / max(1, grid.width - 1)
        ys = np.arange(n) // grid.width / max(1, grid.height - 1)
        # the cost-to-go block holds the raw d_g(s) here; StateFeatures divides it by d_g(s_0)
        raw = np.concatenate([xs[:, None], ys[:, None], safe.T, self.qdiff.reshape(n, 8 * g_count),
                              self.legal.astype(np.float64)], axis=1)
        self.raw = np.ascontiguousarray(raw, dtype=np.float64)
        self.dist = safe


class StateFeatures:
    """Feature tables of one problem for one (start, true goal) pair.

    Parameters
    ----------
    problem : Problem
        Map and candidate goals (its own start and true goal are the defaults).
    start : (x, y), optional
        The walk's start ``s_0`` (default ``problem.start``).
    true_goal : int, optional
        Index of the true goal ``G*`` (default ``problem.true_goal``).
    tables : optional
        Start-independent tables of this true goal to share (built when omitted).

    Attributes
    ----------
    fields : CostFields
    order : ndarray of int64, shape (G,)
        Goal indices in feature order: ``[G*, fake goals ascending]``.
    qdiff : ndarray of float64, shape (N, 8, G)
        Snapped Q-differences in feature goal order (0 for illegal moves).
    legal : ndarray of bool, shape (N, 8)
        Moves the agent may take.
    optimal_cost : float
        ``C*``.
    """

    def __init__(self, problem: Problem, start=None, true_goal: int | None = None, tables: _GoalTables | None = None) -> None:
        f = problem_fields(problem)
        self.problem = problem
        self.fields: CostFields = f
        grid = problem.grid
        self.start = problem.start if start is None else (int(start[0]), int(start[1]))
        self.true_goal = problem.true_goal if true_goal is None else int(true_goal)
        t = tables if tables is not None else _GoalTables(f, self.true_goal)
        self._tables = t
        self.order, self.legal, self.qdiff, self.dist_true = t.order, t.legal, t.qdiff, t.dist_true
        s0 = grid.index(self.start)
        self.start_flat = int(s0)
        self.goal_flat = int(f.goal_cells[self.true_goal])
        self.optimal_cost = float(self.dist_true[s0])
        if not np.isfinite(self.optimal_cost) or self.optimal_cost <= 0:
            raise ValueError(f"the true goal {self.true_goal} cannot be reached from {self.start}")
        g_count = problem.n_goals
        d0 = t.dist[:, s0]
        # column scale of the static blocks: 1 except the cost-to-go block, divided by d_g(s_0)
        self._scale = np.ones(t.raw.shape[1])
        self._scale[2:2 + g_count] = 1.0 / np.where(d0 > 0, d0, 1.0)
        self.n_goals = g_count
        self.n_features = n_features(g_count)
        self._k = t.raw.shape[1]

    def static(self, cells) -> np.ndarray:
        """The cell-only blocks (cell, cost-to-go, Q-differences, legal moves) of flat ``cells``,
        shape (..., 9 G + 10), float64."""
        return self._tables.raw[cells] * self._scale

    def state(self, cell: int, walked: float, divergence: np.ndarray) -> np.ndarray:
        """Feature vector of flat cell ``cell`` after walking cost ``walked`` with accumulated
        Q-differences ``divergence`` (shape (G,), feature order).  Shape (F,), float32."""
        out = np.empty(self.n_features, dtype=np.float32)
        k = self._k
        out[:k] = self._tables.raw[cell] * self._scale
        out[k] = walked / self.optimal_cost
        out[k + 1:] = divergence / self.optimal_cost
        return out

    def along(self, flat: np.ndarray, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Features and legal masks of every state of a walk.

        Parameters
        ----------
        flat : ndarray of int64, shape (T + 1,)
            Flat cells ``s_0 .. s_T`` (``s_0`` should be this table's start).
        actions : ndarray of int64, shape (T,)

        Returns
        -------
        states : ndarray of float32, shape (T + 1, F)
        masks : ndarray of bool, shape (T + 1, 8)
        """
        flat = np.asarray(flat, dtype=np.int64)
        actions = np.asarray(actions, dtype=np.int64)
        step_q = self.qdiff[flat[:-1], actions]  # (T, G)
        step_c = self.fields.costs[actions]
        walked = np.concatenate([[0.0], np.cumsum(step_c)])
        div = np.concatenate([np.zeros((1, self.n_goals)), np.cumsum(step_q, axis=0)], axis=0)
        dyn = np.concatenate([walked[:, None], div], axis=1) / self.optimal_cost
        states = np.concatenate([self.static(flat), dyn], axis=1).astype(np.float32)
        return states, self.legal[flat]


class FeatureCache:
    """:class:`StateFeatures` per (start, true goal) of one map and goal set, built on first use
    (the start-independent tables once per true goal)."""

    def __init__(self, problem: Problem) -> None:
        self.problem = problem
        self._tables: dict[tuple, StateFeatures] = {}
        self._goal_tables: dict[int, _GoalTables] = {}

    def get(self, start, true_goal: int) -> StateFeatures:
        key = (int(start[0]), int(start[1]), int(true_goal))
        t = self._tables.get(key)
        if t is None:
            if len(self._tables) > 4096:
                self._tables.clear()
            g = self._goal_tables.get(key[2])
            if g is None:
                g = self._goal_tables[key[2]] = _GoalTables(problem_fields(self.problem), key[2])
            t = self._tables[key] = StateFeatures(self.problem, key[:2], key[2], g)
        return t

    def for_problem(self, problem: Problem) -> StateFeatures:
        return self.get(problem.start, problem.true_goal)
