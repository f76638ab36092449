"""The learned RDPP agents: the naive adapter (baseline 4 of the paper) and DeMP.

Both are agents of the RDPP protocol (``plan(problem, rng) -> Trajectory`` and ``feedback(fb)``), on
one discrete SAC (``learners.sac``) initialised as a pretrained DPP agent (``learners.imitation``:
behaviour cloning of AM, critic warm start).  They differ only in how the actor's parameters move.

After every episode, both
1. fill in the episode's rewards (``imitation.episode_rewards``: ``−c/C*`` per move; on arrival
   ``r(G*) + (1 − P(G*|ζ)) r(G*) − λ KL(O(ζ) ‖ Unif(G))`` from the observer's prediction they were given)
   and append its transitions to the replay buffer;
2. take ``critic_updates`` ordinary SAC steps of the twin critics and the temperature on replay batches
   (Adam; Polyak targets).  These are outside DeMP's meta-graph: the critics and the temperature are
   the "environment" of the actor's losses, which see ``min_i Q_i`` of that moment as constants;
3. take the episode-level actor step ``θ(k+1) = θ(k) − α ∇_θ L(k)(θ(k))`` (``inner_steps`` plain
   gradient steps), ``L(k)`` being the SAC actor loss on the states where the policy chose the move in
   that episode (the honest planner's finishing moves are in the buffer but not in ``L(k)``).

:class:`NaiveAgent` keeps θ(k+1) and goes on: episode-level updates only.  :class:`DeMPAgent` computes
θ(k+1) functionally with ``create_graph=True`` and, after every M episodes, takes the meta-level step
``θ(0) ← θ(0) − β ∇_{θ(0)} L(M)(θ(M)(θ(0)))``, ``L(M)`` the actor loss at θ(M) on all the block's
policy states with the critics of that moment; the next block starts from the new θ(0), so the
episode-level adaptations of a block are used for acting in the block and then discarded (paper,
Algorithm 1).  With ``first_order=True`` the inner gradients are detached (the Hessian terms dropped).
In the second-order variant every meta-update also measures the cosine and the norm ratio between the
second-order and the first-order meta-gradient (``meta_log``; the next trajectory's ``info``).

The agent never reads the observer: it is built from the problem alone, and :func:`read_feedback`
takes exactly the protocol's six feedback fields, copies the prediction into a NumPy array (so no
autograd path into the observer's parameters can exist) and refuses feedback that carries more (an
observer object, or a prediction attached to an autograd graph).
"""

from __future__ import annotations

import hashlib
import io
import os
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import torch

from dpp.errors import DPPError, TrainingError
from dpp.interfaces import Feedback
from dpp.problem import Problem
from dpp.trajectory import Trajectory
from observers.lstm import plain_rng_state, restore_rng_state, save_atomically

from .buffer import ReplayBuffer
from .config import LearnerConfig
from .features import FeatureCache, n_features
from .imitation import behaviour_cloning, episode_rewards, fidelity, imitation_data, random_starts, warm_start_critics
from .meta import adapt, alignment, leaf_copy
from .networks import NumpyPolicy
from .rollout import Episode, rollout
from .sac import ActorBatch, SACLearner, check_finite

__all__ = ["read_feedback", "SACAgent", "NaiveAgent", "DeMPAgent", "AGENT_FILE_FORMAT", "load_agent",
           "make_naive", "make_demp", "make_demp_fo"]

#: Format tag of saved agent files.
AGENT_FILE_FORMAT = "dpp-learner/1"

_FEEDBACK_FIELDS = ("episode", "problem", "trajectory", "alpha", "prefix_steps", "prediction")
_OBSERVER_LIKE = ("observer", "phi", "observer_params", "net", "model")


def read_feedback(fb, n_goals: int) -> Feedback:
    """Check and copy the protocol's feedback (run-time check that the agent sees only that).

    Raises
    ------
    TrainingError
        The feedback lacks a field, carries an observer-like attribute, or its prediction is a tensor
        attached to an autograd graph, or not ``n_goals`` finite probabilities.
    """
    missing = [k for k in _FEEDBACK_FIELDS if not hasattr(fb, k)]
    if missing:
        raise TrainingError(f"feedback {type(fb).__name__} lacks {missing}; pass the protocol's Feedback")
    leak = [k for k in _OBSERVER_LIKE if hasattr(fb, k)]
    if leak:
        raise TrainingError(f"feedback carries {leak}: the agent must see only the observer's prediction, never the observer")
    pred = fb.prediction
    if isinstance(pred, torch.Tensor):
        if pred.requires_grad or pred.grad_fn is not None:
            raise TrainingError("the feedback's prediction is attached to an autograd graph (the observer's parameters); "
                                "pass a detached array")
        pred = pred.numpy()
    pred = np.array(pred, dtype=np.float64).reshape(-1)
    if pred.shape != (n_goals,) or not np.all(np.isfinite(pred)) or np.any(pred < 0) or abs(pred.sum() - 1) > 1e-6:
        raise TrainingError(f"the feedback's prediction {pred!r} is not a distribution over the {n_goals} goals")
    return Feedback(int(fb.episode), fb.problem, fb.trajectory, float(fb.alpha), int(fb.prefix_steps), pred)


