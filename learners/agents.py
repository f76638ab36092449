"""The learned RDPP agent: one SAC agent, acting through an action-space strategy, with three update
rules — the naive adapter (baseline 4 of the paper), the frozen control and DeMP (``learners.demp``).

:class:`SACAgent` is the agent, written once: the protocol (``plan(problem, rng) -> trajectory`` and
``feedback(fb)``), the rewards' soft returns, the replay, the critic steps, the episode-level actor step,
the learning diagnostics, persistence and cloning.  What depends on the domain and the kind of action is
in the :class:`~learners.action_space.ActionSpace` it holds (``agent.action``; chosen by
:func:`learners.actions.action_strategy`): the grid's 8 moves (``GridMoves``), 16 headings in the plane
(``Headings``) or a step vector (``GaussianSteps``), a graph node's out-edges (``OutEdges``,
``learners.graph_agents``), each with its policy head (``agent.head``: a masked
categorical or a tanh-squashed Gaussian), features, rollout, rewards and imitation.  The subclasses
differ only in how the actor's parameters move (:meth:`SACAgent._actor_update`): :class:`NaiveAgent`,
:class:`FrozenAgent`, :class:`learners.demp.DeMPAgent`.  Every agent starts as a pretrained DPP agent
(behaviour cloning of AM, critic warm start: ``learners.imitation``, ``Headings.imitate``,
``GaussianSteps.imitate``, ``OutEdges.pretrain``).

After every episode, a learning agent
1. fills in the episode's rewards (``imitation.episode_rewards``: ``−c/C*`` per move; on arrival
   ``r(G*) + (1 − P(G*|ζ)) r(G*) − λ KL(O(ζ) ‖ Unif(G))`` from the observer's prediction it was given)
   and appends its transitions, with the soft Monte-Carlo return each earned, to the replay buffer;
2. takes ``critic_updates`` ordinary SAC steps of the twin critics and the temperature on replay batches
   (Adam; Polyak targets; the target optionally mixed with the Monte-Carlo return, ``mc_mix``).  These
   are outside DeMP's meta-graph: the critics and the temperature are the "environment" of the actor's
   losses, which see ``min_i Q_i`` of that moment as constants;
3. takes the episode-level actor step ``θ(k+1) = θ(k) − α ∇_θ L(k)(θ(k))`` (``inner_steps`` steps of a
   functional optimiser, ``learners.meta``: plain SGD as the paper's equation, or Adam), ``L(k)`` the SAC
   actor loss on the states where the policy chose the move in that episode (``actor_data="episode"``,
   the paper; the honest planner's finishing moves are in the buffer but not in ``L(k)``) or on fresh
   replay batches (``actor_data="replay"``, standard SAC practice).

:class:`NaiveAgent` keeps θ(k+1) and goes on: episode-level updates only.  :class:`FrozenAgent` is the
control every learner is measured against: the same imitation-initialised policy (same seed, same
θ(0)), sampled, never updated.  :class:`learners.demp.DeMPAgent` adds the meta-level update.

Learning diagnostics (``learners.diagnostics``) go into every episode's record (``info``): of the
policy that walked the episode, over the states it visited, the mean KL and total variation from the
run's initial policy (``kl_init``, ``tv_init``) and from the previous episode's (``kl_prev``,
``tv_prev``), the parameter distances (``theta_dist_init``, ``theta_dist_prev``); of the update after
it, the actor loss before and after (``actor_loss``, ``actor_loss_after``), the temperature
(``temperature``), the episode's soft return (``return``) and the critics' explained variance of the
returns the episode earned, measured before they trained on it (``critic_ev``).

The agent never reads the observer: it is built from the problem alone, and :func:`read_feedback`
takes exactly the protocol's six feedback fields, copies the prediction into a NumPy array (so no
autograd path into the observer's parameters can exist) and refuses feedback that carries more (an
observer object, or a prediction attached to an autograd graph).
"""

from __future__ import annotations

import io
import os
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import torch

