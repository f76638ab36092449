"""What a learned agent's domain decides: its action space and its policy head, as strategy objects.

The one SAC agent (:class:`learners.agents.SACAgent`) holds an :class:`ActionSpace`; everything that
depends on the domain or on the kind of action goes through it, the protocol, the rewards' use, the
replay, the critic steps, the actor updates and the persistence do not.  An action space holds a policy
head (``head``), the part that depends on the kind of action only:

================================  =========================  ===================================
action space                      where                      head
================================  =========================  ===================================
:class:`GridMoves` (8 moves)      here                       :class:`CategoricalHead` (masked)
``Headings`` (16 headings)        ``learners.continuous_agents``   :class:`CategoricalHead` (masked)
``GaussianSteps`` (step vector)   ``learners.gaussian``      ``GaussianHead`` (tanh-squashed)
================================  =========================  ===================================

The domain's choice among them is made in one place, :func:`learners.actions.action_strategy`.

An episode of any action space (``learners.rollout.Episode``, ``HeadingEpisode``, ``GaussianEpisode``)
has ``states`` and ``masks`` with one row per action plus the state where the walk stopped, ``actions``
(the transitions the agent learns from, ``n = len(actions)`` of them), ``policy_steps`` (the first
``policy_steps`` actions were the policy's; on the grid the honest finish's moves are actions too, in
the plane they are not) and ``n_steps`` (every step of the walk).
"""

from __future__ import annotations

import hashlib
import time

import numpy as np
import torch

from dpp.errors import DPPError
from dpp.problem import Problem
from dpp.trajectory import Trajectory

from .buffer import ReplayBuffer
from .config import LearnerConfig
from .diagnostics import policy_divergence
from .features import FeatureCache, n_features
from .imitation import behaviour_cloning, episode_rewards, fidelity, imitation_data, random_starts, warm_start_critics
from .networks import NumpyPolicy
from .rollout import Episode, rollout
from .sac import SACLearner

__all__ = ["CategoricalHead", "ActionSpace", "GridMoves"]


class CategoricalHead:
    """The policy head of a finite action set: a masked categorical π(·|s) over ``n_actions`` actions,
    the twin critics one value per action (discrete SAC, :class:`learners.sac.SACLearner`).

    Parameters
    ----------
    n_actions : int
        8 grid moves or 16 headings.
    """

    #: The dimension of a continuous action (None: an action is an index).
    action_dim: int | None = None

    def __init__(self, n_actions: int) -> None:
        self.n_actions = int(n_actions)

    def make_learner(self, n_features: int, seed: int, c: LearnerConfig) -> SACLearner:
        """The discrete SAC learner of ``n_features`` inputs and ``n_actions`` outputs."""
        return SACLearner(n_features, c.hidden, seed, c.critic_lr, c.temperature_lr, c.init_temperature,
                          c.target_entropy, c.gamma, c.polyak, mc_mix=c.mc_mix, n_actions=self.n_actions)

    def log_prob_taken(self, learner: SACLearner, ep) -> np.ndarray:
        """``log π(a_t | s_t)`` of the episode's ``n`` actions under the current θ, float64 (n,)."""
        n = ep.actions.shape[0]
        x = torch.from_numpy(ep.states[:n]).to(learner.dtype)
        _, logp = learner.policy(x, torch.from_numpy(ep.masks[:n]))
        return logp.gather(1, torch.from_numpy(ep.actions)[:, None])[:, 0].double().numpy()

    def q_pair(self, learner: SACLearner, states: torch.Tensor, actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(Q₁(s, a), Q₂(s, a))`` of the online critics at the actions taken (indices), each (B,), with gradients."""
        q1, q2 = learner.q_values(states)
        return q1.gather(1, actions[:, None])[:, 0], q2.gather(1, actions[:, None])[:, 0]

    def divergence(self, learner: SACLearner, params: dict, reference: dict, states: np.ndarray,
                   masks: np.ndarray) -> tuple[float, float]:
        """(KL, TV) of π_params from π_reference over ``states`` (:func:`learners.diagnostics.policy_divergence`)."""
        return policy_divergence(learner, params, reference, states, masks)


class ActionSpace:
    """The interface of an agent's action space (module docstring); :class:`GridMoves` is the grid's.

    Attributes
    ----------
    head : CategoricalHead or GaussianHead
        The policy head.
    policy : str
        The ``LearnerConfig.policy`` it implements.
    class_prefix : str
        Prefix of the agent's class name in run headers and agent files (``""``, ``"Heading"``,
        ``"Gaussian"``): ``HeadingNaiveAgent`` is the naive agent on 16 headings.  Kept so that every
        record and agent file written before the agents became one class reads and resumes as before.
    n_features : int
        Length of a state's feature vector.
    mask_width : int
        Width of a state's legal-action mask.
    """

    head: CategoricalHead
    policy = "headings"
    class_prefix = ""
    #: Whether DeMP's run header names its variant (``"variant"``): the grid's records do, the plane's
    #: never did, and a header must stay the same for its run to resume.
    names_demp_variant = True
    n_features: int
    mask_width: int

    def make_buffer(self, config: LearnerConfig) -> ReplayBuffer:
        """The replay buffer of this action space's transitions."""
        return ReplayBuffer(config.buffer_size, self.n_features, n_actions=self.mask_width, action_dim=self.head.action_dim)

    def describe(self) -> dict:
        """Settings of the action space for the run header (beside ``features``)."""
        return {}

    def walk_info(self, ep) -> dict:
        """Figures of one walk for its record, beside the agent's own."""
        return {}

    # -- what each domain implements --------------------------------------------------------------
    def pretrain(self, learner, config: LearnerConfig, data_rng, warm_rng, held_rng) -> dict:  # pragma: no cover
        """Behaviour cloning and the critics' warm start; returns the report (``SACAgent.pretrain_report``)."""
        raise NotImplementedError

    def first_record_info(self, report: dict) -> dict:  # pragma: no cover
        """The imitation figures of the report, for the first episode's record."""
        raise NotImplementedError

    def check_problem(self, problem) -> None:  # pragma: no cover
        """Raise :class:`DPPError` unless ``problem`` has this agent's map and goals."""
        raise NotImplementedError

    def problem_key(self, problem) -> dict:  # pragma: no cover
        """The identity of ``problem`` in an agent file."""
        raise NotImplementedError

    def rollout(self, problem, policy: NumpyPolicy, rng: np.random.Generator, budget: float):  # pragma: no cover
        """Walk ``problem``'s start to its true goal with ``policy``; the episode (module docstring)."""
        raise NotImplementedError

    def trajectory(self, problem, ep, info: dict):  # pragma: no cover
        """The protocol's trajectory of the episode, with ``info``."""
        raise NotImplementedError

    def same_walk(self, trajectory, ep) -> bool:  # pragma: no cover
        """Whether the feedback's trajectory is the episode's walk."""
        raise NotImplementedError

    def rewards(self, ep, prediction: np.ndarray, true_goal: int, config: LearnerConfig) -> np.ndarray:  # pragma: no cover
        """The rewards of the episode's ``n`` actions."""
        raise NotImplementedError


