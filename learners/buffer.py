"""A replay buffer of the agent's own transitions (a ring of fixed capacity).

An episode's transitions are added once its terminal reward is known, i.e. when the observer's
feedback arrives (``learners.agents``); until then they wait in the agent's pending episode.
"""

from __future__ import annotations

import numpy as np
import torch

from .networks import N_ACTIONS

__all__ = ["ReplayBuffer"]

_FIELDS = ("states", "next_states", "actions", "rewards", "returns", "dones", "masks", "next_masks")


class ReplayBuffer:
    """Transitions ``(s, a, r, s', done)`` with the legal-move masks of ``s`` and ``s'`` and the
    Monte-Carlo return ``G`` the episode earned from ``s`` (the mixed Monte-Carlo critic target).

    Parameters
    ----------
    capacity : int
        Transitions kept; the oldest are overwritten first.
    n_features : int
    dtype : torch.dtype
        Of the sampled state, reward (and continuous action) tensors.
    n_actions : int
        Width of the legal-move masks (8 grid moves; 16 headings in the continuous domain).
    action_dim : int, optional
        None: an action is an index (int64, shape (capacity,)); an int: a continuous action vector
        (float64, shape (capacity, action_dim); the Gaussian policy of ``learners.gaussian``).
    """

    def __init__(self, capacity: int, n_features: int, dtype: torch.dtype = torch.float32, n_actions: int = N_ACTIONS,
                 action_dim: int | None = None) -> None:
        self.capacity = int(capacity)
        self.n_features = int(n_features)
        self.dtype = dtype
        self.n_actions = int(n_actions)
        self.action_dim = None if action_dim is None else int(action_dim)
        c, f = self.capacity, self.n_features
        self.states = np.zeros((c, f), dtype=np.float32)
        self.next_states = np.zeros((c, f), dtype=np.float32)
        self.actions = (np.zeros(c, dtype=np.int64) if self.action_dim is None
                        else np.zeros((c, self.action_dim), dtype=np.float64))
        self.rewards = np.zeros(c, dtype=np.float64)
        self.returns = np.zeros(c, dtype=np.float64)
        self.dones = np.zeros(c, dtype=np.float64)
        self.masks = np.zeros((c, self.n_actions), dtype=bool)
        self.next_masks = np.zeros((c, self.n_actions), dtype=bool)
        self.size = 0
        self.pos = 0

    def __len__(self) -> int:
        return self.size

    def add(self, states, actions, rewards, next_states, dones, masks, next_masks, returns=None) -> None:
        """Append ``n`` transitions (arrays with a leading axis of length ``n``; ``returns`` default 0)."""
        n = len(actions)
        returns = np.zeros(n) if returns is None else returns
        if n > self.capacity:  # keep the newest
            sl = slice(n - self.capacity, n)
            states, actions, rewards, next_states, dones, masks, next_masks, returns = (
                x[sl] for x in (states, actions, rewards, next_states, dones, masks, next_masks, returns))
            n = self.capacity
        idx = (self.pos + np.arange(n)) % self.capacity
        self.states[idx] = states
        self.actions[idx] = actions
        self.rewards[idx] = rewards
        self.returns[idx] = returns
        self.next_states[idx] = next_states
        self.dones[idx] = dones
        self.masks[idx] = masks
        self.next_masks[idx] = next_masks
        self.pos = int((self.pos + n) % self.capacity)
        self.size = int(min(self.capacity, self.size + n))

    def sample(self, batch_size: int, rng: np.random.Generator) -> dict[str, torch.Tensor]:
        """A uniform batch (with replacement) as tensors: ``states``, ``actions``, ``rewards``,
        ``next_states``, ``dones``, ``masks``, ``next_masks``."""
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        idx = rng.integers(0, self.size, size=int(batch_size))
        actions = torch.from_numpy(self.actions[idx])
        return {
            "states": torch.from_numpy(self.states[idx]).to(self.dtype),
            "actions": actions if self.action_dim is None else actions.to(self.dtype),
            "rewards": torch.from_numpy(self.rewards[idx]).to(self.dtype),
            "returns": torch.from_numpy(self.returns[idx]).to(self.dtype),
            "next_states": torch.from_numpy(self.next_states[idx]).to(self.dtype),
            "dones": torch.from_numpy(self.dones[idx]).to(self.dtype),
            "masks": torch.from_numpy(self.masks[idx]),
            "next_masks": torch.from_numpy(self.next_masks[idx]),
        }

    def state_dict(self) -> dict:
        n = self.size
        return {"capacity": self.capacity, "size": n, "pos": self.pos,
                **{k: torch.from_numpy(getattr(self, k)[:n].copy()) for k in
                   _FIELDS}}

    def load_state_dict(self, d: dict) -> None:
        if int(d["capacity"]) != self.capacity:
            raise ValueError(f"replay capacity {d['capacity']} differs from {self.capacity}")
        n = int(d["size"])
        for k in _FIELDS:
            getattr(self, k)[:n] = d[k].numpy()
        self.size, self.pos = n, int(d["pos"])
