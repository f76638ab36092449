"""The networks of the learned agents: two-hidden-layer MLPs (actor, twin critics), and a NumPy copy
of the actor for fast single-state rollouts.

The actor maps a state's features (``learners.features``) to 8 logits, one per move in the order of
:data:`dpp.moves.MOVES`; illegal moves are masked before the softmax (:func:`learners.sac.masked_log_probs`).
A critic maps the features to 8 soft Q-values.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

__all__ = ["MLP", "TwinMLP", "make_mlp", "make_twin", "NumpyPolicy", "N_ACTIONS"]

#: Number of moves (8-connected grid).
N_ACTIONS = 8
#: Logit given to an illegal move: exp(-1e9 - max) is exactly 0 in float32 and float64, and, unlike
#: -inf, it keeps every gradient finite (a where() over -inf leaks NaN into second derivatives).
MASKED_LOGIT = -1e9


class MLP(nn.Module):
    """``in -> hidden -> ReLU -> hidden -> ReLU -> out`` (two hidden layers)."""

    def __init__(self, n_in: int, n_out: int, hidden: int) -> None:
        super().__init__()
        self.l1 = nn.Linear(n_in, hidden)
        self.l2 = nn.Linear(hidden, hidden)
        self.l3 = nn.Linear(hidden, n_out)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.l3(torch.relu(self.l2(torch.relu(self.l1(x)))))


class TwinMLP(nn.Module):
    """Two independent :class:`MLP` s evaluated in one batched pass (the twin critics Q₁, Q₂).

    Layer ``i`` of network ``j`` is ``weight_i[j]`` (in, out) and ``bias_i[j]`` (1, out); each is
    initialised as ``nn.Linear`` initialises its own (uniform on ±1/√in).  One ``baddbmm`` per layer
    instead of two matrix products halves the per-step overhead of the critic updates.
    ``forward(x)`` returns shape (2, B, out).
    """

    def __init__(self, n_in: int, n_out: int, hidden: int) -> None:
        super().__init__()
        dims = [(n_in, hidden), (hidden, hidden), (hidden, n_out)]
        for i, (a, b) in enumerate(dims, start=1):
            bound = 1.0 / a ** 0.5
            self.register_parameter(f"weight{i}", nn.Parameter(torch.empty(2, a, b).uniform_(-bound, bound)))
            self.register_parameter(f"bias{i}", nn.Parameter(torch.empty(2, 1, b).uniform_(-bound, bound)))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = x.unsqueeze(0).expand(2, *x.shape)
        h = torch.relu(torch.baddbmm(self.bias1, h, self.weight1))
        h = torch.relu(torch.baddbmm(self.bias2, h, self.weight2))
        return torch.baddbmm(self.bias3, h, self.weight3)


def make_twin(n_in: int, n_out: int, hidden: int, seed: int, dtype: torch.dtype = torch.float32) -> TwinMLP:
    """A :class:`TwinMLP` initialised from ``seed`` without touching torch's global random generator."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(int(seed))
        net = TwinMLP(int(n_in), int(n_out), int(hidden))
    return net.to(dtype)


def make_mlp(n_in: int, n_out: int, hidden: int, seed: int, dtype: torch.dtype = torch.float32) -> MLP:
    """An :class:`MLP` initialised from ``seed`` (PyTorch's default initialisation) without touching
    torch's global random generator."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(int(seed))
        net = MLP(int(n_in), int(n_out), int(hidden))
    return net.to(dtype)


class NumpyPolicy:
    """The actor's forward pass in NumPy (float64) for one state at a time.

    A rollout queries the policy once per move; a NumPy forward of this small MLP takes a few
    microseconds, about ten times less than a torch call's overhead.

    Parameters
    ----------
    params : dict of str to Tensor
        The actor's parameters (``l1.weight`` ... ``l3.bias``), as for ``functional_call``.
    """

    def __init__(self, params: dict[str, torch.Tensor]) -> None:
        p = {k: v.detach().to(torch.float64).cpu().numpy() for k, v in params.items()}
        self.w1, self.b1 = p["l1.weight"].T.copy(), p["l1.bias"]
        self.w2, self.b2 = p["l2.weight"].T.copy(), p["l2.bias"]
        self.w3, self.b3 = p["l3.weight"].T.copy(), p["l3.bias"]

    def logits(self, x: np.ndarray) -> np.ndarray:
        h = np.maximum(x @ self.w1 + self.b1, 0.0)
        h = np.maximum(h @ self.w2 + self.b2, 0.0)
        return h @ self.w3 + self.b3

    def probs(self, x: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """π(· | x) over the 8 moves, 0 where ``mask`` is False; shape (8,) (or (B, 8) for a batch)."""
        z = np.where(mask, self.logits(np.asarray(x, dtype=np.float64)), -np.inf)
        z = z - z.max(axis=-1, keepdims=True)
        e = np.exp(z)
        return e / e.sum(axis=-1, keepdims=True)
