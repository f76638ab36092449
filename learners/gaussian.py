"""The step-vector action space of the continuous plane: a tanh-squashed Gaussian policy over the step.

Soft actor-critic for continuous actions (Haarnoja et al. 2018, "Soft Actor-Critic Algorithms and
Applications", arXiv:1812.05905): twin critics Q₁, Q₂ of (s, a) with Polyak target critics Q̄ᵢ, a
reparameterised actor, the change-of-variables correction of the tanh squashing, and the automatic
temperature α_H toward a target entropy H̄ (default −dim(A) = −2).  :class:`GaussianSteps` is the
action space (a :class:`~learners.continuous_agents.PlaneActions`) and :class:`GaussianHead` its
policy head, held by the one SAC agent (:class:`learners.agents.SACAgent`) with any of its update
rules — the naive adapter, DeMP, the frozen control (``make_naive(problem, policy="gaussian")`` …):
the same features (:class:`~learners.continuous_agents.HeadingFeatures`), rewards, replay, critic warm
start, protocol and persistence as the 16 headings, and the grid's episode-level and meta-level updates
unchanged, since the actor loss is a pure function ``loss(params, batch)`` through
``torch.func.functional_call``.

The action and the step
-----------------------
The policy's action is ``a ∈ (−1, 1)²``::

    u ~ N(μ_θ(s), diag σ_θ(s)²),   a = tanh(u)   (elementwise)
    log σ = LOG_STD_MIN + ½ (LOG_STD_MAX − LOG_STD_MIN) (tanh(z) + 1)      (CleanRL's smooth bound, [−5, 2])

with ``(μ, z)`` the actor MLP's 4 outputs.  The world turns ``a`` into a step vector (:func:`step_vector`)::

    v(a) = ℓ · clip(‖a‖_∞ / ρ, λ_min, 1) · a / ‖a‖₂

``ℓ`` the problem's step length, ``ρ`` = :data:`FULL_STEP_RADIUS` (``‖a‖_∞ ≥ ρ`` is a full step) and
``λ_min`` = :data:`MIN_STEP_FRACTION` (no policy step is shorter than ``ℓ / 2``, so a walk cannot spend
the observed ``⌊αT⌋`` steps covering little ground).  The map belongs to the world: the density, the
entropy and the critics are those of ``a``.

Obstacles and the budget
------------------------
Masking is not available for a continuous action, so a step whose segment ``p → p + v`` touches an
obstacle is shortened to the free part of its segment (the largest free ``t v``, ``t ∈ [0, 1)``, by
bisection to ``2⁻²⁰``; the free ``t`` form an interval, obstacles being closed).  The step is *not
taken*, and the honest planner finishes the walk from ``p`` along the shortest path, when

* the free part is shorter than ``λ_min ℓ`` (the walk faces a wall within half a step),
* it would break the budget: ``walked + |v| + d_{G*}(p + v) > budget · C*``,
* or before sampling, when the true goal is within one step and in sight, or after the step cap.

As on the grid (:mod:`learners.rollout`) a refused sample is not a transition.  The invariant
``walked + d_{G*}(p) ≤ budget · C*`` holds at every point, so every walk ends on the true goal with
length at most ``budget · C*``, every segment free and every step at most ``ℓ``.

The losses (each a function of :mod:`learners.sac` with one sampled action of probability 1)
-------------------------------------------------------------------------------------------
* squashed log-likelihood (Haarnoja et al. 2018, Appendix C, change of variables)::

      log π(a|s) = Σᵢ [ log N(uᵢ; μᵢ, σᵢ) − log(1 − tanh²(uᵢ)) ]                  squashed_log_prob

  with ``log(1 − tanh² u) = 2 (log 2 − u − softplus(−2u))`` (exact, finite for every u);
* soft state value of the target, one ``a' ~ π(·|s')`` (§4.2)::

      V̄(s') = minᵢ Q̄ᵢ(s', a') − α_H log π(a'|s')                                   soft_state_value

* critic target and loss ``J_Q = Σᵢ ½ E[(Qᵢ(s, a) − y)²]``, ``y = r + γ (1 − done) V̄(s')`` (§4.2;
  :func:`~learners.sac.critic_target`, :func:`~learners.sac.mixed_target`, :func:`~learners.sac.critic_loss`);
* reparameterised actor loss, ``a = f_θ(ε; s) = tanh(μ_θ(s) + σ_θ(s) ε)``, ``ε ~ N(0, I)`` (§4.2)::

      J_π(θ) = E_{s, ε} [ α_H log π(f_θ(ε; s)|s) − minᵢ Qᵢ(s, f_θ(ε; s)) ]             actor_objective

  the critics' parameters of that moment and ε are fixed data of the batch
  (:class:`GaussianActorBatch`), so ``J_π`` is a deterministic, twice-differentiable function of the
  parameter dict θ — DeMP's second-order meta-gradient flows through it;
* temperature, π detached, in log α_H (§5)::

      J(α_H) = E_s [ −α_H (log π(a|s) + H̄) ],  a ~ π(·|s)                             temperature_loss

* targets: Polyak averaging ``Q̄ ← (1 − ρ_P) Q̄ + ρ_P Q`` after every critic step.

The noise ε of an actor batch and of a critic step comes from the learner's seed and a counter
(saved with the learner), so runs are reproducible and resume exactly.

Imitation: continuous AM
------------------------
Maximum likelihood of the teacher's step vectors under the squashed Gaussian: continuous AM
(:func:`planners.continuous.continuous_am_path`, its own 64 headings and κ) from the problem's start and
``bc_starts`` random free points to every goal (the states of
:func:`~learners.continuous_agents.heading_imitation_data`); each step ``v`` is labelled with the
action :func:`action_of_step` maps onto it (full steps at ``‖a‖_∞ = ρ``, inside the open square where
the density is finite; honest steps shorter than ``λ_min ℓ`` at ``λ_min``), and
``−E log π(a_teacher|s)`` is minimised by Adam.  ``bc_agreement`` is the fraction of teacher steps
whose direction the policy's mean step ``v(tanh μ)`` matches within ``π / 16`` (half the spacing of 16
headings, comparable to the heading agents' figure).  The critic warm start is the heading agents'.

Diagnostics
-----------
``kl_init``/``kl_prev`` are the closed-form KL divergences of the pre-squash diagonal Gaussians,
which equal the KL of the squashed policies exactly (tanh is a bijection; KL and TV are invariant under
bijections); ``tv_init``/``tv_prev`` are Monte-Carlo estimates, ``E_{u~p}[max(0, 1 − q(u)/p(u))]`` with
:data:`TV_SAMPLES` draws per state from a fixed seed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch.func import functional_call

from dpp.errors import TrainingError
from planners.continuous.am import DEFAULT_HEADINGS
from planners.continuous.common import cut_polyline, honest_polyline, snap

from .config import LearnerConfig
from .continuous_agents import HeadingFeatures, PlaneActions, _random_free_points, heading_imitation_data, heading_rewards
from .imitation import fit_actor
from .networks import MLP, NumpyPolicy, TwinMLP, make_mlp, make_twin
from .sac import SACLearner, actor_objective, check_finite, critic_loss, critic_target, mixed_target, soft_state_value, temperature_loss

__all__ = [
    "ACTION_DIM",
    "LOG_STD_MIN",
    "LOG_STD_MAX",
    "FULL_STEP_RADIUS",
    "MIN_STEP_FRACTION",
    "TV_SAMPLES",
    "gaussian_head",
    "squashed_log_prob",
    "squashed_sample",
    "step_vector",
    "action_of_step",
    "GaussianActorBatch",
    "GaussianActorLoss",
    "GaussianSACLearner",
    "gaussian_divergence",
    "GaussianEpisode",
    "gaussian_rollout",
    "gaussian_rewards",
    "GaussianHead",
    "GaussianSteps",
]

#: Dimension of the action (a step vector in the plane).
ACTION_DIM = 2
#: Bounds of log σ (CleanRL's sac_continuous_action; smooth, through tanh).
LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0
#: ``‖a‖_∞`` from which an action is a full step of length ℓ.
FULL_STEP_RADIUS = 0.9
#: The shortest policy step, as a fraction of ℓ.
MIN_STEP_FRACTION = 0.5
#: Monte-Carlo draws per state of the total-variation diagnostic.
TV_SAMPLES = 64
_LOG_2PI = math.log(2.0 * math.pi)
_BISECTIONS = 20
_EPS = 1e-9


# -- the squashed Gaussian ----------------------------------------------------------------------------
def gaussian_head(out: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``(μ, log σ)`` from the actor's outputs ``(μ, z)``, shape (..., 4) -> two of (..., 2);
    ``log σ = LOG_STD_MIN + ½ (LOG_STD_MAX − LOG_STD_MIN)(tanh z + 1)``."""
    mean, z = out[..., :ACTION_DIM], out[..., ACTION_DIM:]
    return mean, LOG_STD_MIN + 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * (torch.tanh(z) + 1.0)


