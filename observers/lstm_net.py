"""The network of the learned observer (:class:`observers.lstm.LSTMObserver`): a causal LSTM (or GRU,
``cell="gru"``) over the per-step features of a trajectory and a head that scores each candidate goal.

The head: ``logit_g = w · tanh(A h_i + B e_{i,g}) + (C h_i)_g`` where ``h_i`` is the top LSTM state and
``e_{i,g}`` the goal's own features (position, offset and distance from ``s_i``); a softmax over the
goals gives the posterior.  :func:`batch_nll` is the loss of pretraining and of the online update.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import torch
from torch import nn

__all__ = ["N_GOAL_FEATURES", "RECURRENT_CELLS", "GoalScoringLSTM", "goal_head_logits", "pad_sequences", "batch_nll"]

#: Number of per-goal features of the head: goal position (2), offset (2) and distance (1).
N_GOAL_FEATURES = 5
#: The recurrent cells of :class:`GoalScoringLSTM`: torch's ``nn.LSTM`` (the paper's) and ``nn.GRU``.
RECURRENT_CELLS = ("lstm", "gru")


def goal_head_logits(net: nn.Module, h: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
    """The per-goal head shared by the learned observers' networks (module docstring).

    Parameters
    ----------
    net : nn.Module
        Has ``head_state`` (hidden -> head_hidden), ``head_goal`` (5 -> head_hidden, no bias),
        ``head_out`` (head_hidden -> 1) and ``goal_logit`` (hidden -> G).
    h : tensor, shape (B, L, hidden)
        The causal state after every prefix.
    goal : tensor, shape (B, L, G, 5)
        Per-goal features.

    Returns
    -------
    tensor, shape (B, L, G)
    """
    z = torch.tanh(net.head_state(h).unsqueeze(2) + net.head_goal(goal))
    return net.head_out(z).squeeze(-1) + net.goal_logit(h)


class GoalScoringLSTM(nn.Module):
    """Causal LSTM (or GRU) over per-step features and a head that scores each candidate goal.

    ``forward(step (B, L, F), goal (B, L, G, 5)) -> logits (B, L, G)``.  ``cell="gru"`` swaps the
    recurrent layer for ``nn.GRU`` (same attribute ``lstm``, so an LSTM's ``state_dict`` keys, and with
    them its weights' hash, are those from before the setting existed).
    """

    def __init__(self, n_features: int, n_goals: int, hidden: int = 64, layers: int = 2, head_hidden: int = 32,
                 cell: str = "lstm") -> None:
        super().__init__()
        if cell not in RECURRENT_CELLS:
            raise ValueError(f"cell must be one of {RECURRENT_CELLS}, got {cell!r}")
        recurrent = nn.GRU if cell == "gru" else nn.LSTM
        self.lstm = recurrent(n_features, hidden, num_layers=layers, batch_first=True)
        self.head_state = nn.Linear(hidden, head_hidden)
        self.head_goal = nn.Linear(N_GOAL_FEATURES, head_hidden, bias=False)
        self.head_out = nn.Linear(head_hidden, 1)
        self.goal_logit = nn.Linear(hidden, n_goals)

    def forward(self, step: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        h, _ = self.lstm(step)
        return goal_head_logits(self, h, goal)


def pad_sequences(arrays: Sequence[np.ndarray]) -> torch.Tensor:
    """Stack arrays of shape (L_i, ...) into a zero-padded tensor (B, max L, ...)."""
    n = max(a.shape[0] for a in arrays)
    out = np.zeros((len(arrays), n) + arrays[0].shape[1:], dtype=np.float32)
    for i, a in enumerate(arrays):
        out[i, : a.shape[0]] = a
    return torch.from_numpy(out)


def batch_nll(logits: torch.Tensor, lengths: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
    """Mean over trajectories of the mean per-prefix NLL of the label (padding ignored).

    Parameters
    ----------
    logits : (B, L, G) tensor
    lengths : (B,) int tensor
        Valid rows of each trajectory (T_i + 1).
    labels : (B,) int tensor
        Goal index of each trajectory.
    """
    logp = torch.log_softmax(logits, dim=-1)
    b, l, _ = logits.shape
    picked = logp.gather(2, labels.view(b, 1, 1).expand(b, l, 1)).squeeze(2)
    mask = (torch.arange(l).view(1, l) < lengths.view(b, 1)).to(picked.dtype)
    return (-(picked * mask).sum(1) / lengths.to(picked.dtype)).mean()
