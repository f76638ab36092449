"""The learned observer of RDPP: a two-layer LSTM goal recogniser with an online update operator.

``LSTMObserverConfig(cell="gru")`` makes the same observer with a GRU in place of the LSTM (the observer
family ``gru``: same features, head, pretraining, update operator and file); :class:`LSTMObserver` is
also the machinery the transformer observer (:mod:`observers.transformer`) builds on.

The observer maps an observed trajectory prefix ``s_0 .. s_i`` to P(G | prefix; φ) over the problem's
candidate goals.  One causal forward pass over the per-step features of a trajectory gives the
prediction after *every* prefix at once (shape (T + 1, G)): row ``i`` depends on cells ``0..i`` only.

Per-step features (row ``i``, cell ``s_i``), chosen by :attr:`LSTMObserverConfig.features`:

``cell``      normalised ``(x, y)`` of ``s_i`` in [-1, 1] (2 numbers);
``move``      one-hot of the move into ``s_i`` (8; all zero in row 0);
``offsets``   ``(g - s_i) / S`` for every candidate goal g, S = max(width, height) - 1 (2G);
``distance``  octile distance from ``s_i`` to every goal / S (G);
``progress``  octile-distance decrease towards every goal over the last move / the move's cost, in [-1, 1]
              (G; 0 in row 0): a geometric, map-agnostic proxy for the Q-difference;
``costs``     true cost-to-go to every goal / the largest finite cost-to-go (G).  Off by default: it hands
              the network the cost-based observers' own inputs;
``edges``     graphs only: the Q-difference of every out-edge of ``s_i`` for every goal, padded to the
              graph's largest out-degree, with the mask of the slots that hold an edge
              (:mod:`planners.graph.features`).  A domain refuses the groups it does not offer
              (:attr:`dpp.domain.Domain.feature_groups`).

The network (:class:`observers.lstm_net.GoalScoringLSTM`) scores each candidate goal from the top LSTM
state and the goal's own features; a softmax over the goals gives the posterior.

On a continuous problem (:class:`~dpp.continuous.ContinuousProblem`) the observer reads
:class:`~dpp.continuous.PointTrajectory` walks and the same groups measured in the plane
(:mod:`planners.continuous.features`: ``move`` is the step vector, distances are Euclidean); its file
stores the rehearsal walks as points and the step length in place of the diagonal cost.  On a graph
problem (:class:`~dpp.graphs.GraphProblem`) it reads :class:`~dpp.graphs.GraphTrajectory` walks and the
groups measured with the nodes' coordinates and cost-to-go (:mod:`planners.graph.features`: ``progress``
is the cost-to-go's decrease there), and its file stores node indices and names the graph by its
edges, weights and coordinates.

Online learning (the paper's update operator, ``φ^(k+1) = U(φ^(k), τ^(k), G*)``) is :meth:`LSTMObserver.update`:
``update_steps`` gradient steps at learning rate ``update_lr`` on the mean negative log-likelihood of G*
over the prefixes of the full trajectory, optionally mixed with a rehearsal batch of pretraining
trajectories (see :meth:`LSTMObserver.update` for why rehearsal matters).
"""

from __future__ import annotations

import copy
import math
import os
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Sequence

import numpy as np
import torch
from torch import nn

from dpp.domain import domain_of
from dpp.errors import InvalidProblemError, ObserverFileError, TrainingError
from dpp.fileio import arrays_sha256, plain_rng_state, restore_rng_state, to_plain, torch_save_atomic
from dpp.problem import Problem
from dpp.trajectory import Trajectory

from .lstm_files import (FILE_FORMAT, FILE_VERSION, check_family, check_trained_for, map_fingerprint, problem_record,
                         read_observer_file)
from .lstm_net import RECURRENT_CELLS, GoalScoringLSTM, batch_nll, pad_sequences

__all__ = [
    "FEATURE_GROUPS",
    "FILE_FORMAT",
    "FILE_VERSION",
    "LSTMObserverConfig",
    "LSTMObserver",
    "GoalScoringLSTM",
    "check_family",
    "trajectory_features",
    "n_step_features",
    "batch_nll",
    "map_fingerprint",
]

#: The per-step feature groups the observer understands (see the module docstring).
FEATURE_GROUPS: tuple[str, ...] = ("cell", "move", "offsets", "distance", "progress", "costs", "edges")


