"""Deceptive Meta Planning (DeMP; paper, "Deceptive Meta Planning", Algorithm 1).

DeMP acts like the naive adapter within blocks of M episodes — after each episode it takes the
episode-level step ``θ(k+1) = θ(k) − α ∇_θ L(k)(θ(k))`` and walks the next episode with θ(k+1) — and
after every block it takes the meta-level step

    θ(0) ← θ(0) − β ∇_{θ(0)} L(M)(θ(M)(θ(0)))

where θ(M)(θ(0)) is the chain of the block's episode-level steps as a function of the block's initial
parameters.  The meta-gradient is :func:`learners.meta.meta_gradient_report` (the one implementation,
checked against finite differences in the tests): it re-runs the block's steps functionally from θ(0)
as leaves, on the data each step saw (the states, and the critics' ``min_i Q_i`` and the temperature of
that moment, held fixed), and differentiates through them (second order; ``first_order=True`` detaches
the inner gradients).  The walks of the block use the same steps taken without a graph; with a plain
SGD or a functional Adam inner optimiser (``actor_optimizer``, its moments started afresh with every
block) both give the same θ(k).

Variants (``learners.config.LearnerConfig``):

* ``meta_query="block"`` (default): L(M) on the policy states of the block's own episodes, with the
  critics after the block.  ``"next"``: one more episode is walked with θ(M) after the block, and L(M)
  is the actor loss on its policy states (the query set of MAML); a cycle then has M + 1 episodes.
* ``meta_optimizer="sgd"`` (default, the paper's equation): ``θ(0) ← θ(0) − β g``; ``"adam"``: an Adam step
  at learning rate β on the meta-gradient g (MAML's outer loop), its moments kept across blocks.
* ``meta_carry=False`` (default, Algorithm 1): the next block starts from the meta-updated θ(0); the
  block's adaptations are used for acting and then discarded.  ``True``: it starts from
  ``θ(M) − β ∇_{θ(0)} L(M)``, carrying the adaptation forward.

In the second-order variant every meta-update also measures the cosine and the norm ratio between the
second-order and the first-order meta-gradient (``meta_log``; the next episode's record).
"""

from __future__ import annotations

import time

import torch

from dpp.errors import TrainingError
from dpp.problem import Problem

from .action_space import ActionSpace
from .agents import SACAgent, _plain_opt_state
from .config import LearnerConfig
from .meta import alignment, detach_state, leaf_copy, make_optimizer, meta_gradient_report
from .sac import ActorBatch

__all__ = ["DeMPAgent"]