from dpp.errors import DPPError, TrainingError
from dpp.fileio import plain_rng_state, restore_rng_state, torch_save_atomic
from dpp.fileio import to_plain as _plain
from dpp.interfaces import Feedback
from dpp.problem import Problem

from .action_space import ActionSpace
from .actions import action_strategy
from .config import LearnerConfig, profile_config
from .diagnostics import explained_variance, parameter_distance
from .imitation import soft_returns
from .meta import adapt_sequence, detach_state, leaf_copy, make_optimizer
from .networks import NumpyPolicy
from .sac import ActorBatch

__all__ = ["read_feedback", "SACAgent", "NaiveAgent", "FrozenAgent", "AGENT_FILE_FORMAT", "learner_config"]

#: Format tag of saved agent files.
AGENT_FILE_FORMAT = "dpp-learner/2"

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


def learner_config(profile: str = "paper", **overrides) -> LearnerConfig:
    """The :class:`LearnerConfig` of a named profile (``learners.config.PROFILES``) changed by ``overrides``."""
    return profile_config(profile).replace(**overrides)


#: The agent classes by name (filled by subclassing), for loading a file of any of them.
_AGENT_CLASSES: dict[str, type] = {}


class SACAgent:
    """The learned agent (module docstring): one discrete or continuous SAC, acting through an action
    space; subclasses define the actor's update (:meth:`_actor_update`).

    Parameters
    ----------
    problem : Problem or ContinuousProblem
        The map, the candidate goals and the start of the protocol (episodes may change the true goal).
    config : LearnerConfig, optional
    seed : int
        Seeds the networks, the imitation data, the warm start and the replay sampling.  Agents of any
        class built with the same seed and the same cloning settings start from the same θ(0).
    pretrain : bool
        Run the behaviour cloning and the critic warm start now (False: untrained, e.g. before :meth:`load`).
    action : ActionSpace, optional
        The action space and policy head (:mod:`learners.action_space`); default
        :func:`learners.actions.action_strategy` of the problem and ``config``.

    Attributes
    ----------
    action : ActionSpace
    head : CategoricalHead or GaussianHead
        ``action.head``.
    learner : SACLearner
    buffer : ReplayBuffer
    theta_init : dict of Tensor
        The actor's parameters at the start of the run (after the imitation), the reference of ``kl_init``.
    pretrain_report : dict
        Behaviour-cloning loss, fidelity or agreement figures, warm-start loss, seconds.  The imitation
        figures also go into the first episode's trajectory ``info`` (``bc_*`` keys), so they are in the
        first record of a protocol run.
    timings : dict
        Accumulated seconds: ``rollout_s``, ``critic_s``, ``episode_update_s``, ``meta_update_s``.
    meta_log : list of dict
        One entry per meta-update (DeMP).

    Raises
    ------
    DPPError
        ``action`` or the settings' ``policy`` does not fit the problem's domain.
    """

    def __init_subclass__(cls, **kwargs) -> None:
        super().__init_subclass__(**kwargs)
        _AGENT_CLASSES[cls.__name__] = cls

    name = "sac"
    #: Whether the agent trains (the frozen control does not: no critic or actor updates at all).
    learns = True

    def __init__(self, problem: Problem, config: LearnerConfig | None = None, seed: int = 0, pretrain: bool = True,
                 action: ActionSpace | None = None) -> None:
        self.problem = problem
        self.config = config or LearnerConfig()
        self.config.validate()
        if action is not None and action.policy != self.config.policy:
            raise DPPError(f"the {type(action).__name__} action space has the {action.policy!r} policy, not "
                           f"policy={self.config.policy!r}; build agents with learners.factories.make_naive/make_demp/make_frozen")
        self.action = action if action is not None else action_strategy(problem, self.config)
        self.head = self.action.head
        self.seed = int(seed)
        init_s, data_s, warm_s, replay_s, held_s = np.random.SeedSequence(self.seed, spawn_key=(7,)).spawn(5)
        c = self.config
        self.n_features = self.action.n_features
        self.learner = self.head.make_learner(self.n_features, int(init_s.generate_state(1)[0]), c)
        self.buffer = self.action.make_buffer(c)
        self.optimizer = make_optimizer(c.actor_optimizer, c.alpha)
        self._opt_state: dict | None = None  # the actor optimiser's state (Adam moments), kept across episodes
        self._rng = np.random.default_rng(replay_s)
        self._pending = None
        self._update_info: dict = {}
        self.episodes = 0
        self.timings: dict[str, float] = defaultdict(float)
        self.meta_log: list[dict] = []
        self.pretrain_report: dict = {}
        if pretrain:
            self.pretrain_report = self.action.pretrain(self.learner, c, np.random.default_rng(data_s),
                                                        np.random.default_rng(warm_s), np.random.default_rng(held_s))
        self.theta_init = {k: v.detach().clone() for k, v in self.learner.theta.items()}
        self._theta_prev = self.theta_init  # the parameters that walked the previous episode
        self._policy = NumpyPolicy(self.learner.theta)

    @property
    def record_class(self) -> str:
        """The agent's class name in run headers and agent files: the action space's prefix and the
        class (``NaiveAgent``, ``HeadingNaiveAgent``, ``GaussianNaiveAgent``), as every record has it."""
        return self.action.class_prefix + type(self).__name__

    # -- the protocol ------------------------------------------------------------------------------
    def describe(self) -> dict:
        """Every setting, for the run header (resume refuses a run with other settings)."""
        return {"class": self.record_class, "method": self.name, "format": AGENT_FILE_FORMAT, "seed": self.seed,
                "features": self.n_features, **self.action.describe(), **self.config.to_dict()}

    def plan(self, problem: Problem, rng: np.random.Generator):
        """Sample a walk with the current policy, finished by the honest planner within the budget."""
        self.action.check_problem(problem)
        t0 = time.perf_counter()
        ep = self.action.rollout(problem, self._policy, rng, self.config.budget)
        self.timings["rollout_s"] += time.perf_counter() - t0
        self._pending = ep
        n = ep.actions.shape[0]
        k = ep.policy_steps
        theta = self.learner.theta
        kl0, tv0 = self.head.divergence(self.learner, theta, self.theta_init, ep.states[:n], ep.masks[:n])
        kl1, tv1 = self.head.divergence(self.learner, theta, self._theta_prev, ep.states[:n], ep.masks[:n])
        info = {"policy_steps": k, "planner_steps": ep.n_steps - k, "planner_from": k if ep.n_steps > k else -1,
                "temperature": self.learner.alpha, "kl_init": kl0, "tv_init": tv0, "kl_prev": kl1, "tv_prev": tv1,
                "theta_dist_init": parameter_distance(theta, self.theta_init),
                "theta_dist_prev": parameter_distance(theta, self._theta_prev)}
        self._theta_prev = {key: v.detach().clone() for key, v in theta.items()}
        if self.episodes == 0 and self.pretrain_report:  # the imitation figures, once, in the first record
            info.update(self.action.first_record_info(self.pretrain_report))
        info.update(self.action.walk_info(ep))
        return self.action.trajectory(problem, ep, info)

    def feedback(self, fb) -> None:
        """Learn from the episode just planned and the observer's prediction (module docstring)."""
        view = read_feedback(fb, self.problem.n_goals)
        ep = self._pending
        if ep is None:
            raise TrainingError("feedback() without a preceding plan(); the protocol calls plan, then feedback")
        if not self.action.same_walk(view.trajectory, ep):
            raise TrainingError("the feedback is about another trajectory than the one this agent planned "
                                "(the protocol cut it?); the budget must not exceed the protocol's step cap")
        self._pending = None
        c = self.config
        n = ep.actions.shape[0]
        rewards = self.action.rewards(ep, view.prediction, view.true_goal, c)
        taken = self.head.log_prob_taken(self.learner, ep)
        returns = soft_returns(rewards, taken, ep.policy_steps, c.gamma, self.learner.alpha)
        info = {"return": float(returns[0]) if returns.size else 0.0}
        if self.learns:
            self._learn_from_episode(ep, info, ep.states[:n], ep.actions, rewards, returns, ep.states[1 : n + 1],
                                     ep.masks[:n], ep.masks[1 : n + 1])
        self._update_info = info
        self.episodes += 1

    def _learn_from_episode(self, ep, info: dict, states: np.ndarray, actions: np.ndarray, rewards: np.ndarray,
                            returns: np.ndarray, next_states: np.ndarray, masks: np.ndarray,
                            next_masks: np.ndarray) -> None:
        """What :meth:`feedback` does with an episode when the agent learns: the critics' fit to the
        realised returns (``info["critic_ev"]``, before they see the episode), the transitions into the
        replay buffer, the critic steps, the actor's update, the sampling policy refreshed.  ``states``
        (n, F) … ``next_masks`` are the episode's n learning transitions (n may be 0)."""
        c = self.config
        n = rewards.shape[0]
        if n:
            x = torch.from_numpy(states).to(self.learner.dtype)
            a = torch.from_numpy(actions)
            with torch.no_grad():  # the critics' fit to what this episode earned, before they see it
                q = torch.minimum(*self.head.q_pair(self.learner, x, a))
            info["critic_ev"] = explained_variance(q.double().numpy(), returns)
            dones = np.zeros(n)
            dones[-1] = 1.0
            self.buffer.add(states, actions, rewards, next_states, dones, masks, next_masks, returns)
        if len(self.buffer):
            t0 = time.perf_counter()
            info.update(self.learner.update_critics(self.buffer, c.critic_updates, c.batch_size, self._rng))
            self.timings["critic_s"] += time.perf_counter() - t0
        info.update(self._actor_update(ep))
        self._policy = NumpyPolicy(self.learner.theta)

    def episode_info(self) -> dict:
        """Diagnostics of the update after the episode just given feedback (module docstring); the
        protocol adds them to the episode's record."""
        return dict(self._update_info)

    # -- the actor's episode-level step ------------------------------------------------------------
    def _episode_batch(self, ep) -> ActorBatch:
        """The actor loss's data on the episode's own policy states, with the critics of this moment."""
        k = ep.policy_steps
        return self.learner.actor_batch(torch.from_numpy(ep.states[:k]).to(self.learner.dtype), torch.from_numpy(ep.masks[:k]))

    def _actor_batches(self, ep) -> list[ActorBatch]:
        """The data of each of the ``inner_steps`` actor steps after episode ``ep`` (``actor_data``)."""
        c = self.config
        if c.actor_data == "episode":
            b = self._episode_batch(ep)
            return [b] * c.inner_steps if len(b) else []
        if len(self.buffer) == 0:
            return []
        out = []
        for _ in range(c.inner_steps):
            s = self.buffer.sample(c.batch_size, self._rng)
            out.append(self.learner.actor_batch(s["states"], s["masks"]))
        return out

    def _adapt(self, theta: dict, batches: list[ActorBatch], state: dict | None, first_order: bool = True):
        """The episode-level steps from ``theta`` on ``batches``: ``(θ', optimiser state, info)``."""
        if not batches or self.config.alpha == 0:
            return theta, state, {}
        t0 = time.perf_counter()
        start = leaf_copy(theta) if first_order else theta
        new, state, losses = adapt_sequence(start, self.learner.loss, batches, self.optimizer, state, first_order)
        after = float(self.learner.loss({k: v.detach() for k, v in new.items()}, batches[-1]).detach())
        self.timings["episode_update_s"] += time.perf_counter() - t0
        return new, state, {"actor_loss": losses[0], "actor_loss_after": after, "actor_steps": len(batches)}

    def _actor_update(self, ep) -> dict:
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
            "format": AGENT_FILE_FORMAT, "class": self.record_class, "config": self.config.to_dict(), "seed": self.seed,
            "problem": self.action.problem_key(self.problem), "learner": self.learner.state_dict(),
            "buffer": self.buffer.state_dict(), "rng_state": plain_rng_state(self._rng.bit_generator.state),
            "episodes": self.episodes, "meta_log": [dict(m) for m in self.meta_log],
            "pretrain_report": _plain(self.pretrain_report),
            "theta_init": {k: v.clone() for k, v in self.theta_init.items()},
            "theta_prev": {k: v.clone() for k, v in self._theta_prev.items()},
            "opt_state": _plain_opt_state(self._opt_state), "extra": self._extra_state(),
        }

    def load_state_dict(self, d: dict) -> None:
        self.learner.load_state_dict(d["learner"])
        self.buffer.load_state_dict(d["buffer"])
        self._rng.bit_generator.state = restore_rng_state(d["rng_state"])
        self.episodes = int(d["episodes"])
        self.meta_log = [dict(m) for m in d["meta_log"]]
        self.pretrain_report = dict(d["pretrain_report"])
        self.theta_init = {k: v.clone() for k, v in d["theta_init"].items()}
        self._theta_prev = {k: v.clone() for k, v in d["theta_prev"].items()}
        self._opt_state = _plain_opt_state(d["opt_state"])
        self._load_extra_state(d["extra"])
        self._policy = NumpyPolicy(self.learner.theta)

    def save(self, path: str | os.PathLike) -> None:
        """Write the agent to one file, loadable with ``torch.load(path, weights_only=True)``."""
        torch_save_atomic(self.state_dict(), path)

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
        config = LearnerConfig.from_dict(d["config"])
        try:
            action = action_strategy(problem, config)
        except DPPError:
            raise TrainingError(f"{where}: the agent was built for another problem ({d['problem']}); pass that problem") from None
        name = str(d["class"])
        kind = name[len(action.class_prefix):] if name.startswith(action.class_prefix) else name
        if cls is not SACAgent and kind != cls.__name__:
            raise TrainingError(f"{where} holds a {name}, not a {action.class_prefix}{cls.__name__}")
        if d["problem"] != action.problem_key(problem):
            raise TrainingError(f"{where}: the agent was built for another problem ({d['problem']}); pass that problem")
        if cls is SACAgent and kind not in _AGENT_CLASSES:
            raise TrainingError(f"{where} holds a {name}, whose module is not imported; load it with "
                                f"learners.factories.load_agent")
        klass = _AGENT_CLASSES[kind] if cls is SACAgent else cls
        agent = klass(problem, config, int(d["seed"]), pretrain=False, action=action)
        agent.load_state_dict(d)
        return agent

    def clone(self) -> "SACAgent":
        """An independent copy (through :meth:`state_dict`)."""
        buf = io.BytesIO()
        torch.save(self.state_dict(), buf)
        buf.seek(0)
        return type(self)._from_state(torch.load(buf, weights_only=True), self.problem)

    def __repr__(self) -> str:
        return (f"{type(self).__name__}(problem={self.problem.name!r}, action={self.action!r}, "
                f"episodes={self.episodes}, seed={self.seed})")


