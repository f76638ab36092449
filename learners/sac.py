"""Discrete-action soft actor-critic (Christodoulou 2019, "Soft Actor-Critic for Discrete Action
Settings"; Haarnoja et al. 2018), with masked moves, written as its formulas.

Notation: a categorical policy π(·|s) over the legal moves, twin critics Q₁, Q₂ (one value per move),
target critics Q̄ᵢ, temperature α_H (``alpha`` below; not the episode-level rate α of DeMP).  Each
loss is a pure function of tensors, readable beside its equation:

* soft state value (an exact expectation over the moves, no sampling)::

      V̄(s') = Σ_a' π(a'|s') [ minᵢ Q̄ᵢ(s', a') − α_H log π(a'|s') ]                 soft_state_value

* critic target, detached::

      y = r + γ (1 − done) V̄(s')                                                     critic_target

  optionally mixed with the Monte-Carlo return the episode earned, ``y ← (1 − m) y + m G``
  (mixed Monte-Carlo targets, Ostrovski et al. 2017, for the sparse terminal reward)  mixed_target

* critic loss::

      J_Q = Σᵢ ½ E[(Qᵢ(s, a) − y)²]                                                   critic_loss

* actor loss, critics detached::

      J_π = E_s Σ_a π(a|s) [ α_H log π(a|s) − minᵢ Qᵢ(s, a) ]                          actor_objective

* temperature loss, π detached, optimised in log α_H::

      J_α = E_s Σ_a π(a|s) [ −α_H (log π(a|s) + H̄(s)) ],  H̄(s) = κ log n_legal(s)     temperature_loss

* targets: Polyak averaging ``Q̄ ← (1 − ρ) Q̄ + ρ Q`` after every critic step.

Illegal moves have probability exactly 0 (masked logits) and their ``π log π`` terms are set to 0
explicitly (``torch.where``) in every loss.  :func:`actor_loss` is the actor loss as a pure function
of the actor's parameters (``torch.func.functional_call``), so it can be differentiated through (the
meta-gradients of ``learners.meta``).
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np
import torch
from torch.func import functional_call

from dpp.errors import TrainingError

from .networks import MASKED_LOGIT, N_ACTIONS, MLP, make_mlp, make_twin

__all__ = [
    "masked_log_probs",
    "soft_state_value",
    "critic_target",
    "mixed_target",
    "critic_loss",
    "actor_objective",
    "temperature_loss",
    "entropy_targets",
    "ActorBatch",
    "ActorLoss",
    "SACLearner",
    "check_finite",
]


def check_finite(value: torch.Tensor, what: str) -> torch.Tensor:
    """``value`` unchanged, or :class:`TrainingError` when it is NaN or infinite."""
    if not bool(torch.isfinite(value).all()):
        raise TrainingError(
            f"training diverged: the {what} is {float(value.detach().reshape(-1)[0])!r}; lower the learning "
            f"rates (--alpha, --beta, --critic-lr, --temperature-lr) or check the rewards"
        )
    return value


def masked_log_probs(logits: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``(π, log π)`` of the masked softmax; shape of ``logits`` (..., 8).

    Illegal moves get the logit ``-1e9``, so ``π = 0`` exactly, and ``log π`` is set to 0 there so
    that ``π log π`` is 0 rather than ``0 · (−inf) = NaN``.
    """
    z = torch.where(mask, logits, torch.full_like(logits, MASKED_LOGIT))
    logp = torch.log_softmax(z, dim=-1)
    probs = logp.exp()
    return probs, torch.where(mask, logp, torch.zeros_like(logp))


def soft_state_value(probs: torch.Tensor, logp: torch.Tensor, q: torch.Tensor, alpha: float | torch.Tensor) -> torch.Tensor:
    """``V(s) = Σ_a π(a|s) [Q(s, a) − α_H log π(a|s)]``, shape (...,)."""
    return (probs * (q - alpha * logp)).sum(dim=-1)


def critic_target(reward: torch.Tensor, done: torch.Tensor, gamma: float, next_value: torch.Tensor) -> torch.Tensor:
    """``y = r + γ (1 − done) V̄(s')``, detached."""
    return (reward + gamma * (1.0 - done) * next_value).detach()