class DeMPAgent(SACAgent):
    """Deceptive Meta Planning: episode-level adaptation within blocks of M episodes and a meta-level
    update of the block's initial parameters θ(0) (module docstring)."""

    name = "demp"

    def __init__(self, problem: Problem, config: LearnerConfig | None = None, seed: int = 0, pretrain: bool = True,
                 action: ActionSpace | None = None) -> None:
        super().__init__(problem, config, seed, pretrain, action)
        if self.config.first_order:
            self.name = "demp-fo"
        self.meta_optimizer = make_optimizer(self.config.meta_optimizer, self.config.beta)
        self._meta_state: dict | None = None  # the meta-level optimiser's state (Adam moments), across blocks
        self._reset_block()

    def _reset_block(self) -> None:
        self._theta0: dict[str, torch.Tensor] | None = None  # θ(0) of the running block (detached)
        self._steps: list[ActorBatch] = []  # the data of every episode-level step of the block, in order
        self._own: list[tuple[torch.Tensor, torch.Tensor]] = []  # the block's policy states and masks
        self._block_state: dict | None = None  # the inner optimiser's state within the block
        self._block_episodes = 0
        self._awaiting_query = False

    def describe(self) -> dict:
        if not self.action.names_demp_variant:
            return super().describe()
        return {**super().describe(), "variant": "first-order" if self.config.first_order else "second-order"}

    def _actor_update(self, ep) -> dict:
        c = self.config
        if self._theta0 is None:  # a block starts from the parameters that walked its first episode
            self._theta0 = {k: v.detach().clone() for k, v in self.learner.theta.items()}
        if self._awaiting_query:  # this episode was walked with θ(M): its states are L(M)'s data
            return self._meta_update(self._episode_batch(ep))
        batches = self._actor_batches(ep)
        theta, state, info = self._adapt(self.learner.theta, batches, self._block_state)
        self.learner.theta = {k: v.detach() for k, v in theta.items()}
        self._block_state = None if state is None else detach_state(state)
        self._steps.extend(batches)
        k = ep.policy_steps
        self._own.append((torch.from_numpy(ep.states[:k]).to(self.learner.dtype), torch.from_numpy(ep.masks[:k])))
        self._block_episodes += 1
        if self._block_episodes == c.meta_episodes:
            if c.meta_query == "next":
                self._awaiting_query = True
            else:
                states = torch.cat([s for s, _ in self._own])
                masks = torch.cat([m for _, m in self._own])
                info.update(self._meta_update(self.learner.actor_batch(states, masks)))
        return info

    def _meta_update(self, meta_batch: ActorBatch) -> dict:
        c = self.config
        t0 = time.perf_counter()
        theta0 = self._theta0
        entry: dict = {"episode": self.episodes, "block_states": int(sum(len(s) for s, _ in self._own)),
                       "meta_batch_states": len(meta_batch)}
        new = {k: v.clone() for k, v in theta0.items()}
        if len(meta_batch):
            rep = meta_gradient_report(leaf_copy(theta0), self.learner.loss, self._steps, meta_batch,
                                       first_order=c.first_order, optimizer=self.optimizer,
                                       with_first_order=bool(self._steps))
            base = rep.theta_m if c.meta_carry else theta0
            if self._meta_state is None:
                self._meta_state = self.meta_optimizer.init(theta0)
            new, self._meta_state = self.meta_optimizer.step(base, rep.grad, self._meta_state)
            new = {k: v.detach() for k, v in new.items()}
            entry["meta_loss"] = rep.loss
            entry["meta_grad_norm"] = rep.norm
            if rep.first_order_grad is not None:
                cos, ratio = alignment(rep.grad, rep.first_order_grad)
                entry["meta_cos_first_order"] = cos
                entry["meta_norm_ratio"] = ratio
        elif c.meta_carry:
            new = {k: v.detach().clone() for k, v in self.learner.theta.items()}
        self.learner.theta = new
        self._reset_block()
        self.timings["meta_update_s"] += time.perf_counter() - t0
        self.meta_log.append(entry)
        # the figures join the record of the episode whose feedback made the update (episode_info), once
        return {k: v for k, v in entry.items() if k != "episode"}

    # -- persistence (a block in progress: θ(0) and every step's data, no graph) ---------------------
    def _extra_state(self) -> dict:
        meta = _plain_opt_state(self._meta_state)
        if self._theta0 is None:
            return {"theta0": None, "meta_state": meta}
        return {"meta_state": meta, "theta0": {k: v.clone() for k, v in self._theta0.items()},
                "steps": [b.to_state() for b in self._steps],
                "own": [{"states": s, "masks": m} for s, m in self._own],
                "block_state": _plain_opt_state(self._block_state),
                "block_episodes": self._block_episodes, "awaiting_query": self._awaiting_query}

    def _load_extra_state(self, d: dict) -> None:
        self._reset_block()
        self._meta_state = _plain_opt_state(d.get("meta_state"))
        if d.get("theta0") is None:
            return
        if "steps" not in d:
            raise TrainingError("this DeMP agent file was saved mid-block by an older version; finish the block "
                                "with that version or start the run afresh")
        self._theta0 = {k: v.clone() for k, v in d["theta0"].items()}
        self._steps = [self.learner.batch_type.from_state(b) for b in d["steps"]]
        self._own = [(o["states"], o["masks"]) for o in d["own"]]
        self._block_state = _plain_opt_state(d["block_state"])
        self._block_episodes = int(d["block_episodes"])
        self._awaiting_query = bool(d["awaiting_query"])
