"""The memory observer (family ``memory``): it remembers every route it has seen, and recognises a goal
by the remembered routes that pass where the agent is walking — the adversary who "has seen this truck
on this road before".

Non-parametric and deterministic (numpy only).  It remembers routes ``r = 1..R``: the training split of
the pretraining walks (:func:`observers.pretrain.generate_pretraining_data`, each with its goal and
weight 1) and every walk fed back by :meth:`MemoryObserver.update` (with the true goal and weight
``feedback_weight``).  For route ``r`` it keeps ``D_r(s)``, the Euclidean distance in cells from cell
``s`` to the nearest cell of the route (a distance transform of the route's cells; obstacles are not
walked around: nearness, not reachability).  After prefix ``s_0..s_i`` of a walk:

* the match of route ``r`` over the last ``window`` positions ``J_i = {max(0, i - window + 1), .., i}``
  (``window = 0``: the whole prefix) at bandwidth ``h`` (cells)::

      m_r(i) = exp( -(1 / |J_i|) Σ_{j ∈ J_i} D_r(s_j) / h )          in (0, 1]

  1 when every recent position lies on the route, ``e^{-1}`` when they lie ``h`` cells from it on average;

* the soft count of remembered routes to goal ``g`` through the recent positions::

      N_g(i) = Σ_{r : g_r = g} w_r m_r(i)

  (Bayes with the remembered frequencies: ``P(g) ∝ Σ_{g_r = g} w_r`` times the weighted share of the
  routes to ``g`` that match, ``P(match | g)``; so the goal the truck keeps going to gains weight as its
  walks are fed back);

* pooled with a cost-based prior ``P_prior(g | s_0..s_i)`` (AM's observer at rationality
  ``prior_beta``, :class:`observers.cost_based.AMObserver`), log-linearly::

      P(g | s_0..s_i) ∝ P_prior(g | s_0..s_i) · (N_g(i) + κ)^γ

  with ``κ = pseudo_count`` (routes) and ``γ = memory_weight`` (the weight of the memory's evidence
  relative to the prior's, which is 1).  Where no remembered route passes near the recent positions
  (every ``N_g ≈ 0``: a prefix it has not seen) the factor is ``κ^γ`` for every goal and the
  posterior is the prior; where routes to one goal pass, that goal's odds grow by
  ``((N_g + κ) / (N_g' + κ))^γ``.  ``γ = 0`` is the prior alone.

(A linear mixture ``(N_g + λ P_prior) / (Σ N + λ)`` was tried first: on the benchmark maps its
held-out loss only fell as ``λ`` grew, to the prior's own at ``λ → ∞``, so the memory never helped it;
the log-linear pool beats the prior: docs/observers.md.)

Row ``i`` depends on ``s_0..s_i`` only (the prior is causal too).  Its own pretraining recipe
(:func:`pretrain_memory`): remember the training split, then choose ``bandwidth``, ``window``,
``pseudo_count`` and ``memory_weight`` on a grid (:data:`FIT_GRID`, ``γ = 0`` included, so the fit
may reject the memory) by the held-out split's mean per-prefix negative log-likelihood of the true
goals (each walk weighing the same: the loss the network observers are trained and stopped on).
Grid problems only (it remembers cells).
"""

from __future__ import annotations

import copy
import math
import os
import time
from dataclasses import asdict, dataclass, fields, replace
from typing import Sequence

import numpy as np
from scipy.ndimage import distance_transform_edt

from dpp.domain import domain_of
from dpp.errors import InvalidProblemError, ObserverFileError, TrainingError
from dpp.fileio import arrays_sha256
from dpp.problem import Problem
from dpp.trajectory import Trajectory

from .base import entropy_bits

__all__ = ["MemoryObserverConfig", "MemoryObserver", "MemoryPretrainReport", "FIT_GRID", "pretrain_memory"]

#: The grid :func:`pretrain_memory` chooses the parameters on: bandwidth (cells), window (steps; 0 is
#: the whole prefix), pseudo-count (routes) and memory weight (0: the prior alone).
FIT_GRID: dict[str, tuple[float, ...]] = {
    "bandwidth": (0.25, 0.5, 1.0, 2.0),
    "window": (2, 6, 16, 0),
    "pseudo_count": (0.25, 1.0, 4.0, 16.0),
    "memory_weight": (0.0, 0.25, 0.5, 1.0, 2.0),
}
#: The parameters :func:`pretrain_memory` fits.
FITTED = ("bandwidth", "window", "pseudo_count", "memory_weight")
#: Probabilities are floored here before the log of the fitting loss.
_FLOOR = 1e-12