def _grid_problem_key(problem: Problem) -> dict:
    return {
        "terrain_sha1": hashlib.sha1(np.ascontiguousarray(problem.grid.terrain).tobytes()).hexdigest()[:16],
        "width": problem.grid.width, "height": problem.grid.height,
        "goals": [list(g) for g in problem.goals], "start": list(problem.start),
        "true_goal": problem.true_goal, "diagonal_cost": problem.diagonal_cost,
    }


class GridMoves(ActionSpace):
    """The 8 moves of a grid problem, on the exact Dijkstra-field features (``learners.features``),
    sampled by a masked categorical policy and finished by the honest planner (``learners.rollout``);
    behaviour cloning of AM with the fidelity figures and the critics' warm start of ``learners.imitation``.

    Parameters
    ----------
    problem : Problem
    config : LearnerConfig

    Raises
    ------
    DPPError
        ``config.policy`` is a continuous policy.
    """

    def __init__(self, problem: Problem, config: LearnerConfig) -> None:
        if config.policy != self.policy:
            raise DPPError(f"learner setting policy={config.policy!r} is for continuous problems; {problem!r} is a "
                           f"grid problem, whose policy is over its 8 moves: leave policy out, or use a drl-N-c problem")
        self.problem = problem
        self.features = FeatureCache(problem)
        self.n_features = n_features(problem.n_goals)
        self.head = CategoricalHead(8)
        self.mask_width = 8

    def pretrain(self, learner, config: LearnerConfig, data_rng, warm_rng, held_rng) -> dict:
        """Behaviour cloning of ``config.init`` (AM by default), the fidelity figures on 20 held-out
        starts (``held_rng``), the critics' warm start (``learners.imitation``)."""
        c, p = config, self.problem
        t0 = time.perf_counter()
        starts = random_starts(p, c.bc_starts, data_rng, exclude=[p.start])
        data = imitation_data(p, self.features, [p.start] + starts, c.init, {tuple(p.start): c.bc_start_copies})
        bc_loss = behaviour_cloning(learner, data, c.bc_steps, c.bc_batch, c.bc_lr, data_rng)
        t1 = time.perf_counter()
        held = random_starts(p, 20, held_rng, exclude=[p.start] + starts)
        fid = fidelity(p, self.features, learner.theta, c.init, held, c.budget)
        t2 = time.perf_counter()
        warm = warm_start_critics(learner, p, self.features, c, warm_rng)
        return {"bc_loss": bc_loss, "bc_samples": int(data.actions.size), "bc_walks": data.n_walks,
                "bc_s": t1 - t0, "warm_loss": warm, "warm_s": time.perf_counter() - t2, "fidelity": fid}

    def first_record_info(self, report: dict) -> dict:
        info = {f"bc_{k}": v for k, v in report["fidelity"].items() if isinstance(v, (bool, int, float))}
        info["bc_loss"] = report["bc_loss"]
        return info

    def check_problem(self, problem) -> None:
        own = self.problem
        same = (problem.grid is own.grid or np.array_equal(problem.grid.terrain, own.grid.terrain)) \
            and problem.goals == own.goals and problem.diagonal_cost == own.diagonal_cost
        if not same:
            raise DPPError(f"this agent was built for {own!r}; it cannot plan on {problem!r} (other map or goals)")

    def problem_key(self, problem) -> dict:
        return _grid_problem_key(problem)

    def rollout(self, problem, policy: NumpyPolicy, rng: np.random.Generator, budget: float) -> Episode:
        return rollout(self.features.for_problem(problem), policy, rng, budget)

    def trajectory(self, problem, ep: Episode, info: dict) -> Trajectory:
        return Trajectory.from_flat(problem.grid, ep.flat, info)

    def same_walk(self, trajectory, ep: Episode) -> bool:
        return trajectory.cells.shape[0] == ep.flat.size and np.array_equal(trajectory.flat(self.problem.grid), ep.flat)

    def rewards(self, ep: Episode, prediction: np.ndarray, true_goal: int, config: LearnerConfig) -> np.ndarray:
        return episode_rewards(ep, prediction, true_goal, config.lam, config.arrival_reward)

    def __repr__(self) -> str:
        return "GridMoves()"