@dataclass(frozen=True)
class LSTMObserverConfig:
    """Architecture and online-update settings of an :class:`LSTMObserver`.

    Parameters
    ----------
    hidden : int
        LSTM hidden size (per layer).
    layers : int
        Number of stacked LSTM layers (2 in the paper).
    head_hidden : int
        Width of the goal-scoring head.
    features : tuple of str
        Per-step feature groups, a subset of :data:`FEATURE_GROUPS` containing ``"cell"`` and ``"move"``.
    update_steps : int
        Gradient steps per online update (``>= 1``).
    update_lr : float
        Online learning rate η.
    update_optimizer : {"adam", "sgd"}
        ``"sgd"`` is the paper's literal ``φ − η ∇L``; ``"adam"`` keeps its moment estimates across updates.
    rehearsal_ratio : float
        Pretraining trajectories mixed into every online step per online trajectory (``round(ratio)``
        of them; 0 is the paper's literal protocol).
    clip_norm : float
        Gradient-norm clip of every step (0 disables it).
    seed : int
        Seeds the initial weights and the rehearsal sampling.
    cell : {"lstm", "gru"}
        The recurrent cell (:data:`observers.lstm_net.RECURRENT_CELLS`); ``"gru"`` is the observer family
        ``gru``.  Left out of :meth:`to_dict` at ``"lstm"``, so an LSTM's record (and cache key) is the
        one from before the setting existed.
    """

    hidden: int = 64
    layers: int = 2
    head_hidden: int = 32
    features: tuple[str, ...] = ("cell", "move", "offsets", "distance", "progress")
    update_steps: int = 1
    update_lr: float = 1e-3
    update_optimizer: str = "adam"
    rehearsal_ratio: float = 0.0
    clip_norm: float = 1.0
    seed: int = 0
    cell: str = "lstm"

    def __post_init__(self) -> None:
        object.__setattr__(self, "features", tuple(str(f) for f in self.features))
        if self.cell not in RECURRENT_CELLS:
            raise TrainingError(f"LSTMObserverConfig.cell must be one of {', '.join(RECURRENT_CELLS)}, got {self.cell!r}")
        for name in ("hidden", "layers", "head_hidden", "update_steps"):
            v = getattr(self, name)
            if not isinstance(v, (int, np.integer)) or v < 1:
                raise TrainingError(f"LSTMObserverConfig.{name} must be a positive integer, got {v!r}")
        unknown = [f for f in self.features if f not in FEATURE_GROUPS]
        if unknown:
            raise TrainingError(f"unknown feature groups {unknown}; choose from {', '.join(FEATURE_GROUPS)}")
        if "cell" not in self.features or "move" not in self.features or len(set(self.features)) != len(self.features):
            raise TrainingError(f"features must contain 'cell' and 'move' once each, got {self.features}")
        if self.update_optimizer not in ("adam", "sgd"):
            raise TrainingError(f"update_optimizer must be 'adam' or 'sgd', got {self.update_optimizer!r}")
        for name in ("update_lr", "rehearsal_ratio", "clip_norm"):
            v = float(getattr(self, name))
            if not math.isfinite(v) or v < 0 or (name == "update_lr" and v == 0):
                raise TrainingError(f"LSTMObserverConfig.{name} must be a finite number >= 0 (> 0 for the lr), got {v!r}")

    def to_dict(self) -> dict:
        d = asdict(self)
        d["features"] = list(self.features)
        if d["cell"] == "lstm":
            del d["cell"]  # the record of an LSTM from before the setting existed
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "LSTMObserverConfig":
        names = {f.name for f in fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise TrainingError(f"unknown {cls.__name__} fields {sorted(unknown)}")
        d = dict(d)
        if "features" in d:
            d["features"] = tuple(d["features"])
        return cls(**d)


# -- features ------------------------------------------------------------------------------------
def trajectory_features(
    problem: Problem, trajectory: Trajectory, features: Sequence[str] = LSTMObserverConfig.features, _tables=None
) -> tuple[np.ndarray, np.ndarray]:
    """Per-step and per-goal features of a trajectory (:meth:`dpp.domain.Domain.observer_features`).

    Parameters
    ----------
    problem : Problem
        Gives the map size and the candidate goals.
    trajectory : Trajectory
        T steps, T + 1 positions (a walk of the problem's domain).
    features : sequence of str
        Feature groups (see the module docstring), in any order; the output follows
        :data:`FEATURE_GROUPS` order.

    Returns
    -------
    step : ndarray of float32, shape (T + 1, F)
        Row ``i`` depends only on positions ``0..i``.
    goal : ndarray of float32, shape (T + 1, G, 5)
        Per goal: normalised goal position (2), offset from the position (2), distance (1).

    Raises
    ------
    InvalidTrajectoryError
        A position outside the map or blocked.
    """
    domain = domain_of(problem)
    _check_offered(domain, features)
    tables = _tables or domain.observer_tables(problem, "costs" in features)
    return domain.observer_features(problem, trajectory, features, tables)


def _check_offered(domain, features: Sequence[str]) -> None:
    """Refuse feature groups that ``domain`` does not measure (e.g. ``edges`` off graphs), by name."""
    missing = [f for f in features if f not in domain.feature_groups]
    if missing:
        raise TrainingError(f"the feature groups {missing} are not offered in the {domain.name} domain; choose from "
                            f"{', '.join(domain.feature_groups)}")


def n_step_features(features: Sequence[str], n_goals: int, problem=None) -> int:
    """Width F of the per-step feature rows (of ``problem``'s domain; default a grid problem's)."""
    from planners.domains import GridDomain

    if problem is None:
        return GridDomain().observer_step_width(features, n_goals)
    domain = domain_of(problem)
    _check_offered(domain, features)
    return domain.observer_width(problem, features, domain.observer_tables(problem, "costs" in features))


# -- the observer --------------------------------------------------------------------------------
class LSTMObserver:
    """The learned observer: P(G | prefix; φ) from a two-layer LSTM, updated online by gradient steps.

    Implements :class:`observers.base.GoalObserver`.

    Parameters
    ----------
    problem : Problem
        The map and candidate goals (the true goal index is not used by the model).
    config : LSTMObserverConfig, optional
        Architecture and update settings (defaults: hidden 64, 2 layers).

    Attributes
    ----------
    net : GoalScoringLSTM
        The torch module (CPU, float32).
    optimizer : torch.optim.Adam or torch.optim.SGD
        The online-update optimiser (``config.update_optimizer``), built on first use: building a
        ``torch.optim`` optimiser imports ``torch._dynamo`` (seconds: ``benchmarks/README.md``), which
        an observer that only predicts (``observer check``, a frozen copy) never needs.  A loaded
        optimiser state waits for it.
    n_updates : int
        Online updates applied so far.
    info : dict
        Free-form facts (pretraining summary, ...), saved with the weights.

    Examples
    --------
    >>> from dpp.builtin_problems import builtin_problem
    >>> from planners import honest_path
    >>> p = builtin_problem("standard-49")
    >>> obs = LSTMObserver(p, LSTMObserverConfig(hidden=16))
    >>> obs.posterior(honest_path(p)).shape[1] == p.n_goals
    True
    """

    #: The configuration class, and the configuration fields that fix the network (a trained observer
    #: cannot change them: :meth:`with_config`).
    config_class = LSTMObserverConfig
    ARCH_FIELDS = frozenset({"hidden", "layers", "head_hidden", "features", "cell"})
    #: The families whose files :meth:`load` reads (a file without a family is an LSTM's).
    FAMILIES: tuple[str, ...] = RECURRENT_CELLS

    def __init__(self, problem: Problem, config: LSTMObserverConfig | None = None) -> None:
        self.problem = problem
        self.config = config or self.config_class()
        if not isinstance(self.config, self.config_class):
            raise TrainingError(f"{type(self).__name__} takes a {self.config_class.__name__}, got "
                                f"{type(self.config).__name__}")
        self.name = self.family
        self._domain = domain_of(problem)
        _check_offered(self._domain, self.config.features)
        self._tables = self._domain.observer_tables(problem, "costs" in self.config.features)
        c = self.config
        width = self._domain.observer_width(problem, c.features, self._tables)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(c.seed)
            self.net = self._build_net(width)
        self.net.eval()
        self._optimizer: torch.optim.Optimizer | None = None
        self._optimizer_state: dict | None = None  # a loaded state, for the optimiser when it is built
        self.n_updates = 0
        self.info: dict = {}
        self._rng = np.random.default_rng(c.seed)
        self._rehearsal: tuple[tuple[np.ndarray, np.ndarray], ...] = ()  # (step, goal) features
        self._rehearsal_labels = np.empty(0, dtype=np.int64)
        self._rehearsal_cells: tuple[np.ndarray, ...] = ()

    # -- construction helpers ------------------------------------------------------------------
    @property
    def family(self) -> str:
        """The observer family: ``"lstm"`` or ``"gru"`` (``config.cell``); saved with the file."""
        return self.config.cell

    def _build_net(self, width: int) -> nn.Module:
        """The network for per-step rows of ``width`` numbers (called under the configuration's seed)."""
        c = self.config
        return GoalScoringLSTM(width, self.problem.n_goals, c.hidden, c.layers, c.head_hidden, c.cell)

    def _make_optimizer(self) -> torch.optim.Optimizer:
        if self.config.update_optimizer == "sgd":
            return torch.optim.SGD(self.net.parameters(), lr=self.config.update_lr)
        return torch.optim.Adam(self.net.parameters(), lr=self.config.update_lr)

    @property
    def optimizer(self) -> torch.optim.Optimizer:
        """The online-update optimiser, built (with a loaded state, if any) on first use."""
        if self._optimizer is None:
            self._optimizer = self._make_optimizer()
            if self._optimizer_state:
                self._optimizer.load_state_dict(self._optimizer_state)
            self._optimizer_state = None
        return self._optimizer

    @optimizer.setter
    def optimizer(self, optimizer: torch.optim.Optimizer | None) -> None:
        self._optimizer, self._optimizer_state = optimizer, None

    def _optimizer_state_dict(self) -> dict:
        """The optimiser's state dict (torch's format), without building an optimiser that was never used."""
        if self._optimizer is not None:
            return self._optimizer.state_dict()
        return self._optimizer_state or {}

    def _check_optimizer_state(self, state: dict) -> None:
        """Raise ValueError unless ``state`` is an optimiser state dict of this network (shapes included)."""
        params = list(self.net.parameters())
        groups = state["param_groups"]
        if [i for g in groups for i in g["params"]] != list(range(len(params))):
            raise ValueError(f"its parameter groups name {sum(len(g['params']) for g in groups)} parameters, "
                             f"the network has {len(params)}")
        for i, entry in state["state"].items():
            for key, value in entry.items():
                if isinstance(value, torch.Tensor) and value.ndim and value.shape != params[int(i)].shape:
                    raise ValueError(f"{key} of parameter {i} has shape {tuple(value.shape)}, the parameter "
                                     f"{tuple(params[int(i)].shape)}")

    def with_config(self, **changes) -> "LSTMObserver":
        """A copy with other online-update settings (same weights; architecture fields cannot change).

        Raises
        ------
        TrainingError
            If a change touches the architecture (hidden, layers, head_hidden, features).
        """
        arch = self.ARCH_FIELDS & set(changes)
        if arch:
            raise TrainingError(f"cannot change architecture fields {sorted(arch)} of a trained observer")
        new = self.clone()
        new.config = self.config_class.from_dict({**self.config.to_dict(), **changes})
        new.optimizer = None  # a fresh optimiser with the new settings (built on first use)
        new._rng = np.random.default_rng(new.config.seed)
        return new

    # -- features and forward ------------------------------------------------------------------
    def features(self, trajectory: Trajectory) -> tuple[np.ndarray, np.ndarray]:
        """Per-step (T + 1, F) and per-goal (T + 1, G, 5) features of a trajectory (float32)."""
        return trajectory_features(self.problem, trajectory, self.config.features, self._tables)

    def logits_batch(self, feats: Sequence[tuple[np.ndarray, np.ndarray]]) -> torch.Tensor:
        """Goal logits of a batch of featurised trajectories, padded: (B, max T + 1, G) (with grad)."""
        return self.net(pad_sequences([f[0] for f in feats]), pad_sequences([f[1] for f in feats]))

    def posterior(self, trajectory: Trajectory) -> np.ndarray:
        """P(g | cells 0..i) after every prefix ``i``, shape (T + 1, G), float64 (one forward pass).

        Raises
        ------
        InvalidTrajectoryError
            A cell outside the map or blocked.
        """
        step, goal = self.features(trajectory)
        with torch.inference_mode():
            logits = self.net(torch.from_numpy(step)[None], torch.from_numpy(goal)[None])[0]
        z = logits.double().numpy()
        z = z - z.max(axis=1, keepdims=True)
        e = np.exp(z)
        return e / e.sum(axis=1, keepdims=True)

    def posteriors(self, trajectories: Sequence[Trajectory], batch_size: int = 256) -> list[np.ndarray]:
        """:meth:`posterior` of many trajectories, batched (same numbers, fewer forward passes)."""
        out: list[np.ndarray] = []
        for i in range(0, len(trajectories), batch_size):
            chunk = trajectories[i : i + batch_size]
            feats = [self.features(t) for t in chunk]
            with torch.inference_mode():
                p = torch.softmax(self.logits_batch(feats).double(), dim=-1).numpy()
            out.extend(p[j, : len(t) + 1].copy() for j, t in enumerate(chunk))
        return out

    def predict(self, prefix: Trajectory) -> np.ndarray:
        """P(G | prefix) after the whole prefix, shape (G,)."""
        return self.posterior(prefix)[-1]

    def entropy(self, trajectory: Trajectory) -> np.ndarray:
        """Entropy (bits) of the posterior after every prefix, shape (T + 1,)."""
        from .base import entropy_bits

        return entropy_bits(self.posterior(trajectory))

    # -- rehearsal ---------------------------------------------------------------------------
    def set_rehearsal(self, trajectories: Sequence[Trajectory], labels: Sequence[int]) -> None:
        """Keep trajectories (normally the pretraining split) for rehearsal during online updates."""
        labels = np.asarray(labels, dtype=np.int64)
        if len(trajectories) != labels.shape[0]:
            raise TrainingError(f"{len(trajectories)} rehearsal trajectories but {labels.shape[0]} labels")
        self._check_goal_labels(labels)
        feats = [self.features(t) for t in trajectories]
        for a, b in feats:
            a.setflags(write=False)
            b.setflags(write=False)
        labels = labels.copy()
        labels.setflags(write=False)
        # immutable: replaced, never mutated, so clones share the store instead of copying it
        self._rehearsal_cells = tuple(self._path_array(t) for t in trajectories)
        self._rehearsal = tuple(feats)
        self._rehearsal_labels = labels

    @property
    def n_rehearsal(self) -> int:
        """Number of stored rehearsal trajectories."""
        return len(self._rehearsal)

    def rehearsal_trajectories(self) -> tuple[list[Trajectory], np.ndarray]:
        """The stored rehearsal trajectories and their labels."""
        return [self._path_from_array(c) for c in self._rehearsal_cells], self._rehearsal_labels.copy()

    def _path_array(self, trajectory) -> np.ndarray:
        """A walk's vertices as stored: int cells (grid), float points (continuous) or node indices (graph)."""
        return np.asarray(trajectory.vertices)

    def _path_from_array(self, array: np.ndarray):
        return self._domain.trajectory_type.from_vertices(array)

    def _check_goal_labels(self, labels: np.ndarray) -> None:
        g = self.problem.n_goals
        if labels.size and (labels.min() < 0 or labels.max() >= g):
            raise InvalidProblemError(f"goal labels must be indices in [0, {g - 1}], got {sorted(set(labels.tolist()))}")

    # -- online learning ---------------------------------------------------------------------
    def update(self, trajectory: Trajectory, true_goal: int) -> float:
        """The update operator U(φ, τ, G*): learn from a full trajectory and its true goal, in place.

        Takes ``config.update_steps`` gradient steps (optimiser ``config.update_optimizer``, learning
        rate ``config.update_lr``) on the mean negative log-likelihood of ``true_goal`` over the prefixes
        ``τ_{0:i}``, ``i = 0..T``, of the trajectory (the paper's ``L_O(φ) = −log P(G* | τ; φ)`` applied to
        every prefix, since the observer is queried on prefixes).  With ``config.rehearsal_ratio = r > 0``
        every step's batch also holds ``round(r)`` trajectories drawn from the rehearsal store
        (:meth:`set_rehearsal`) with their own labels, and the loss is the batch mean.

        Why rehearsal matters: in RDPP the true goal never changes, so every online example carries the
        same label.  Without rehearsal the loss is minimised by answering G* whatever the trajectory,
        and repeated updates drive the observer towards that constant answer: P(G*) rises on every path,
        honest paths to the other goals included (catastrophic forgetting of goal recognition).
        Rehearsal keeps the other goals' evidence in the loss, so the observer has to learn *which*
        trajectories lead to G*.

        Parameters
        ----------
        trajectory : Trajectory
            The agent's complete trajectory τ.
        true_goal : int
            Index of G* among the problem's goals.

        Returns
        -------
        float
            The loss of τ (with its rehearsal batch) before the update, i.e. at φ^(k).

        Raises
        ------
        InvalidProblemError
            ``true_goal`` out of range.
        InvalidTrajectoryError
            A cell outside the map or blocked.
        TrainingError
            Rehearsal asked for but no rehearsal trajectories stored, or a non-finite loss.
        """
        g = int(true_goal)
        if not 0 <= g < self.problem.n_goals:
            raise InvalidProblemError(f"true_goal must be an index in [0, {self.problem.n_goals - 1}], got {true_goal!r}")
        online = self.features(trajectory)
        n_r = int(round(self.config.rehearsal_ratio))
        if n_r > 0 and not self._rehearsal:
            raise TrainingError(
                "rehearsal_ratio > 0 but the observer stores no rehearsal trajectories; pretrain it with "
                "observers.pretrain.pretrain or call set_rehearsal(...)"
            )
        first_loss = math.nan
        self.net.train()
        try:
            for k in range(self.config.update_steps):
                feats = [online]
                labels = [g]
                if n_r > 0:
                    idx = self._rng.integers(0, len(self._rehearsal), size=n_r)
                    feats += [self._rehearsal[i] for i in idx]
                    labels += [int(self._rehearsal_labels[i]) for i in idx]
                lengths = torch.tensor([f[0].shape[0] for f in feats])
                loss = batch_nll(self.logits_batch(feats), lengths, torch.tensor(labels))
                if not torch.isfinite(loss):
                    raise TrainingError(f"online update produced a non-finite loss ({loss.item()}); lower update_lr")
                if k == 0:
                    first_loss = float(loss.item())
                self.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                if self.config.clip_norm > 0:
                    nn.utils.clip_grad_norm_(self.net.parameters(), self.config.clip_norm)
                self.optimizer.step()
        finally:
            self.net.eval()
        self.n_updates += 1
        return first_loss

    def clone(self) -> "LSTMObserver":
        """An independent deep copy (weights, optimiser state, rehearsal sampler).

        The problem and the (immutable) rehearsal store are shared, not copied.
        """
        shared = (self.problem, self._tables, self._rehearsal, self._rehearsal_cells, self._rehearsal_labels)
        return copy.deepcopy(self, {id(o): o for o in shared})

    # -- persistence -------------------------------------------------------------------------
    # -- identity by content ---------------------------------------------------------------------
    def weights_sha256(self) -> str:
        """SHA-256 (64 hex digits) of the network's weights now: every ``state_dict`` tensor in sorted key
        order, by dtype, shape and little-endian bytes (:func:`dpp.fileio.arrays_sha256`; not the bytes
        of ``torch.save``, which vary with the file).

        Two observers with equal hashes compute the same posteriors (on the same torch kernels); the
        cache key (:func:`observers.cache.observer_cache_key`) only says they were pretrained from one
        configuration, and the same configuration gives other weights on another CPU or torch
        (docs/reproducibility.md).  Run headers record the hash of the pretrained weights before the
        first episode as ``observer_weights_sha256`` (the observer is fine-tuned during a run).
        """
        return arrays_sha256({k: v.detach().cpu().numpy() for k, v in self.net.state_dict().items()})

    def pretraining_data_sha256(self) -> str | None:
        """SHA-256 of the observer's pretraining data: the rehearsal store (the training split, its walks
        and goal labels) and the held-out split recorded in :attr:`info` by
        :func:`observers.pretrain.pretrain`; None when it holds neither (an untrained observer).
        Recorded as ``observer_data_sha256`` beside :meth:`weights_sha256`."""
        arrays: dict[str, np.ndarray] = {}
        cells = self._rehearsal_cells
        if cells:
            arrays["train.points"] = np.concatenate(cells)
            arrays["train.lengths"] = np.asarray([c.shape[0] for c in cells], np.int64)
            arrays["train.labels"] = np.asarray(self._rehearsal_labels, np.int64)
        held = self.info.get("heldout") if isinstance(self.info, dict) else None
        if held:
            walks = held.get(self._domain.trajectory_type.RECORD_KEY, [])  # as observers.pretrain recorded it
            arrays["heldout.points"] = np.concatenate([np.asarray(w).reshape(-1) for w in walks]) if walks else np.zeros(0)
            arrays["heldout.lengths"] = np.asarray([len(w) for w in walks], np.int64)
            arrays["heldout.labels"] = np.asarray(held.get("labels", []), np.int64)
            arrays["heldout.kinds"] = np.asarray([str(k) for k in held.get("kinds", [])], dtype="U")
        return arrays_sha256(arrays) if arrays else None

    def _problem_record(self) -> dict:
        return problem_record(self)

    def save(self, path: str | os.PathLike) -> None:
        """Write weights, configuration, optimiser state, rehearsal store and problem identity to one file.

        The file loads with ``torch.load(path, weights_only=True)`` (tensors and plain containers only).
        """
        cells = self._rehearsal_cells
        lengths = [c.shape[0] for c in cells]
        payload = {
            "format": FILE_FORMAT,
            "version": FILE_VERSION,
            "family": self.family,
            "config": self.config.to_dict(),
            "problem": self._problem_record(),
            "state_dict": {k: v.detach().clone() for k, v in self.net.state_dict().items()},
            "optimizer": self._optimizer_state_dict(),
            "n_updates": int(self.n_updates),
            "rng_state": plain_rng_state(self._rng.bit_generator.state),
            "info": to_plain(self.info),
            "rehearsal": {
                self._domain.trajectory_type.RECORD_KEY: torch.from_numpy(
                    np.concatenate(cells).astype(self._domain.trajectory_type.STORE_DTYPE) if cells
                    else np.zeros((0, *self._domain.vertex_shape), self._domain.trajectory_type.STORE_DTYPE)),
                "lengths": torch.tensor(lengths, dtype=torch.int64),
                "labels": torch.from_numpy(self._rehearsal_labels.astype(np.int64)),
            },
        }
        torch_save_atomic(payload, path)

    @classmethod
    def load(cls, path: str | os.PathLike, problem: Problem) -> "LSTMObserver":
        """Load an observer saved by :meth:`save` for ``problem`` (same map and candidate goals).

        Raises
        ------
        ObserverFileError
            Missing or unreadable file, not an observer file, another format version, or an observer
            trained on another map (its terrain is fingerprinted, so a map of the same size with other
            obstacles is refused), another goal set, or another diagonal cost (its octile-distance
            features depend on it); the message says which (the file checks:
            :mod:`observers.lstm_files`).
        """
        path = Path(path)
        payload = read_observer_file(path)
        try:
            check_family(path, payload, cls.FAMILIES)
            rec = payload["problem"]
            check_trained_for(path, rec, problem)
            domain = domain_of(problem)
            config = cls.config_class.from_dict(payload["config"])
            mismatch = domain.parameter_mismatch(problem, rec)
            if mismatch is not None:
                raise ObserverFileError(f"{path}: {mismatch}")
            obs = cls(problem, config)
            obs.net.load_state_dict(payload["state_dict"])
            opt_state = payload["optimizer"]
            if opt_state and opt_state.get("state"):  # no moments yet ({} or never stepped): a fresh optimiser
                try:
                    obs._check_optimizer_state(opt_state)
                except (KeyError, TypeError, ValueError) as exc:
                    raise ObserverFileError(f"{path}: the optimiser state does not match the network ({exc})"[:300]) from None
                obs._optimizer_state = opt_state
            obs.n_updates = int(payload["n_updates"])
            if "rng_state" in payload:
                obs._rng.bit_generator.state = restore_rng_state(payload["rng_state"])
            obs.info = dict(payload.get("info", {}))
            reh = payload["rehearsal"]
            lengths = reh["lengths"].tolist()
            flat = reh[domain.trajectory_type.RECORD_KEY].numpy()
            if sum(lengths) != flat.shape[0]:
                raise ObserverFileError(f"{path}: rehearsal store is inconsistent (corrupt file)")
            cuts = np.cumsum([0] + lengths)
            trajs = [obs._path_from_array(flat[a:b]) for a, b in zip(cuts[:-1], cuts[1:])]
            if trajs:
                obs.set_rehearsal(trajs, reh["labels"].numpy())
        except ObserverFileError:
            raise
        except (KeyError, TypeError, ValueError, RuntimeError, AttributeError) as exc:
            raise ObserverFileError(f"{path}: observer file is incomplete or corrupt ({type(exc).__name__}: {exc})"[:300]) from None
        return obs

    def __repr__(self) -> str:
        c = self.config
        cell = f", cell={c.cell!r}" if c.cell != "lstm" else ""
        return (
            f"LSTMObserver(problem={self.problem.name!r}{cell}, hidden={c.hidden}, layers={c.layers}, "
            f"features={list(c.features)}, updates={self.n_updates})"
        )