@dataclass(frozen=True)
class MemoryObserverConfig:
    """The parameters of a :class:`MemoryObserver` (module docstring for the formula).

    Parameters
    ----------
    bandwidth : float
        ``h``, cells: the mean distance of the recent positions from a route at which its match is ``e^{-1}``.
    window : int
        Recent positions a prefix is matched on (``0``: all of them).
    pseudo_count : float
        ``κ``, in routes: added to every goal's soft count (a prefix no route passes keeps the prior).
    memory_weight : float
        ``γ >= 0``: the exponent of the memory's evidence; the prior's is 1 (``0``: the prior alone).
    feedback_weight : float
        ``w_r`` of every walk fed back by :meth:`MemoryObserver.update` (a pretraining walk weighs 1).
    prior_beta : float
        Rationality of the prior (AM's observer), per cost unit.
    seed : int
        Recorded for the run header and the cache key (the observer draws nothing at random).
    """

    bandwidth: float = 0.5
    window: int = 6
    pseudo_count: float = 4.0
    memory_weight: float = 1.0
    feedback_weight: float = 1.0
    prior_beta: float = 1.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("bandwidth", "pseudo_count", "memory_weight", "feedback_weight", "prior_beta"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and (v > 0 or (name == "memory_weight" and v == 0))):
                raise TrainingError(f"MemoryObserverConfig.{name} must be a positive number (memory_weight: >= 0), "
                                    f"got {getattr(self, name)!r}")
            object.__setattr__(self, name, v)
        if not isinstance(self.window, (int, np.integer)) or self.window < 0:
            raise TrainingError(f"MemoryObserverConfig.window must be an integer >= 0 (0: the whole prefix), got "
                                f"{self.window!r}")
        object.__setattr__(self, "window", int(self.window))
        object.__setattr__(self, "seed", int(self.seed))

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "MemoryObserverConfig":
        unknown = set(d) - {f.name for f in fields(cls)}
        if unknown:
            raise TrainingError(f"unknown MemoryObserverConfig fields {sorted(unknown)}")
        return cls(**d)


def _pool(prior: np.ndarray, counts: np.ndarray, kappa: float, gamma: float) -> np.ndarray:
    """``P ∝ prior · (counts + κ)^γ`` row by row (module docstring), shape of ``prior``."""
    with np.errstate(divide="ignore"):
        z = np.log(prior) + gamma * np.log(counts + kappa)
    z -= z.max(axis=-1, keepdims=True)  # a row of the prior is never all zero
    e = np.exp(z)
    return e / e.sum(axis=-1, keepdims=True)


def _windowed_mean(d: np.ndarray, window: int) -> np.ndarray:
    """Mean of ``d`` (L, R) over the last ``window`` rows up to each row (0: all of them), (L, R)."""
    csum = np.cumsum(d, axis=0, dtype=np.float64)
    length = d.shape[0]
    idx = np.arange(length)[:, None]
    if window <= 0 or window >= length:
        return csum / (idx + 1)
    out = csum.copy()
    out[window:] -= csum[:-window]
    return out / np.minimum(idx + 1, window)


