"""The transformer observer (family ``transformer``): a causal transformer encoder over the prefix.

The same protocol, features, head, pretraining recipe, online update operator, rehearsal store and file
as the LSTM observer (:class:`observers.lstm.LSTMObserver`, which this class extends); only the network
differs.  Row ``i`` of the per-step features (:meth:`dpp.domain.Domain.observer_features`: the agent's
position, its last move, offsets, distances and progress towards every goal) is projected to
``d_model`` numbers, a sinusoidal encoding of the step index ``i`` is added (attention alone does not
know the order of the steps), and ``layers`` pre-norm transformer encoder layers with ``heads`` heads
attend under a causal mask: row ``i`` attends to rows ``0..i`` only, so the belief after prefix ``i``
never depends on later steps, and one forward pass gives the belief after every prefix (shape
(T + 1, G)).  The head scores each candidate goal from the state ``h_i`` and the goal's own features as
the LSTM's does (:func:`observers.lstm_net.goal_head_logits`):
``logit_g = w · tanh(A h_i + B e_{i,g}) + (C h_i)_g``.

Padding needs no mask: a batch is padded at the end, and under the causal mask a valid row never
attends to a later (padded) one.

Defaults are small (``d_model`` 32, 2 layers, 2 heads, feed-forward 64, dropout 0): on a 49 x 49
benchmark map an epoch of its pretraining takes ~1.2x the LSTM's CPU time on one thread, with 4 heads
~1.7x (docs/observers.md).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

import numpy as np
import torch
from torch import nn

from dpp.errors import TrainingError
from dpp.problem import Problem

from .lstm import FEATURE_GROUPS, LSTMObserver
from .lstm_net import N_GOAL_FEATURES, goal_head_logits

__all__ = ["TransformerObserverConfig", "GoalScoringTransformer", "TransformerObserver", "step_encoding"]


@dataclass(frozen=True)
class TransformerObserverConfig:
    """Architecture and online-update settings of a :class:`TransformerObserver`.

    Parameters
    ----------
    d_model : int
        Width of the encoder (divisible by ``heads``).
    layers : int
        Encoder layers.
    heads : int
        Attention heads per layer.
    ff : int
        Width of each layer's feed-forward block.
    dropout : float
        Dropout in the encoder layers while training (0: none; the data are small and clean).
    head_hidden : int
        Width of the goal-scoring head.
    features : tuple of str
        Per-step feature groups (:data:`observers.lstm.FEATURE_GROUPS`, with ``"cell"`` and ``"move"``).
    update_steps, update_lr, update_optimizer, rehearsal_ratio, clip_norm, seed
        The online update and seeding, as :class:`observers.lstm.LSTMObserverConfig`'s.
    """

    d_model: int = 32
    layers: int = 2
    heads: int = 2
    ff: int = 64
    dropout: float = 0.0
    head_hidden: int = 32
    features: tuple[str, ...] = ("cell", "move", "offsets", "distance", "progress")
    update_steps: int = 1
    update_lr: float = 1e-3
    update_optimizer: str = "adam"
    rehearsal_ratio: float = 0.0
    clip_norm: float = 1.0
    seed: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "features", tuple(str(f) for f in self.features))
        for name in ("d_model", "layers", "heads", "ff", "head_hidden", "update_steps"):
            v = getattr(self, name)
            if not isinstance(v, (int, np.integer)) or v < 1:
                raise TrainingError(f"TransformerObserverConfig.{name} must be a positive integer, got {v!r}")
        if self.d_model % self.heads:
            raise TrainingError(f"TransformerObserverConfig.d_model ({self.d_model}) must be divisible by heads "
                                f"({self.heads})")
        unknown = [f for f in self.features if f not in FEATURE_GROUPS]
        if unknown:
            raise TrainingError(f"unknown feature groups {unknown}; choose from {', '.join(FEATURE_GROUPS)}")
        if "cell" not in self.features or "move" not in self.features or len(set(self.features)) != len(self.features):
            raise TrainingError(f"features must contain 'cell' and 'move' once each, got {self.features}")
        if self.update_optimizer not in ("adam", "sgd"):
            raise TrainingError(f"update_optimizer must be 'adam' or 'sgd', got {self.update_optimizer!r}")
        if not (math.isfinite(float(self.dropout)) and 0.0 <= float(self.dropout) < 1.0):
            raise TrainingError(f"TransformerObserverConfig.dropout must be in [0, 1), got {self.dropout!r}")
        for name in ("update_lr", "rehearsal_ratio", "clip_norm"):
            v = float(getattr(self, name))
            if not math.isfinite(v) or v < 0 or (name == "update_lr" and v == 0):
                raise TrainingError(f"TransformerObserverConfig.{name} must be a finite number >= 0 (> 0 for the lr), "
                                    f"got {v!r}")

    def to_dict(self) -> dict:
        d = asdict(self)
        d["features"] = list(self.features)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "TransformerObserverConfig":
        unknown = set(d) - {f.name for f in fields(cls)}
        if unknown:
            raise TrainingError(f"unknown TransformerObserverConfig fields {sorted(unknown)}")
        d = dict(d)
        if "features" in d:
            d["features"] = tuple(d["features"])
        return cls(**d)


def step_encoding(length: int, width: int) -> torch.Tensor:
    """Sinusoidal encoding of the step indices ``0..length-1``, shape (length, width), float32.

    Column ``2k`` is ``sin(i / 10000^(2k / width))``, column ``2k + 1`` the cosine: any length, no
    learned table to outgrow (a DEAM walk can be hundreds of steps where pretraining walks are tens).
    """
    i = torch.arange(length, dtype=torch.float32).unsqueeze(1)
    k = torch.arange(0, width, 2, dtype=torch.float32)
    angle = i / torch.pow(10000.0, k / width)
    out = torch.zeros(length, width)
    out[:, 0::2] = torch.sin(angle)
    out[:, 1::2] = torch.cos(angle[:, : width // 2])
    return out


class GoalScoringTransformer(nn.Module):
    """Causal transformer encoder over per-step features and the per-goal head of the LSTM's network.

    ``forward(step (B, L, F), goal (B, L, G, 5)) -> logits (B, L, G)``; row ``i`` of the output depends
    on rows ``0..i`` of the input only.
    """

    def __init__(self, n_features: int, n_goals: int, d_model: int = 32, layers: int = 2, heads: int = 2,
                 ff: int = 64, dropout: float = 0.0, head_hidden: int = 32) -> None:
        super().__init__()
        self.d_model = int(d_model)
        self.embed = nn.Linear(n_features, d_model)
        layer = nn.TransformerEncoderLayer(d_model, heads, dim_feedforward=ff, dropout=dropout, batch_first=True,
                                           norm_first=True)
        self.encoder = nn.TransformerEncoder(layer, layers, enable_nested_tensor=False)
        self.norm = nn.LayerNorm(d_model)
        self.head_state = nn.Linear(d_model, head_hidden)
        self.head_goal = nn.Linear(N_GOAL_FEATURES, head_hidden, bias=False)
        self.head_out = nn.Linear(head_hidden, 1)
        self.goal_logit = nn.Linear(d_model, n_goals)

    def forward(self, step: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        length = step.shape[1]
        x = self.embed(step) + step_encoding(length, self.d_model).to(step.dtype)
        # True above the diagonal: row i may not attend to j > i
        mask = torch.triu(torch.ones(length, length, dtype=torch.bool), diagonal=1)
        h = self.norm(self.encoder(x, mask=mask))
        return goal_head_logits(self, h, goal)


class TransformerObserver(LSTMObserver):
    """The learned observer with a causal transformer encoder (module docstring).

    Everything but the network is :class:`observers.lstm.LSTMObserver`'s: ``posterior`` (T + 1, G) in one
    forward pass, ``update`` (the update operator with rehearsal), ``save`` / ``load`` (family
    ``transformer`` in the file), ``weights_sha256``, ``clone``, ``with_config``.

    Parameters
    ----------
    problem : Problem
    config : TransformerObserverConfig, optional

    Examples
    --------
    >>> from dpp.builtin_problems import builtin_problem
    >>> from planners import honest_path
    >>> p = builtin_problem("standard-49")
    >>> obs = TransformerObserver(p, TransformerObserverConfig(d_model=16, heads=2))
    >>> post = obs.posterior(honest_path(p))
    >>> post.shape[1] == p.n_goals, bool(abs(post.sum(axis=1) - 1).max() < 1e-9)
    (True, True)
    """

    config_class = TransformerObserverConfig
    ARCH_FIELDS = frozenset({"d_model", "layers", "heads", "ff", "dropout", "head_hidden", "features"})
    FAMILIES = ("transformer",)

    def __init__(self, problem: Problem, config: TransformerObserverConfig | None = None) -> None:
        super().__init__(problem, config)

    @property
    def family(self) -> str:
        return "transformer"

    def _build_net(self, width: int) -> nn.Module:
        c = self.config
        return GoalScoringTransformer(width, self.problem.n_goals, c.d_model, c.layers, c.heads, c.ff, c.dropout,
                                      c.head_hidden)

    def __repr__(self) -> str:
        c = self.config
        return (f"TransformerObserver(problem={self.problem.name!r}, d_model={c.d_model}, layers={c.layers}, "
                f"heads={c.heads}, features={list(c.features)}, updates={self.n_updates})")