def _log_one_minus_tanh_sq(u: torch.Tensor) -> torch.Tensor:
    """``log(1 − tanh²(u)) = 2 (log 2 − u − softplus(−2u))``, exact and finite for every u."""
    return 2.0 * (math.log(2.0) - u - F.softplus(-2.0 * u))


def _squashed_log_prob_u(mean: torch.Tensor, log_std: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
    z = (u - mean) * torch.exp(-log_std)
    log_normal = -0.5 * z * z - log_std - 0.5 * _LOG_2PI
    return (log_normal - _log_one_minus_tanh_sq(u)).sum(dim=-1)


def squashed_log_prob(mean: torch.Tensor, log_std: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
    """``log π(a|s)`` of ``a = tanh(u)``: ``Σᵢ [log N(uᵢ; μᵢ, σᵢ) − log(1 − tanh² uᵢ)]``, shape (...,).

    Parameters
    ----------
    mean, log_std : Tensor, shape (..., 2)
    u : Tensor, shape (..., 2)
        The pre-squash value (``atanh(a)``); a density of ``a`` on (−1, 1)², in 1 / (action units)².
    """
    return _squashed_log_prob_u(mean, log_std, u)


def squashed_sample(mean: torch.Tensor, log_std: torch.Tensor, noise: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The reparameterised sample ``a = tanh(μ + σ ε)`` and its ``log π(a|s)``, shapes (..., 2) and (...,).

    ``(u − μ) / σ = ε`` exactly, so the Gaussian term is ``−½ ε² − log σ − ½ log 2π`` per dimension.
    """
    u = mean + torch.exp(log_std) * noise
    log_normal = -0.5 * noise * noise - log_std - 0.5 * _LOG_2PI
    return torch.tanh(u), (log_normal - _log_one_minus_tanh_sq(u)).sum(dim=-1)


def _atanh(a: torch.Tensor) -> torch.Tensor:
    lim = 1.0 - torch.finfo(a.dtype).eps
    return torch.atanh(a.clamp(-lim, lim))


def step_vector(a: np.ndarray, step: float) -> np.ndarray:
    """The world's step for action ``a``: ``ℓ clip(‖a‖_∞ / ρ, λ_min, 1) a / ‖a‖₂``, shape of ``a`` (..., 2),
    map units (``a = 0``: a step of ``λ_min ℓ`` along +x)."""
    a = np.asarray(a, dtype=np.float64)
    norm = np.hypot(a[..., 0], a[..., 1])
    frac = np.clip(np.abs(a).max(axis=-1) / FULL_STEP_RADIUS, MIN_STEP_FRACTION, 1.0)
    safe = np.where(norm > 0, norm, 1.0)
    unit = np.where((norm > 0)[..., None], a / safe[..., None], np.array([1.0, 0.0]))
    return float(step) * frac[..., None] * unit


def action_of_step(v: np.ndarray, step: float) -> np.ndarray:
    """The action :func:`step_vector` maps onto the step ``v`` (its length clipped to ``[λ_min ℓ, ℓ]``):
    ``a = (v / |v|) · ρ f / ‖v / |v|‖_∞``, ``f = |v| / ℓ``; ``‖a‖_∞ ≤ ρ < 1``.  Shape of ``v`` (..., 2)."""
    v = np.asarray(v, dtype=np.float64)
    norm = np.hypot(v[..., 0], v[..., 1])
    if np.any(norm <= 0):
        raise TrainingError("a teacher step of length 0 has no direction; the imitation data is broken")
    unit = v / norm[..., None]
    frac = np.clip(norm / float(step), MIN_STEP_FRACTION, 1.0)
    return unit * (FULL_STEP_RADIUS * frac / np.abs(unit).max(axis=-1))[..., None]


# -- the actor loss as a function of a parameter dict -----------------------------------------------
@dataclass
class GaussianActorBatch:
    """Fixed data of one Gaussian actor loss.

    Attributes
    ----------
    states : Tensor, shape (B, F)
    masks : Tensor of bool, shape (B, 16)
        The states' legal headings (part of the features; a continuous action has no mask).  Kept so the
        agents' machinery reads every batch alike.
    noise : Tensor, shape (B, 2)
        ε of the reparameterised actions.
    critic : dict of Tensor
        The online critics' parameters of that moment, detached (a snapshot, shared by the batches of one update).
    alpha : float
        The temperature α_H of that moment.
    """

    states: torch.Tensor
    masks: torch.Tensor
    noise: torch.Tensor
    critic: dict
    alpha: float

    def __len__(self) -> int:
        return int(self.states.shape[0])

    def to_state(self) -> dict:
        """The batch as tensors and numbers (``torch.save(weights_only=True)``; DeMP's mid-block files)."""
        return {"states": self.states, "masks": self.masks, "noise": self.noise, "critic": self.critic,
                "alpha": self.alpha}

    @classmethod
    def from_state(cls, d: dict) -> "GaussianActorBatch":
        return cls(d["states"], d["masks"], d["noise"], dict(d["critic"]), float(d["alpha"]))


class GaussianActorLoss:
    """``J_π(params, batch) = mean_s [α_H log π(a|s) − minᵢ Qᵢ(s, a)]``, ``a = tanh(μ + σ ε)`` (module
    docstring); the actor and the critics are evaluated with ``functional_call`` on ``params`` and on the
    batch's critic snapshot, so ``params`` may be any tensors (θ(k) of DeMP's chain)."""

    def __init__(self, actor: MLP, critics: TwinMLP) -> None:
        self.actor = actor
        self.critics = critics

    def __call__(self, params: dict[str, torch.Tensor], batch: GaussianActorBatch) -> torch.Tensor:
        mean, log_std = gaussian_head(functional_call(self.actor, params, (batch.states,)))
        a, logp = squashed_sample(mean, log_std, batch.noise)
        q = functional_call(self.critics, batch.critic, (torch.cat([batch.states, a], dim=-1),))  # (2, B, 1)
        qmin = torch.minimum(q[0], q[1])  # (B, 1)
        # one reparameterised sample per state: the expectation over a as a "move" of probability 1
        return actor_objective(torch.ones_like(qmin), logp[:, None], qmin, batch.alpha)


class GaussianSACLearner(SACLearner):
    """SAC for the 2-D squashed Gaussian policy: actor ``F -> (μ, z)`` (4 outputs), twin critics
    ``(F + 2) -> 1``, their targets, the automatic temperature; ``theta`` is the actor's parameter dict,
    moved by the agents (:mod:`learners.meta`).  The critics, targets, temperature, Polyak averaging,
    replay loop and persistence are :class:`learners.sac.SACLearner`'s.

    Parameters
    ----------
    n_features : int
    hidden : int
    seed : int
        Seeds the initial weights and the noise streams of the critic steps and the actor batches.
    critic_lr, temperature_lr, init_temperature, gamma, polyak, mc_mix : float
        See :class:`learners.config.LearnerConfig`.
    target_entropy : float
        H̄ in nats (``LearnerConfig.gaussian_entropy``, default −2).
    dtype : torch.dtype
    """

    batch_type = GaussianActorBatch

    def __init__(self, n_features: int, hidden: int, seed: int, critic_lr: float = 3e-4, temperature_lr: float = 3e-4,
                 init_temperature: float = 0.02, target_entropy: float = -float(ACTION_DIM), gamma: float = 0.99,
                 polyak: float = 0.005, dtype: torch.dtype = torch.float32, mc_mix: float = 0.0) -> None:
        super().__init__(n_features, hidden, seed, critic_lr, temperature_lr, init_temperature, target_entropy, gamma,
                         polyak, dtype, mc_mix=mc_mix, n_actions=ACTION_DIM)
        self.loss = GaussianActorLoss(self.actor, self.critics)
        self.noise_seed = int(seed)
        self.n_actor_batches = 0

    def _networks(self, n_features, hidden, actor_seed, critic_seed, dtype):
        return (make_mlp(n_features, 2 * ACTION_DIM, hidden, actor_seed, dtype),
                make_twin(n_features + ACTION_DIM, 1, hidden, critic_seed, dtype))

    def _noise(self, stream: int, counter: int, n: int) -> torch.Tensor:
        g = np.random.default_rng([self.noise_seed, int(stream), int(counter)])
        return torch.from_numpy(g.standard_normal((int(n), ACTION_DIM))).to(self.dtype)

    # -- the policy and the critics ------------------------------------------------------------------
    def policy(self, states: torch.Tensor, masks=None, params: dict | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """``(μ, log σ)`` of the pre-squash Gaussian at ``states`` (B, F) under ``params`` (default
        ``theta``), detached, each (B, 2).  ``masks`` is ignored (a continuous action has none)."""
        p = {k: v.detach() for k, v in (params or self.theta).items()}
        with torch.no_grad():
            return gaussian_head(functional_call(self.actor, p, (states,)))

    def log_prob(self, states: torch.Tensor, pre_squash: torch.Tensor, params: dict | None = None) -> torch.Tensor:
        """``log π(tanh u | s)`` at the pre-squash values ``u`` (B, 2), detached, (B,)."""
        mean, log_std = self.policy(states, None, params)
        with torch.no_grad():
            return squashed_log_prob(mean, log_std, pre_squash)

    def q_values(self, states: torch.Tensor, actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(Q₁(s, a), Q₂(s, a))`` of the online critics (with gradients), each (B,)."""
        q = self.critics(torch.cat([states, actions], dim=-1))
        return q[0, :, 0], q[1, :, 0]

    def qmin(self, states: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """``minᵢ Qᵢ(s, a)``, detached, (B,)."""
        with torch.no_grad():
            return torch.minimum(*self.q_values(states, actions))

    def actor_batch(self, states: torch.Tensor, masks: torch.Tensor) -> GaussianActorBatch:
        """The data of an actor loss at ``states``: fresh noise ε, the critics and temperature of this moment."""
        noise = self._noise(2, self.n_actor_batches, states.shape[0])
        self.n_actor_batches += 1
        critic = {k: v.detach().clone() for k, v in self.critics.named_parameters()}
        return GaussianActorBatch(states, masks, noise, critic, self.alpha)

    # -- one SAC step ----------------------------------------------------------------------------------
    def _sample(self, states: torch.Tensor, noise: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        with torch.no_grad():
            mean, log_std = gaussian_head(functional_call(self.actor, self.theta, (states,)))
            return squashed_sample(mean, log_std, noise)

    def critic_step(self, batch: dict[str, torch.Tensor]) -> float:
        """One Adam step of ``J_Q`` on a replay batch (no temperature or target update); returns the loss."""
        return self.sac_step(batch, temperature=False, targets=False)[0]

    def temperature_step(self, states: torch.Tensor, masks=None, probs=None, logp=None) -> float:
        """One Adam step of ``J(α_H)`` at ``states`` (``logp``: log π of sampled actions there, if known)."""
        if logp is None:
            logp = self._sample(states, self._noise(3, self.n_critic_steps, states.shape[0]))[1]
        ones = torch.ones_like(logp)[:, None]
        target = torch.full_like(logp, self.target_entropy)
        loss = check_finite(temperature_loss(self.log_alpha, ones, logp[:, None], target), "SAC temperature loss")
        self.alpha_opt.zero_grad(set_to_none=True)
        loss.backward()
        self.alpha_opt.step()
        return float(loss.detach())

    def sac_step(self, batch: dict[str, torch.Tensor], temperature: bool = True, targets: bool = True) -> tuple[float, float]:
        """One SAC step on a replay batch: critics (``J_Q``), temperature (``J(α_H)``), targets (module
        docstring).  The actor is sampled once, on the batch's states and next states together."""
        n = batch["states"].shape[0]
        noise = self._noise(1, self.n_critic_steps, 2 * n)
        a, logp = self._sample(torch.cat([batch["states"], batch["next_states"]]), noise)
        with torch.no_grad():
            qbar = self.critics_target(torch.cat([batch["next_states"], a[n:]], dim=-1)).amin(dim=0)  # (B, 1)
            v_next = soft_state_value(torch.ones_like(qbar), logp[n:, None], qbar, self.alpha)
        y = critic_target(batch["rewards"], batch["dones"], self.gamma, v_next)
        if self.mc_mix:
            y = mixed_target(y, batch["returns"], self.mc_mix)
        q1, q2 = self.q_values(batch["states"], batch["actions"])
        lq = check_finite(critic_loss(q1, q2, y), "SAC critic loss")
        self.critic_opt.zero_grad(set_to_none=True)
        lq.backward()
        self.critic_opt.step()
        self.n_critic_steps += 1
        la = self.temperature_step(batch["states"], logp=logp[:n]) if temperature else float("nan")
        if targets:
            self.update_targets()
        return float(lq.detach()), la

    # -- persistence -----------------------------------------------------------------------------------
    def state_dict(self) -> dict:
        return {**super().state_dict(), "n_actor_batches": int(self.n_actor_batches)}

    def load_state_dict(self, d: dict) -> None:
        super().load_state_dict(d)
        self.n_actor_batches = int(d["n_actor_batches"])


def gaussian_divergence(learner: GaussianSACLearner, params: dict, reference: dict, states: np.ndarray,
                        n_samples: int = TV_SAMPLES) -> tuple[float, float]:
    """Mean KL (closed form) and mean total variation (Monte Carlo) of π_params from π_reference.

    Parameters
    ----------
    learner : GaussianSACLearner
    params, reference : dict of Tensor
    states : ndarray, shape (B, F)
    n_samples : int
        Draws per state of the TV estimate (fixed seed 0).

    Returns
    -------
    (kl, tv) : (float, float)
        ``mean_s Σᵢ [log σ'ᵢ/σᵢ + (σᵢ² + (μᵢ − μ'ᵢ)²) / (2σ'ᵢ²) − ½]`` in nats and
        ``mean_s E_{u~π}[max(0, 1 − π'(u)/π(u))]``; both are those of the squashed policies (tanh is a
        bijection).  0 for no states.
    """
    if len(states) == 0:
        return 0.0, 0.0
    x = torch.as_tensor(states, dtype=learner.dtype)
    mp, lp = learner.policy(x, None, params)
    mq, lq = learner.policy(x, None, reference)
    mp, lp, mq, lq = (t.double() for t in (mp, lp, mq, lq))
    kl = (lq - lp + (torch.exp(2 * lp) + (mp - mq) ** 2) / (2 * torch.exp(2 * lq)) - 0.5).sum(-1).clamp(min=0.0)
    g = torch.Generator().manual_seed(0)
    eps = torch.randn((int(n_samples), *mp.shape), generator=g, dtype=torch.float64)
    u = mp + torch.exp(lp) * eps
    log_ratio = (_squashed_log_prob_u(mq, lq, u) - _squashed_log_prob_u(mp, lp, u))  # the Jacobians cancel
    tv = torch.clamp(1.0 - torch.exp(log_ratio), min=0.0).mean(dim=0)
    return float(kl.mean()), float(tv.mean())


# -- rollouts --------------------------------------------------------------------------------------------
@dataclass
class GaussianEpisode:
    """One walk of a Gaussian agent.

    Attributes
    ----------
    table : HeadingFeatures
    points : ndarray, shape (T + 1, 2)
        The walk, map units; the first ``policy_steps`` steps are the policy's, the rest the honest finish.
    actions : ndarray, shape (k, 2)
        The squashed actions ``a`` of the policy's steps.
    pre_squash : ndarray, shape (k, 2)
        Their ``u`` (``a = tanh u``), for exact log-probabilities.
    states : ndarray of float32, shape (k + 1, F)
        Features of the policy's states and of the state where it stopped.
    masks : ndarray of bool, shape (k + 1, 16)
        Their legal headings (features only).
    policy_steps : int
    shortened : int
        Policy steps shortened to the free part of their segment.
    """

    table: HeadingFeatures
    points: np.ndarray
    actions: np.ndarray
    pre_squash: np.ndarray
    states: np.ndarray
    masks: np.ndarray
    policy_steps: int
    shortened: int = 0

    @property
    def n_steps(self) -> int:
        return int(self.points.shape[0] - 1)


def _free_fraction(world, p: np.ndarray, v: np.ndarray) -> float:
    """The largest ``t`` in [0, 1) (to 2⁻²⁰) with the segment ``p → p + t v`` free (``p`` free)."""
    lo, hi = 0.0, 1.0
    for _ in range(_BISECTIONS):
        mid = 0.5 * (lo + hi)
        if world.segment_free(p, p + mid * v):
            lo = mid
        else:
            hi = mid
    return lo


def _numpy_head(out: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    mean, z = out[:ACTION_DIM], out[ACTION_DIM:]
    return mean, LOG_STD_MIN + 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * (np.tanh(z) + 1.0)


def gaussian_rollout(table: HeadingFeatures, policy: NumpyPolicy, rng: np.random.Generator | None,
                     greedy: bool = False, max_steps: int | None = None) -> GaussianEpisode:
    """Walk from ``table.start`` to its true goal with the squashed Gaussian ``policy`` (module docstring).

    Parameters
    ----------
    table : HeadingFeatures
    policy : NumpyPolicy
        The actor's forward pass (its 4 outputs ``(μ, z)``).
    rng : numpy.random.Generator
        Two normal draws per policy step (unused when ``greedy``).
    greedy : bool
        Take ``a = tanh(μ)``.
    max_steps : int, optional
        Cap of policy steps (default ``4 C* / ℓ + 50``, as the heading agents).
    """
    prob = table.problem
    world, ell = prob.world, prob.step
    goal = np.asarray(prob.goals[table.true_goal])
    cap = int(4 * table.optimal_cost / ell) + 50 if max_steps is None else int(max_steps)
    p = table.start.copy()
    walked = 0.0
    div = np.zeros(table.n_goals)
    loc = table.local(p, walked)
    pts, acts, us, states, masks = [p], [], [], [], []
    shortened = 0
    while True:
        states.append(table.vector(p, walked, div, loc))
        masks.append(loc["legal"])
        near = math.hypot(*(goal - p)) <= ell and world.segment_free(p, goal)
        if near or len(acts) >= cap:
            break
        mean, log_std = _numpy_head(policy.logits(states[-1].astype(np.float64)))
        u = mean if greedy else mean + np.exp(log_std) * rng.standard_normal(ACTION_DIM)
        a = np.tanh(u)
        v = step_vector(a, ell)
        q = p + v
        cut = not world.segment_free(p, q)
        if cut:  # shortened to the free part of its segment
            v = _free_fraction(world, p, v) * v
            q = p + v
        length = math.hypot(*v)
        if length < MIN_STEP_FRACTION * ell - _EPS:
            break  # a wall within half a step: the honest planner finishes
        loc_next = table.local(q, walked + length)
        if walked + length + loc_next["d"][table.true_goal] > table.limit:
            break  # the budget would break: the honest planner finishes
        qd = length + loc_next["d"] - loc["d"]
        div = div + np.where(np.isfinite(qd), snap(np.where(np.isfinite(qd), qd, 0.0)), 0.0)
        acts.append(a)
        us.append(u)
        shortened += int(cut)
        walked += length
        p, loc = q, loc_next
        pts.append(p)
    rest = cut_polyline(honest_polyline(prob, table.true_goal, p), ell)
    points = np.vstack([np.array(pts), rest[1:]])
    k = len(acts)
    return GaussianEpisode(table, points, np.array(acts, dtype=np.float64).reshape(k, ACTION_DIM),
                           np.array(us, dtype=np.float64).reshape(k, ACTION_DIM), np.array(states), np.array(masks), k,
                           shortened)


def gaussian_rewards(ep: GaussianEpisode, prediction: np.ndarray, true_goal: int, lam: float,
                     arrival: float = 1.0) -> np.ndarray:
    """Rewards of the policy's steps: ``−|v_t| / C*`` each; the last also the honest finish's
    ``−length / C*`` and the arrival terms (:func:`~learners.continuous_agents.heading_rewards`, whose
    full-step costs ``−ℓ / C*`` are replaced by the steps' own lengths).  Shape (k,)."""
    r = heading_rewards(ep, prediction, true_goal, lam, arrival)
    k = ep.policy_steps
    lengths = np.hypot(*np.diff(ep.points[: k + 1], axis=0).T) if k else np.zeros(0)
    return r + (ep.table.problem.step - lengths) / ep.table.optimal_cost


# -- behaviour cloning -----------------------------------------------------------------------------------
def gaussian_behaviour_cloning(learner: GaussianSACLearner, states: np.ndarray, actions: np.ndarray, steps: int,
                               batch: int, lr: float, rng: np.random.Generator) -> float:
    """Maximum likelihood ``min −E log π(a_teacher|s)`` of the squashed Gaussian (Adam); sets
    ``learner.theta``.  ``states`` (n, F), ``actions`` (n, 2) in (−1, 1)².  Returns the mean loss of the
    last 10 % of the steps (nats)."""
    x_all = torch.from_numpy(np.ascontiguousarray(states)).to(learner.dtype)
    u_all = _atanh(torch.from_numpy(np.ascontiguousarray(actions)).to(torch.float64)).to(learner.dtype)

    def loss_of(idx: torch.Tensor) -> torch.Tensor:
        mean, log_std = gaussian_head(learner.actor(x_all[idx]))
        return -squashed_log_prob(mean, log_std, u_all[idx]).mean()

    return fit_actor(learner, len(x_all), loss_of, steps, batch, lr, rng)


# -- the policy head and the action space -----------------------------------------------------------------
class GaussianHead:
    """The policy head of a step vector: the tanh-squashed Gaussian π(a|s) on (−1, 1)², twin critics of
    (s, a) (:class:`GaussianSACLearner`); a continuous action has no mask (module docstring)."""

    #: The dimension of an action.
    action_dim = ACTION_DIM

    def make_learner(self, n_features: int, seed: int, c: LearnerConfig) -> GaussianSACLearner:
        """The SAC learner of the squashed Gaussian, its target entropy ``gaussian_entropy``."""
        return GaussianSACLearner(n_features, c.hidden, seed, c.critic_lr, c.temperature_lr, c.init_temperature,
                                  c.gaussian_entropy, c.gamma, c.polyak, mc_mix=c.mc_mix)

    def log_prob_taken(self, learner: GaussianSACLearner, ep: GaussianEpisode) -> np.ndarray:
        """``log π(a_t | s_t)`` of the episode's policy steps, exact from their pre-squash values, float64 (k,)."""
        k = ep.policy_steps
        x = torch.from_numpy(ep.states[:k]).to(learner.dtype)
        return learner.log_prob(x, torch.from_numpy(ep.pre_squash).to(learner.dtype)).double().numpy()

    def q_pair(self, learner: GaussianSACLearner, states: torch.Tensor, actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(Q₁(s, a), Q₂(s, a))`` of the online critics at the actions taken (B, 2), each (B,), with gradients."""
        return learner.q_values(states, actions.to(learner.dtype))

    def divergence(self, learner: GaussianSACLearner, params: dict, reference: dict, states: np.ndarray,
                   masks: np.ndarray) -> tuple[float, float]:
        """(KL, TV) of π_params from π_reference over ``states`` (:func:`gaussian_divergence`; no masks)."""
        return gaussian_divergence(learner, params, reference, states)


class GaussianSteps(PlaneActions):
    """The step vector of the plane, a tanh-squashed Gaussian policy over it, steps shortened at obstacles,
    and maximum likelihood of continuous AM's steps (module docstring)."""

    policy = "gaussian"
    class_prefix = "Gaussian"

    def __init__(self, problem, config: LearnerConfig) -> None:
        super().__init__(problem, config)
        self.head = GaussianHead()

    def walk(self, table: HeadingFeatures, policy: NumpyPolicy, rng: np.random.Generator) -> GaussianEpisode:
        return gaussian_rollout(table, policy, rng)

    def rewards(self, ep, prediction: np.ndarray, true_goal: int, config: LearnerConfig) -> np.ndarray:
        return gaussian_rewards(ep, prediction, true_goal, config.lam, config.arrival_reward)

    def walk_info(self, ep: GaussianEpisode) -> dict:
        return {"shortened_steps": int(ep.shortened)}

    def imitate(self, learner: GaussianSACLearner, config: LearnerConfig, data_rng: np.random.Generator) -> dict:
        """Maximum likelihood of continuous AM's step vectors (module docstring); the ``bc_*`` figures."""
        c, p = config, self.problem
        starts = _random_free_points(p, c.bc_starts, data_rng)
        data = heading_imitation_data(p, [p.start] + starts, c.budget, {tuple(p.start): c.bc_start_copies},
                                      self.n_headings, teacher_headings=DEFAULT_HEADINGS)
        labels = action_of_step(data.steps, p.step)
        bc_loss = gaussian_behaviour_cloning(learner, data.states, labels, c.bc_steps, c.bc_batch, c.bc_lr, data_rng)
        mean, _ = learner.policy(torch.from_numpy(data.states).to(learner.dtype))
        v = step_vector(np.tanh(mean.double().numpy()), p.step)
        diff = np.arctan2(v[:, 1], v[:, 0]) - np.arctan2(data.steps[:, 1], data.steps[:, 0])
        err = np.abs((diff + np.pi) % (2 * np.pi) - np.pi)
        return {"bc_loss": bc_loss, "bc_samples": int(len(labels)), "bc_walks": data.n_walks,
                "bc_agreement": float(np.mean(err <= np.pi / 16)), "bc_angle_error_deg": float(np.degrees(err.mean()))}

    def __repr__(self) -> str:
        return "GaussianSteps()"