class MemoryObserver:
    """The memory observer (module docstring): ``posterior(trajectory) -> (T + 1, G)``,
    ``update(trajectory, true_goal)`` remembers the walk.

    Parameters
    ----------
    problem : Problem
        A grid problem.
    config : MemoryObserverConfig, optional

    Attributes
    ----------
    n_routes : int
        Routes remembered (pretraining and fed back).
    n_updates : int
        Walks fed back so far.
    info : dict
        Pretraining summary and held-out split (:func:`pretrain_memory`), saved with the memory.

    Raises
    ------
    InvalidProblemError
        A problem of another domain than the grid.

    Examples
    --------
    >>> from dpp.builtin_problems import builtin_problem
    >>> from planners import honest_path
    >>> p = builtin_problem("standard-49")
    >>> obs = MemoryObserver(p)
    >>> route = honest_path(p.with_true_goal(2))
    >>> obs.remember([route], [2])
    >>> int(obs.predict(route).argmax())
    2
    """

    family = "memory"
    FAMILIES = ("memory",)

    def __init__(self, problem: Problem, config: MemoryObserverConfig | None = None) -> None:
        domain = domain_of(problem)
        if domain.name != "grid":
            raise InvalidProblemError(f"the memory observer remembers grid cells; {problem.name or 'this problem'} is a "
                                      f"{domain.name} problem (use --observer lstm, gru or transformer there)")
        self.problem = problem
        self.config = config or MemoryObserverConfig()
        if not isinstance(self.config, MemoryObserverConfig):
            raise TrainingError(f"MemoryObserver takes a MemoryObserverConfig, got {type(self.config).__name__}")
        self.name = "memory"
        self._domain = domain
        self._prior = None  # AM's observer, built on first use
        g = problem.grid
        self._shape = (g.height, g.width)
        # D_r(s) cell-major, (cells, capacity): a walk's cells are rows, read contiguously
        self._dist = np.zeros((g.height * g.width, 0), np.float32)
        self._n = 0
        self._cells: list[np.ndarray] = []
        self._labels: list[int] = []
        self._weights: list[float] = []
        self._n_pretraining = 0
        self.n_updates = 0
        self.info: dict = {}

    # -- memory ------------------------------------------------------------------------------
    @property
    def n_routes(self) -> int:
        return self._n

    def remember(self, trajectories: Sequence[Trajectory], labels: Sequence[int],
                 weight: float | Sequence[float] = 1.0) -> None:
        """Remember routes with their goals, each with weight ``weight`` (one number, or one per route).

        Raises
        ------
        InvalidProblemError
            A label outside ``[0, G - 1]`` or a non-positive weight.
        InvalidTrajectoryError
            A walk that leaves the map or crosses an obstacle.
        """
        labels = [int(x) for x in labels]
        if len(labels) != len(trajectories):
            raise TrainingError(f"{len(trajectories)} routes but {len(labels)} goal labels")
        bad = sorted({x for x in labels if not 0 <= x < self.problem.n_goals})
        if bad:
            raise InvalidProblemError(f"goal labels must be indices in [0, {self.problem.n_goals - 1}], got {bad}")
        weights = np.broadcast_to(np.asarray(weight, np.float64), (len(labels),))
        if not np.all(np.isfinite(weights) & (weights > 0)):
            raise InvalidProblemError(f"a remembered route's weight must be a positive number, got {weight!r}")
        rows = [self._distance_row(t) for t in trajectories]
        if not rows:
            return
        need = self._n + len(rows)
        if need > self._dist.shape[1]:  # grow by doubling: an update copies the memory O(log R) times in all
            grown = np.zeros((self._dist.shape[0], max(need, 2 * self._dist.shape[1], 16)), np.float32)
            grown[:, : self._n] = self._dist[:, : self._n]
            self._dist = grown
        self._dist[:, self._n : need] = np.stack(rows, axis=1)
        self._n = need
        self._cells.extend(np.asarray(t.cells, np.int64).copy() for t in trajectories)
        self._labels.extend(labels)
        self._weights.extend(float(w) for w in weights)

    def _distance_row(self, trajectory: Trajectory) -> np.ndarray:
        self._domain.validate(self.problem, trajectory)
        off = np.ones(self._shape, dtype=bool)
        cells = np.asarray(trajectory.cells)
        off[cells[:, 1], cells[:, 0]] = False
        return distance_transform_edt(off).astype(np.float32).reshape(-1)

    def _flat(self, trajectory: Trajectory) -> np.ndarray:
        self._domain.validate(self.problem, trajectory)
        return trajectory.flat(self.problem.grid)

    # -- beliefs -----------------------------------------------------------------------------
    @property
    def prior(self):
        """The cost-based prior (AM's observer at ``config.prior_beta``)."""
        if self._prior is None:
            from .cost_based import AMObserver

            self._prior = AMObserver(self.problem, beta=self.config.prior_beta)
        return self._prior

    def _goal_matrix(self) -> np.ndarray:
        """``A[g, r] = w_r [g_r = g]``, shape (G, R)."""
        a = np.zeros((self.problem.n_goals, self._n))
        if self._n:
            a[np.asarray(self._labels), np.arange(self._n)] = np.asarray(self._weights)
        return a

    def soft_counts(self, trajectory: Trajectory, bandwidth: float | None = None, window: int | None = None) -> np.ndarray:
        """``N_g(i)`` after every prefix (module docstring), shape (T + 1, G).

        Parameters
        ----------
        trajectory : Trajectory
        bandwidth, window : optional
            Override the configuration's (the fit of :func:`pretrain_memory`).
        """
        h = float(self.config.bandwidth if bandwidth is None else bandwidth)
        w = int(self.config.window if window is None else window)
        flat = self._flat(trajectory)
        if not self._n:
            return np.zeros((flat.shape[0], self.problem.n_goals))
        d = self._dist[flat, : self._n]  # (T + 1, R)
        match = np.exp(-_windowed_mean(d, w) / h)
        return match @ self._goal_matrix().T

    def posterior(self, trajectory: Trajectory) -> np.ndarray:
        """P(g | cells 0..i) after every prefix ``i``, shape (T + 1, G), float64.

        Raises
        ------
        InvalidTrajectoryError
            A cell outside the map or blocked.
        """
        c = self.config
        return _pool(self.prior.posterior(trajectory), self.soft_counts(trajectory), c.pseudo_count, c.memory_weight)

    def posteriors(self, trajectories: Sequence[Trajectory], **_ignored) -> list[np.ndarray]:
        """:meth:`posterior` of many trajectories."""
        return [self.posterior(t) for t in trajectories]

    def predict(self, prefix: Trajectory) -> np.ndarray:
        """P(G | prefix) after the whole prefix, shape (G,)."""
        return self.posterior(prefix)[-1]

    def entropy(self, trajectory: Trajectory) -> np.ndarray:
        """Entropy (bits) of the posterior after every prefix, shape (T + 1,)."""
        return entropy_bits(self.posterior(trajectory))

    # -- online learning -----------------------------------------------------------------------
    def update(self, trajectory: Trajectory, true_goal: int) -> float:
        """Remember the walk with its true goal (weight ``config.feedback_weight``).

        Returns
        -------
        float
            The walk's mean per-prefix negative log-likelihood of ``true_goal`` before it was
            remembered (nats; the LSTM's update returns the same loss).

        Raises
        ------
        InvalidProblemError
            ``true_goal`` out of range.
        """
        g = int(true_goal)
        if not 0 <= g < self.problem.n_goals:
            raise InvalidProblemError(f"true_goal must be an index in [0, {self.problem.n_goals - 1}], got {true_goal!r}")
        loss = float(-np.log(np.maximum(self.posterior(trajectory)[:, g], _FLOOR)).mean())
        self.remember([trajectory], [g], self.config.feedback_weight)
        self.n_updates += 1
        return loss

    def with_config(self, **changes) -> "MemoryObserver":
        """A copy (same memory) with other parameters (:class:`MemoryObserverConfig` fields).

        ``rehearsal_ratio`` is accepted and ignored: the memory never forgets, so it has nothing to
        rehearse (the repeated game passes it to every learned observer).

        Raises
        ------
        TrainingError
            ``update_lr`` or ``update_steps`` (it takes no gradient steps: a fed-back walk's weight is
            ``feedback_weight``), or an unknown field.
        """
        changes = dict(changes)
        changes.pop("rehearsal_ratio", None)
        grads = sorted({"update_lr", "update_steps", "update_optimizer"} & set(changes))
        if grads:
            raise TrainingError(f"the memory observer takes no gradient steps ({', '.join(grads)}); it remembers every "
                                f"walk fed back, with weight feedback_weight")
        new = self.clone()
        new.config = MemoryObserverConfig.from_dict({**self.config.to_dict(), **changes})
        new._prior = None
        return new

    def clone(self) -> "MemoryObserver":
        """An independent copy (the problem and the prior are shared)."""
        shared = (self.problem, self._prior)
        return copy.deepcopy(self, {id(o): o for o in shared if o is not None})

    # -- identity by content --------------------------------------------------------------------
    def _store_arrays(self, start: int = 0, stop: int | None = None) -> dict[str, np.ndarray]:
        cells = self._cells[start:stop]
        return {
            "cells": np.concatenate(cells).astype(np.int32) if cells else np.zeros((0, 2), np.int32),
            "lengths": np.asarray([c.shape[0] for c in cells], np.int64),
            "labels": np.asarray(self._labels[start:stop], np.int64),
            "weights": np.asarray(self._weights[start:stop], np.float64),
        }

    def weights_sha256(self) -> str:
        """SHA-256 of what the observer's beliefs are made of now: the remembered routes (cells, goals,
        weights) and its parameters (:func:`dpp.fileio.arrays_sha256`).  Equal hashes, equal posteriors."""
        c = self.config
        params = np.asarray([c.bandwidth, c.window, c.pseudo_count, c.memory_weight, c.feedback_weight, c.prior_beta],
                            np.float64)
        return arrays_sha256({**self._store_arrays(), "parameters": params})

    def pretraining_data_sha256(self) -> str | None:
        """SHA-256 of the pretraining routes and the recorded held-out split; None when it has neither."""
        arrays = {f"train.{k}": v for k, v in self._store_arrays(0, self._n_pretraining).items()} if self._n_pretraining else {}
        held = self.info.get("heldout") if isinstance(self.info, dict) else None
        if held:
            walks = held.get("cells", [])
            arrays["heldout.points"] = np.concatenate([np.asarray(w).reshape(-1) for w in walks]) if walks else np.zeros(0)
            arrays["heldout.lengths"] = np.asarray([len(w) for w in walks], np.int64)
            arrays["heldout.labels"] = np.asarray(held.get("labels", []), np.int64)
        return arrays_sha256(arrays) if arrays else None

    # -- persistence -----------------------------------------------------------------------------
    def save(self, path: str | os.PathLike) -> None:
        """Write the memory, parameters and problem identity to one observer file (the network
        observers' format, family ``memory``; loads with ``torch.load(weights_only=True)``)."""
        import torch

        from dpp.fileio import torch_save_atomic

        from .lstm_files import fitted_observer_payload

        memory = {k: torch.from_numpy(np.ascontiguousarray(v)) for k, v in self._store_arrays().items()}
        torch_save_atomic(fitted_observer_payload(self, memory=memory), path)

    @classmethod
    def load(cls, path: str | os.PathLike, problem: Problem) -> "MemoryObserver":
        """Load a memory observer saved by :meth:`save` for ``problem`` (same map and goals).

        Raises
        ------
        ObserverFileError
            Missing, unreadable or corrupt file, another family, or an observer of another map or goals.
        """
        from .lstm_files import load_fitted_observer

        def restore(obs: "MemoryObserver", payload: dict) -> None:
            mem = {k: v.numpy() for k, v in payload["memory"].items()}
            lengths = mem["lengths"].tolist()
            if sum(lengths) != mem["cells"].shape[0] or not len(lengths) == len(mem["labels"]) == len(mem["weights"]):
                raise ObserverFileError(f"{path}: the remembered routes are inconsistent (corrupt file)")
            cuts = np.cumsum([0] + lengths)
            routes = [Trajectory.from_cells(mem["cells"][a:b]) for a, b in zip(cuts[:-1], cuts[1:])]
            obs.remember(routes, mem["labels"].tolist(), mem["weights"].tolist())

        return load_fitted_observer(cls, MemoryObserverConfig, path, problem, restore, "memory observer")

    def __repr__(self) -> str:
        c = self.config
        return (f"MemoryObserver(problem={self.problem.name!r}, routes={self._n}, bandwidth={c.bandwidth:g}, "
                f"window={c.window}, pseudo_count={c.pseudo_count:g}, memory_weight={c.memory_weight:g}, "
                f"updates={self.n_updates})")