def _problem_key(problem: Problem) -> dict:
    return {
        "terrain_sha1": hashlib.sha1(np.ascontiguousarray(problem.grid.terrain).tobytes()).hexdigest()[:16],
        "width": problem.grid.width, "height": problem.grid.height,
        "goals": [list(g) for g in problem.goals], "start": list(problem.start),
        "true_goal": problem.true_goal, "diagonal_cost": problem.diagonal_cost,
    }


class SACAgent:
    """The shared machinery of the learned agents (module docstring); subclasses define
    :meth:`_actor_update`.

    Parameters
    ----------
    problem : Problem
        The map, the candidate goals and the start of the protocol (episodes may change the true goal).
    config : LearnerConfig, optional
    seed : int
        Seeds the networks, the imitation data, the warm start and the replay sampling.
    pretrain : bool
        Run the behaviour cloning and the critic warm start now (False: untrained, e.g. before :meth:`load`).

    Attributes
    ----------
    learner : SACLearner
    buffer : ReplayBuffer
    pretrain_report : dict
        Behaviour-cloning loss, fidelity figures (``imitation.fidelity``), warm-start loss, seconds.
        The fidelity figures also go into the first episode's trajectory ``info`` (``bc_*`` keys), so
        they are in the first record of a protocol run.
    timings : dict
        Accumulated seconds: ``rollout_s``, ``critic_s``, ``episode_update_s``, ``meta_update_s``.
    meta_log : list of dict
        One entry per meta-update (DeMP).
    """

    name = "sac"

    def __init__(self, problem: Problem, config: LearnerConfig | None = None, seed: int = 0, pretrain: bool = True) -> None:
        self.problem = problem
        self.config = config or LearnerConfig()
        self.config.validate()
        self.seed = int(seed)
        init_s, data_s, warm_s, replay_s, held_s = np.random.SeedSequence(self.seed, spawn_key=(7,)).spawn(5)
        self.features = FeatureCache(problem)
        c = self.config
        self.n_features = n_features(problem.n_goals)
        self.learner = SACLearner(self.n_features, c.hidden, int(init_s.generate_state(1)[0]), c.critic_lr, c.temperature_lr,
                                  c.init_temperature, c.target_entropy, c.gamma, c.polyak)
        self.buffer = ReplayBuffer(c.buffer_size, self.n_features)
        self._rng = np.random.default_rng(replay_s)
        self._pending: Episode | None = None
        self._last_info: dict = {}
        self.episodes = 0
        self.timings: dict[str, float] = defaultdict(float)
        self.meta_log: list[dict] = []
        self.pretrain_report: dict = {}
        if pretrain:
            self._pretrain(np.random.default_rng(data_s), np.random.default_rng(warm_s), np.random.default_rng(held_s))
        self._policy = NumpyPolicy(self.learner.theta)

    # -- pretraining -------------------------------------------------------------------------------
    def _pretrain(self, data_rng, warm_rng, held_rng) -> None:
        c, p = self.config, self.problem
        t0 = time.perf_counter()
        starts = random_starts(p, c.bc_starts, data_rng, exclude=[p.start])
        data = imitation_data(p, self.features, [p.start] + starts, c.init, {tuple(p.start): c.bc_start_copies})
        bc_loss = behaviour_cloning(self.learner, data, c.bc_steps, c.bc_batch, c.bc_lr, data_rng)
        t1 = time.perf_counter()
        held = random_starts(p, 20, held_rng, exclude=[p.start] + starts)
        fid = fidelity(p, self.features, self.learner.theta, c.init, held, c.budget)
        t2 = time.perf_counter()
        warm = warm_start_critics(self.learner, p, self.features, c, warm_rng)
        self.pretrain_report = {"bc_loss": bc_loss, "bc_samples": int(data.actions.size), "bc_walks": data.n_walks,
                                "bc_s": t1 - t0, "warm_loss": warm, "warm_s": time.perf_counter() - t2, "fidelity": fid}

    # -- the protocol ------------------------------------------------------------------------------
    def describe(self) -> dict:
        """Every setting, for the run header (resume refuses a run with other settings)."""
        return {"class": type(self).__name__, "method": self.name, "format": AGENT_FILE_FORMAT, "seed": self.seed,
                "features": self.n_features, **self.config.to_dict()}

    def _check_problem(self, problem: Problem) -> None:
        same = (problem.grid is self.problem.grid or np.array_equal(problem.grid.terrain, self.problem.grid.terrain)) \
            and problem.goals == self.problem.goals and problem.diagonal_cost == self.problem.diagonal_cost
        if not same:
            raise DPPError(f"this agent was built for {self.problem!r}; it cannot plan on {problem!r} (other map or goals)")

    def plan(self, problem: Problem, rng: np.random.Generator) -> Trajectory:
        """Sample a walk with the current policy, finished by the honest planner within the budget."""
        self._check_problem(problem)
        t0 = time.perf_counter()
        ep = rollout(self.features.for_problem(problem), self._policy, rng, self.config.budget)
        self.timings["rollout_s"] += time.perf_counter() - t0
        self._pending = ep
        info = {"policy_steps": ep.policy_steps, "planner_steps": ep.planner_steps,
                "planner_from": ep.policy_steps if ep.planner_steps else -1,
                "temperature": self.learner.alpha, **self._last_info}
        self._last_info = {}
        if self.episodes == 0 and self.pretrain_report:  # the imitation figures, once, in the first record
            fid = self.pretrain_report["fidelity"]
            info.update({f"bc_{k}": v for k, v in fid.items() if isinstance(v, (bool, int, float))})
            info["bc_loss"] = self.pretrain_report["bc_loss"]
        return Trajectory.from_flat(problem.grid, ep.flat, info)

    def feedback(self, fb) -> None:
        """Learn from the episode just planned and the observer's prediction (module docstring)."""
        view = read_feedback(fb, self.problem.n_goals)
        ep = self._pending
        if ep is None:
            raise TrainingError("feedback() without a preceding plan(); the protocol calls plan, then feedback")
        if view.trajectory.cells.shape[0] != ep.flat.size or not np.array_equal(view.trajectory.flat(self.problem.grid), ep.flat):
            raise TrainingError("the feedback is about another trajectory than the one this agent planned "
                                "(the protocol cut it?); the budget must not exceed the protocol's step cap")
        self._pending = None
        c = self.config
        rewards = episode_rewards(ep, view.prediction, view.true_goal, c.lam, c.arrival_reward)
        dones = np.zeros(ep.n_steps)
        dones[-1] = 1.0
        self.buffer.add(ep.states[:-1], ep.actions, rewards, ep.states[1:], dones, ep.masks[:-1], ep.masks[1:])
        t0 = time.perf_counter()
        self.learner.update_critics(self.buffer, c.critic_updates, c.batch_size, self._rng)
        t1 = time.perf_counter()
        self.timings["critic_s"] += t1 - t0
        k = ep.policy_steps
        batch = self.learner.actor_batch(torch.from_numpy(ep.states[:k]), torch.from_numpy(ep.masks[:k]))
        self._actor_update(batch)
        self._policy = NumpyPolicy(self.learner.theta)
        self.episodes += 1

    def _episode_step(self, batch: ActorBatch, first_order: bool = True) -> None:
        """θ ← θ − α ∇L(k)(θ) (``inner_steps`` times), outside any graph; an episode without policy
        moves leaves θ."""
        if len(batch) == 0 or self.config.alpha == 0:
            return
        t0 = time.perf_counter()
        theta = adapt(leaf_copy(self.learner.theta), self.learner.loss, batch, self.config.alpha,
                      self.config.inner_steps, first_order)
        self.learner.theta = {k: v.detach() for k, v in theta.items()}
        self.timings["episode_update_s"] += time.perf_counter() - t0

    def _actor_update(self, batch: ActorBatch) -> None:
        raise NotImplementedError

    # -- persistence -------------------------------------------------------------------------------
    def _extra_state(self) -> dict:
        return {}

    def _load_extra_state(self, d: dict) -> None:
        pass

    def state_dict(self) -> dict:
        """Everything that determines the agent's future behaviour (tensors and plain containers)."""
        if self._pending is not None:
            raise TrainingError("cannot save an agent between plan() and feedback(); save it after the feedback")
        return {
            "format": AGENT_FILE_FORMAT, "class": type(self).__name__, "config": self.config.to_dict(), "seed": self.seed,
            "problem": _problem_key(self.problem), "learner": self.learner.state_dict(), "buffer": self.buffer.state_dict(),
            "rng_state": plain_rng_state(self._rng.bit_generator.state), "episodes": self.episodes,
            "meta_log": [dict(m) for m in self.meta_log], "pretrain_report": _plain(self.pretrain_report),
            "extra": self._extra_state(),
        }

    def load_state_dict(self, d: dict) -> None:
        self.learner.load_state_dict(d["learner"])
        self.buffer.load_state_dict(d["buffer"])
        self._rng.bit_generator.state = restore_rng_state(d["rng_state"])
        self.episodes = int(d["episodes"])
        self.meta_log = [dict(m) for m in d["meta_log"]]
        self.pretrain_report = dict(d["pretrain_report"])
        self._load_extra_state(d["extra"])
        self._policy = NumpyPolicy(self.learner.theta)

    def save(self, path: str | os.PathLike) -> None:
        """Write the agent to one file, loadable with ``torch.load(path, weights_only=True)``."""
        save_atomically(self.state_dict(), path)

    @classmethod
    def load(cls, path: str | os.PathLike, problem: Problem) -> "SACAgent":
        """Load an agent saved by :meth:`save` for ``problem`` (same map, goals and start).

        Raises
        ------
        TrainingError
            Missing or foreign file, another agent class, or another problem.
        """
        path = Path(path)
        if not path.is_file():
            raise TrainingError(f"agent file {str(path)!r} not found")
        try:
            d = torch.load(path, map_location="cpu", weights_only=True)
        except Exception as exc:
            raise TrainingError(f"{path}: not a loadable agent file ({type(exc).__name__})") from None
        return cls._from_state(d, problem, str(path))

    @classmethod
    def _from_state(cls, d: dict, problem: Problem, where: str = "state") -> "SACAgent":
        if not isinstance(d, dict) or d.get("format") != AGENT_FILE_FORMAT:
            raise TrainingError(f"{where}: not a {AGENT_FILE_FORMAT} agent file")
        if d["class"] != cls.__name__ and cls is not SACAgent:
            raise TrainingError(f"{where} holds a {d['class']}, not a {cls.__name__}")
        if d["problem"] != _problem_key(problem):
            raise TrainingError(f"{where}: the agent was built for another problem ({d['problem']}); pass that problem")
        klass = _AGENT_CLASSES[d["class"]] if cls is SACAgent else cls
        agent = klass(problem, LearnerConfig.from_dict(d["config"]), int(d["seed"]), pretrain=False)
        agent.load_state_dict(d)
        return agent

    def clone(self) -> "SACAgent":
        """An independent copy (through :meth:`state_dict`, so a DeMP block's graph is rebuilt)."""
        buf = io.BytesIO()
        torch.save(self.state_dict(), buf)
        buf.seek(0)
        return type(self)._from_state(torch.load(buf, weights_only=True), self.problem)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(problem={self.problem.name!r}, episodes={self.episodes}, seed={self.seed})"