def mixed_target(td_target: torch.Tensor, mc_return: torch.Tensor, mix: float) -> torch.Tensor:
    """``(1 − m) y_TD + m G``: the one-step target mixed with the Monte-Carlo return (m = ``mix``)."""
    if mix == 0:
        return td_target
    return ((1.0 - mix) * td_target + mix * mc_return).detach()


def critic_loss(q1_sa: torch.Tensor, q2_sa: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """``Σᵢ ½ mean (Qᵢ(s, a) − y)²``."""
    return 0.5 * ((q1_sa - target) ** 2).mean() + 0.5 * ((q2_sa - target) ** 2).mean()


def actor_objective(probs: torch.Tensor, logp: torch.Tensor, qmin: torch.Tensor, alpha: float | torch.Tensor) -> torch.Tensor:
    """``mean_s Σ_a π(a|s) [α_H log π(a|s) − min_i Q_i(s, a)]`` (``qmin`` detached by the caller)."""
    return (probs * (alpha * logp - qmin)).sum(dim=-1).mean()


def temperature_loss(log_alpha: torch.Tensor, probs: torch.Tensor, logp: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """``mean_s Σ_a π(a|s) [−α_H (log π(a|s) + H̄(s))]`` with ``α_H = exp(log α_H)``; π detached."""
    p, lp = probs.detach(), logp.detach()
    return (p * (-log_alpha.exp() * (lp + target[..., None]))).sum(dim=-1).mean()


def entropy_targets(mask: torch.Tensor, fraction: float, dtype: torch.dtype = torch.float32) -> torch.Tensor:
    """``H̄(s) = fraction · log(number of legal moves at s)``, shape (...,)."""
    return fraction * torch.log(mask.sum(dim=-1).clamp(min=1).to(dtype))


@dataclass
class ActorBatch:
    """Fixed data of one actor loss: states (B, F), legal masks (B, 8), ``min_i Q_i(s, ·)`` (B, 8,
    detached, from the critics of that moment) and the temperature α_H of that moment."""

    states: torch.Tensor
    masks: torch.Tensor
    qmin: torch.Tensor
    alpha: float

    def __len__(self) -> int:
        return int(self.states.shape[0])

    def to_state(self) -> dict:
        """The batch as tensors and numbers, for ``torch.save(weights_only=True)`` (DeMP's mid-block files)."""
        return {"states": self.states, "masks": self.masks, "qmin": self.qmin, "alpha": self.alpha}

    @classmethod
    def from_state(cls, d: dict) -> "ActorBatch":
        """The batch :meth:`to_state` wrote."""
        return cls(d["states"], d["masks"], d["qmin"], float(d["alpha"]))

    @staticmethod
    def cat(batches: list["ActorBatch"], qmin: torch.Tensor, alpha: float) -> "ActorBatch":
        return ActorBatch(torch.cat([b.states for b in batches]), torch.cat([b.masks for b in batches]), qmin, alpha)


class ActorLoss:
    """The SAC actor loss as a pure function of the actor's parameters: ``loss(params, batch)``.

    ``functional_call(actor, params, states)`` evaluates the network with ``params`` in place of its
    own parameters, so ``params`` may be any tensors (e.g. θ(k) of DeMP's episode-level chain, which
    depend on θ(0) through the graph).
    """

    def __init__(self, actor: MLP) -> None:
        self.actor = actor

    def __call__(self, params: dict[str, torch.Tensor], batch: ActorBatch) -> torch.Tensor:
        logits = functional_call(self.actor, params, (batch.states,))
        probs, logp = masked_log_probs(logits, batch.masks)
        return actor_objective(probs, logp, batch.qmin, batch.alpha)


class SACLearner:
    """Actor, twin critics, target critics, optimisers and the automatic temperature of discrete SAC.

    The actor's parameters in use are ``theta`` (a dict of tensors, see :class:`ActorLoss`); the
    actor module only gives the architecture (and holds the initial weights).  The critics and log α_H
    are trained here by Adam on replay batches (:meth:`update_critics`); how ``theta`` moves is the
    agents' business (plain gradient steps, ``learners.meta``).

    Parameters
    ----------
    n_features : int
    hidden : int
    seed : int
        Seeds the initial weights of the actor and critics.
    critic_lr, temperature_lr, init_temperature, target_entropy, gamma, polyak, mc_mix : float
        See :class:`learners.config.LearnerConfig`.
    dtype : torch.dtype
    n_actions : int
        Moves of the categorical policy (8 on the grid; 16 headings in the continuous domain).
    """

    #: The type of :meth:`actor_batch`'s batches (``from_state`` reads a saved one back).
    batch_type = ActorBatch

    def __init__(self, n_features: int, hidden: int, seed: int, critic_lr: float = 3e-4, temperature_lr: float = 3e-4,
                 init_temperature: float = 0.02, target_entropy: float = 0.3, gamma: float = 0.99, polyak: float = 0.005,
                 dtype: torch.dtype = torch.float32, mc_mix: float = 0.0, n_actions: int = N_ACTIONS) -> None:
        s = np.random.SeedSequence(int(seed)).generate_state(2)
        self.n_actions = int(n_actions)
        self.actor, self.critics = self._networks(int(n_features), int(hidden), int(s[0]), int(s[1]), dtype)  # π, (Q₁, Q₂)
        self.critics_target = copy.deepcopy(self.critics).requires_grad_(False)  # Q̄₁, Q̄₂
        self.critic_opt = torch.optim.Adam(self.critics.parameters(), lr=critic_lr, fused=True)
        self.log_alpha = torch.tensor(math.log(init_temperature), dtype=dtype, requires_grad=True)
        self.alpha_opt = torch.optim.Adam([self.log_alpha], lr=temperature_lr, fused=True)
        self.target_entropy = float(target_entropy)
        self.gamma = float(gamma)
        self.polyak = float(polyak)
        self.mc_mix = float(mc_mix)
        self.dtype = dtype
        self.theta: dict[str, torch.Tensor] = {k: v.detach().clone() for k, v in self.actor.named_parameters()}
        self.loss = ActorLoss(self.actor)
        self.n_critic_steps = 0

    def _networks(self, n_features: int, hidden: int, actor_seed: int, critic_seed: int, dtype: torch.dtype):
        """The actor (``n_actions`` logits) and the twin critics (one value per move); ``learners.gaussian``
        builds its own (a Gaussian head, critics of (s, a))."""
        return (make_mlp(n_features, self.n_actions, hidden, actor_seed, dtype),
                make_twin(n_features, self.n_actions, hidden, critic_seed, dtype))

    @property
    def alpha(self) -> float:
        """The current temperature α_H."""
        return float(self.log_alpha.detach().exp())

    def policy(self, states: torch.Tensor, masks: torch.Tensor, params: dict | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """``(π, log π)`` at ``states`` under ``params`` (default ``theta``), detached."""
        p = {k: v.detach() for k, v in (params or self.theta).items()}
        with torch.no_grad():
            return masked_log_probs(functional_call(self.actor, p, (states,)), masks)

    def q_values(self, states: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(Q₁(s, ·), Q₂(s, ·))`` of the online critics (with gradients), each (B, 8)."""
        q = self.critics(states)
        return q[0], q[1]

    def qmin(self, states: torch.Tensor) -> torch.Tensor:
        """``min_i Q_i(s, ·)`` of the online critics, detached, shape (B, 8)."""
        with torch.no_grad():
            return self.critics(states).amin(dim=0)

    def actor_batch(self, states: torch.Tensor, masks: torch.Tensor) -> ActorBatch:
        """The data of an actor loss at ``states`` with the critics and temperature of this moment."""
        return ActorBatch(states, masks, self.qmin(states), self.alpha)

    def critic_step(self, batch: dict[str, torch.Tensor]) -> float:
        """One Adam step of ``J_Q`` on a replay batch; returns the loss."""
        with torch.no_grad():
            probs, logp = self.policy(batch["next_states"], batch["next_masks"])
            qbar = self.critics_target(batch["next_states"]).amin(dim=0)
        return self._critic_update(batch, probs, logp, qbar)

    def _critic_update(self, batch, next_probs, next_logp, qbar) -> float:
        y = critic_target(batch["rewards"], batch["dones"], self.gamma, soft_state_value(next_probs, next_logp, qbar, self.alpha))
        if self.mc_mix:
            y = mixed_target(y, batch["returns"], self.mc_mix)
        a = batch["actions"][None, :, None].expand(2, -1, 1)
        q_sa = self.critics(batch["states"]).gather(2, a)[..., 0]
        loss = check_finite(critic_loss(q_sa[0], q_sa[1], y), "SAC critic loss")
        self.critic_opt.zero_grad(set_to_none=True)
        loss.backward()
        self.critic_opt.step()
        self.n_critic_steps += 1
        return float(loss.detach())

    def temperature_step(self, states: torch.Tensor, masks: torch.Tensor, probs=None, logp=None) -> float:
        """One Adam step of ``J_α`` at ``states`` (``probs``, ``logp``: π there, if already computed)."""
        if probs is None:
            probs, logp = self.policy(states, masks)
        loss = check_finite(temperature_loss(self.log_alpha, probs, logp, entropy_targets(masks, self.target_entropy, self.dtype)),
                            "SAC temperature loss")
        self.alpha_opt.zero_grad(set_to_none=True)
        loss.backward()
        self.alpha_opt.step()
        return float(loss.detach())

    def sac_step(self, batch: dict[str, torch.Tensor]) -> tuple[float, float]:
        """One SAC step on a replay batch: critics (``J_Q``), then temperature (``J_α``), then the targets.

        The actor is evaluated once, on the batch's states and next states together.
        """
        n = batch["states"].shape[0]
        with torch.no_grad():
            probs, logp = self.policy(torch.cat([batch["states"], batch["next_states"]]),
                                      torch.cat([batch["masks"], batch["next_masks"]]))
            qbar = self.critics_target(batch["next_states"]).amin(dim=0)
        lq = self._critic_update(batch, probs[n:], logp[n:], qbar)
        la = self.temperature_step(batch["states"], batch["masks"], probs[:n], logp[:n])
        self.update_targets()
        return lq, la

    def update_targets(self, rho: float | None = None) -> None:
        """Polyak averaging ``Q̄ ← (1 − ρ) Q̄ + ρ Q`` (ρ = 1: copy)."""
        rho = self.polyak if rho is None else float(rho)
        with torch.no_grad():
            torch._foreach_lerp_(list(self.critics_target.parameters()), list(self.critics.parameters()), rho)

    def update_critics(self, buffer, steps: int, batch_size: int, rng: np.random.Generator) -> dict[str, float]:
        """``steps`` SAC steps on replay batches: critic, temperature, targets.  Returns mean losses."""
        if steps <= 0 or len(buffer) == 0:
            return {}
        lq = la = 0.0
        for _ in range(int(steps)):
            q, a = self.sac_step(buffer.sample(batch_size, rng))
            lq, la = lq + q, la + a
        return {"critic_loss": lq / steps, "temperature_loss": la / steps}

    # -- persistence -------------------------------------------------------------------------------
    def state_dict(self) -> dict:
        return {
            "actor": self.actor.state_dict(),
            "theta": {k: v.detach().clone() for k, v in self.theta.items()},
            "critics": self.critics.state_dict(), "critics_target": self.critics_target.state_dict(),
            "critic_opt": self.critic_opt.state_dict(),
            "log_alpha": self.log_alpha.detach().clone(),
            "alpha_opt": self.alpha_opt.state_dict(),
            "n_critic_steps": int(self.n_critic_steps),
        }

    def load_state_dict(self, d: dict) -> None:
        self.actor.load_state_dict(d["actor"])
        self.theta = {k: v.detach().clone() for k, v in d["theta"].items()}
        for name in ("critics", "critics_target"):
            getattr(self, name).load_state_dict(d[name])
        self.critic_opt.load_state_dict(d["critic_opt"])
        with torch.no_grad():
            self.log_alpha.copy_(d["log_alpha"])
        self.alpha_opt.load_state_dict(d["alpha_opt"])
        self.n_critic_steps = int(d["n_critic_steps"])