# -- pretraining ---------------------------------------------------------------------------------
@dataclass
class MemoryPretrainReport:
    """What :func:`pretrain_memory` did.

    Attributes
    ----------
    accuracy : dict
        ``{fraction: {"learned": acc, "cost_based": acc}}`` on the held-out split (fitted parameters).
    fitted : dict
        The chosen ``bandwidth``, ``window``, ``pseudo_count``, ``memory_weight``.
    heldout_loss : float
        Mean per-prefix NLL (nats) of the held-out goals at the fitted parameters.
    grid : list of dict
        Every grid point with its held-out loss.
    seconds : dict
        ``{"data": s, "training": s}`` (training: remembering and fitting).
    n_train, n_heldout : int
    """

    accuracy: dict
    fitted: dict
    heldout_loss: float
    grid: list
    seconds: dict
    n_train: int
    n_heldout: int
    cost_observer: str = "am"

    def table(self, title: str = "") -> str:
        from .pretrain import format_accuracy_table

        return format_accuracy_table(self.accuracy, title)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["accuracy"] = {str(f): v for f, v in self.accuracy.items()}
        return d


def _heldout_loss(counts: np.ndarray, log_prior: np.ndarray, labels: np.ndarray, weights: np.ndarray,
                  kappa: float, gamma: float) -> float:
    """Mean over walks of the mean per-prefix NLL of the labels; all prefixes stacked: (P, G) arrays,
    ``labels`` (P,) and ``weights`` (P,) = 1 / (T + 1) / n_walks."""
    z = log_prior + gamma * np.log(counts + kappa)
    z -= z.max(axis=1, keepdims=True)
    logp = z[np.arange(z.shape[0]), labels] - np.log(np.exp(z).sum(axis=1))
    return float(-(weights * np.maximum(logp, math.log(_FLOOR))).sum())