class NaiveAgent(SACAgent):
    """Baseline 4 of the paper: the same SAC and initialisation as DeMP, the observer's P(G*) in the
    reward, ordinary updates after each episode (critics, temperature, and the episode-level actor step
    θ ← θ − α ∇L(k)(θ), kept), nothing else."""

    name = "naive"

    def _actor_update(self, batch: ActorBatch) -> None:
        self._episode_step(batch, first_order=True)  # no meta-graph: the plain step


class DeMPAgent(SACAgent):
    """Deceptive Meta Planning: episode-level adaptation within blocks of M episodes and a meta-level
    update of the block's initial parameters θ(0) (module docstring)."""

    name = "demp"

    def __init__(self, problem: Problem, config: LearnerConfig | None = None, seed: int = 0, pretrain: bool = True) -> None:
        super().__init__(problem, config, seed, pretrain)
        if self.config.first_order:
            self.name = "demp-fo"
        self._theta0: dict[str, torch.Tensor] | None = None
        self._block: list[ActorBatch] = []

    def describe(self) -> dict:
        return {**super().describe(), "variant": "first-order" if self.config.first_order else "second-order"}

    def _actor_update(self, batch: ActorBatch) -> None:
        c = self.config
        if self._theta0 is None:  # a block starts: θ(0) as leaves of the meta-graph
            self._theta0 = leaf_copy(self.learner.theta)
            self.learner.theta = dict(self._theta0)
        t0 = time.perf_counter()
        if len(batch) and c.alpha > 0:
            self.learner.theta = adapt(self.learner.theta, self.learner.loss, batch, c.alpha, c.inner_steps, c.first_order)
        self.timings["episode_update_s"] += time.perf_counter() - t0
        self._block.append(batch)
        if len(self._block) == c.meta_episodes:
            self._meta_update()

    def _meta_update(self) -> None:
        c = self.config
        t0 = time.perf_counter()
        theta0, theta_m = self._theta0, self.learner.theta
        nonempty = [b for b in self._block if len(b)]
        entry: dict = {"episode": self.episodes, "block_states": int(sum(len(b) for b in nonempty))}
        new = {k: v.detach().clone() for k, v in theta0.items()}
        if nonempty:
            states = torch.cat([b.states for b in nonempty])
            meta_batch = self.learner.actor_batch(states, torch.cat([b.masks for b in nonempty]))
            loss = check_finite(self.learner.loss(theta_m, meta_batch), "meta-level actor loss")
            names = list(theta0)
            want_fo = not c.first_order and any(theta_m[k] is not theta0[k] for k in names)
            inputs = [theta0[k] for k in names] + ([theta_m[k] for k in names] if want_fo else [])
            grads = torch.autograd.grad(loss, inputs, allow_unused=True)
            g0 = {k: (torch.zeros_like(theta0[k]) if g is None else g) for k, g in zip(names, grads[:len(names)])}
            for k in names:
                check_finite(g0[k], "meta-gradient")
                new[k] = new[k] - c.beta * g0[k]
            entry["meta_loss"] = float(loss.detach())
            entry["meta_grad_norm"] = float(torch.cat([g.reshape(-1) for g in g0.values()]).norm())
            if want_fo:
                g_fo = dict(zip(names, grads[len(names):]))
                cos, ratio = alignment(g0, g_fo)
                entry["meta_cos_first_order"] = cos
                entry["meta_norm_ratio"] = ratio
        self.learner.theta = new
        self._theta0 = None
        self._block = []
        self.timings["meta_update_s"] += time.perf_counter() - t0
        self.meta_log.append(entry)
        self._last_info = {k: v for k, v in entry.items() if k != "episode"}

    def _extra_state(self) -> dict:
        if self._theta0 is None:
            return {"theta0": None, "block": []}
        return {"theta0": {k: v.detach().clone() for k, v in self._theta0.items()},
                "block": [{"states": b.states, "masks": b.masks, "qmin": b.qmin, "alpha": b.alpha} for b in self._block]}

    def _load_extra_state(self, d: dict) -> None:
        self._theta0, self._block = None, []
        if d.get("theta0") is None:
            return
        # rebuild the block's meta-graph: θ(0) as leaves, then the same episode-level steps again
        self._theta0 = leaf_copy(d["theta0"])
        self._block = [ActorBatch(b["states"], b["masks"], b["qmin"], float(b["alpha"])) for b in d["block"]]
        theta = dict(self._theta0)
        c = self.config
        for b in self._block:
            if len(b) and c.alpha > 0:
                theta = adapt(theta, self.learner.loss, b, c.alpha, c.inner_steps, c.first_order)
        self.learner.theta = theta