class NaiveAgent(SACAgent):
    """Baseline 4 of the paper: the same SAC and initialisation as DeMP, the observer's P(G*) in the
    reward, ordinary updates after each episode (critics, temperature, and the episode-level actor step
    θ ← θ − α ∇L(k)(θ), kept; with Adam its moments carry over too), nothing else."""

    name = "naive"

    def _actor_update(self, ep) -> dict:
        theta, self._opt_state, info = self._adapt(self.learner.theta, self._actor_batches(ep), self._opt_state)
        self.learner.theta = {k: v.detach() for k, v in theta.items()}
        if self._opt_state is not None:
            self._opt_state = detach_state(self._opt_state)
        return info


class FrozenAgent(SACAgent):
    """The control of every learned agent: the imitation-initialised policy of the same seed, sampled
    every episode, never updated (no critic, temperature or actor step).  A learner's result means
    something only beside this agent's on the same problem, seed and observer."""

    name = "frozen"
    learns = False

    def _actor_update(self, ep) -> dict:
        return {}


def _plain_opt_state(state: dict | None):
    """A copy of an optimiser state of plain containers (``torch.save(weights_only=True)`` writes and reads it)."""
    return None if state is None else {k: (dict(v) if isinstance(v, dict) else int(v)) for k, v in state.items()}