def pretrain_memory(problem: Problem, config: MemoryObserverConfig | None = None, data_config=None, data=None,
                    grid: dict | None = None) -> tuple[MemoryObserver, MemoryPretrainReport]:
    """The memory observer's recipe: remember the training split of the pretraining walks, then fit the
    bandwidth, window, pseudo-count and memory weight on the held-out split (module docstring).

    Parameters
    ----------
    problem : Problem
    config : MemoryObserverConfig, optional
        ``feedback_weight``, ``prior_beta`` and ``seed`` are kept; the fitted fields are replaced.
    data_config : observers.pretrain.DataConfig, optional
        The walks (:func:`observers.pretrain.generate_pretraining_data`; ignored when ``data`` is given).
    data : (TrajectorySet, TrajectorySet), optional
        Ready-made (train, held-out) sets.
    grid : dict, optional
        Values to try per fitted field (:data:`FITTED`; default :data:`FIT_GRID`); a field left out
        keeps the configuration's value.

    Returns
    -------
    (MemoryObserver, MemoryPretrainReport)

    Examples
    --------
    >>> from dpp.builtin_problems import builtin_problem
    >>> from observers.pretrain import DataConfig
    >>> obs, report = pretrain_memory(builtin_problem("standard-49"), data_config=DataConfig(n_honest=2, n_noisy=2, n_varied=2))
    >>> sorted(report.fitted), obs.n_routes == report.n_train
    (['bandwidth', 'memory_weight', 'pseudo_count', 'window'], True)
    """
    from .pretrain import ACCURACY_FRACTIONS, DataConfig, _cells_record, accuracy_at_fractions, generate_pretraining_data

    t0 = time.perf_counter()
    config = config or MemoryObserverConfig()
    given = data is not None
    if data is None:
        data = generate_pretraining_data(problem, data_config)
    train, held = data
    if len(train) == 0 or len(held) == 0:
        raise TrainingError("pretraining needs a non-empty training and held-out split")
    obs = MemoryObserver(problem, config)
    priors = [obs.prior.posterior(t) for t in held.trajectories]
    t_data = time.perf_counter() - t0
    t1 = time.perf_counter()
    obs.remember(train.trajectories, train.labels)
    obs._n_pretraining = obs.n_routes
    spec = {k: tuple((grid or FIT_GRID).get(k, (getattr(config, k),))) for k in FITTED}
    labels = np.asarray(held.labels)
    with np.errstate(divide="ignore"):
        log_prior = np.log(np.concatenate(priors))
    stacked = np.concatenate([np.full(p.shape[0], g) for p, g in zip(priors, labels)])
    weights = np.concatenate([np.full(p.shape[0], 1.0 / p.shape[0] / len(priors)) for p in priors])
    points = []
    for h in spec["bandwidth"]:
        for w in spec["window"]:
            counts = np.concatenate([obs.soft_counts(t, h, int(w)) for t in held.trajectories])
            for kappa in spec["pseudo_count"]:
                for gamma in spec["memory_weight"]:
                    points.append({"bandwidth": float(h), "window": int(w), "pseudo_count": float(kappa),
                                   "memory_weight": float(gamma),
                                   "heldout_loss": _heldout_loss(counts, log_prior, stacked, weights, float(kappa),
                                                                 float(gamma))})
    best = min(points, key=lambda p: p["heldout_loss"])  # first of equals: the grid's order
    fitted = {k: best[k] for k in FITTED}
    obs.config = replace(config, **fitted)
    t_fit = time.perf_counter() - t1
    posts = obs.posteriors(held.trajectories)
    acc = accuracy_at_fractions(posts, labels)
    cost = accuracy_at_fractions(priors, labels)  # the prior itself: what the memory adds to it
    report = MemoryPretrainReport(
        accuracy={f: {"learned": acc[f], "cost_based": cost[f]} for f in ACCURACY_FRACTIONS},
        fitted=fitted, heldout_loss=best["heldout_loss"], grid=points,
        seconds={"data": t_data, "training": t_fit}, n_train=len(train), n_heldout=len(held))
    obs.info = {
        "pretrain": report.to_dict(),
        "data_config": None if given else asdict(data_config or DataConfig()),
        "heldout": _cells_record(held),
    }
    return obs, report