_AGENT_CLASSES = {"NaiveAgent": NaiveAgent, "DeMPAgent": DeMPAgent}


def load_agent(path: str | os.PathLike, problem: Problem) -> SACAgent:
    """Load a saved :class:`NaiveAgent` or :class:`DeMPAgent` (whichever the file holds)."""
    return SACAgent.load(path, problem)


def _plain(obj):
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.floating,)):
        return float(obj)
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    if obj is None or isinstance(obj, (bool, int, float, str)):
        return obj
    return str(obj)


# -- factories by name (the registry of the repeated game refers to these by "module:function", so that
# worker processes of the experiment runner can build the agents from a picklable reference) --------
def make_naive(problem: Problem, seed: int = 0, **overrides) -> NaiveAgent:
    """The naive adapter with the default :class:`LearnerConfig`, changed by ``overrides`` (its fields)."""
    return NaiveAgent(problem, LearnerConfig().replace(**overrides), seed)


def make_demp(problem: Problem, seed: int = 0, **overrides) -> DeMPAgent:
    """DeMP (second-order meta-gradient) with the default :class:`LearnerConfig` (M = 2, α = 1e-3, β = 1e-4),
    changed by ``overrides`` (its fields, e.g. ``meta_episodes=4``)."""
    return DeMPAgent(problem, LearnerConfig().replace(**overrides), seed)


def make_demp_fo(problem: Problem, seed: int = 0, **overrides) -> DeMPAgent:
    """DeMP's first-order variant (the Hessian terms of the meta-gradient dropped), changed by ``overrides``."""
    return DeMPAgent(problem, LearnerConfig(first_order=True).replace(**overrides), seed)
