"""The learned agents (naive adapter, DeMP) in the continuous domain, with a discretised heading.

The grid agents (:mod:`learners.agents`, :mod:`learners.demp`) act with the 8 moves of the grid; here an action is one of
:data:`N_HEADINGS` = 16 headings ``θ_k = 2πk / 16``, a full step of the problem's step length ``ℓ``
along it.  The same discrete SAC (:class:`learners.sac.SACLearner`'s losses and updates, with 16-way
actor and critics: :class:`HeadingSACLearner`), the same episode-level and meta-level updates
(:class:`learners.agents.NaiveAgent`, :class:`learners.demp.DeMPAgent`, the frozen control
:class:`learners.agents.FrozenAgent`: their ``_actor_update`` runs unchanged) and the same rewards (``−ℓ / C*`` per step; on arrival
``r(G*) + (1 − P(G*|ζ)) r(G*) − λ KL(O(ζ) ‖ Unif(G))``).

State features (``3 + 2G + 16 (G + 1)`` numbers; goals ordered true goal first)
------------------------------------------------------------------------------
``x / W, y / H``; each goal's geodesic cost-to-go over its cost from the walk's start; the snapped
Q-difference ``ℓ + d_g(p + ℓ u_k) − d_g(p)`` of every heading for every goal (0 where illegal); the
legal headings (free segment, and the budget still reachable: ``walked + ℓ + d_{G*}(p') ≤ budget · C*``);
the length walked over C*; the accumulated snapped Q-differences over C* (the AM observer's sufficient
statistic), exactly as the grid's blocks (:mod:`learners.features`) measured in the plane.

Rollouts
--------
The policy samples a legal heading; the walk is finished along the shortest path (the honest planner)
when no heading is legal, when the true goal is within one step and in sight (a heading cannot land on
a point, so the last step goes straight onto it), or when the budget would break.  So every walk ends
on the true goal with length at most ``budget · C*``.

Imitation: continuous AM on the same headings
--------------------------------------------
The teacher is :func:`planners.continuous.continuous_am_path` with ``n_headings = 16`` (κ as its
default): from the problem's start (``bc_start_copies`` copies) and from ``bc_starts`` random free
points, to every candidate goal.  Its steps are along the 16 headings, except its honest steps (along
the shortest path, which bend at obstacle corners); every step is labelled with the nearest legal
heading by angle.  Critic warm start as on the grid: Monte-Carlo soft returns of the cloned policy's
rollouts, the terminal reward from AM's cost-based observer on a 40–60 % prefix.

What does not carry over: the grid agents' exact ``fidelity`` figures (teacher-forced agreement is
reported instead).

The second policy, a tanh-squashed Gaussian over the step vector with SAC for continuous actions, is
:mod:`learners.gaussian` (``LearnerConfig.policy = "gaussian"``; the factories below choose it): its agents
are these, with the policy-specific parts in the hooks of ``_HeadingAgent``.
"""

from __future__ import annotations

import io
import math
import time
from collections import defaultdict
from dataclasses import dataclass

import numpy as np
import torch

from dpp.continuous import ContinuousProblem, PointTrajectory, problem_cost_to_go
from dpp.continuous.problem import is_continuous
from dpp.errors import DPPError, TrainingError
from dpp.fileio import plain_rng_state, torch_save_atomic
from dpp.fileio import to_plain as _plain
from dpp.metrics import prefix_index
from planners.continuous.am import continuous_am_path
from planners.continuous.common import cut_polyline, honest_polyline, snap

from .agents import AGENT_FILE_FORMAT, FrozenAgent, NaiveAgent, _state_to_plain, read_feedback
from .buffer import ReplayBuffer
from .config import LearnerConfig
from .demp import DeMPAgent
from .diagnostics import parameter_distance, policy_divergence
from .imitation import behaviour_cloning, kl_to_uniform, soft_returns
from .meta import make_optimizer
from .networks import NumpyPolicy
from .sac import SACLearner, check_finite, critic_loss

__all__ = [
    "N_HEADINGS",
    "HeadingSACLearner",
    "HeadingFeatures",
    "HeadingEpisode",
    "heading_rollout",
    "heading_n_features",
    "HeadingNaiveAgent",
    "HeadingDeMPAgent",
    "HeadingFrozenAgent",
    "make_frozen",
    "make_naive",
    "make_demp",
    "make_demp_fo",
]

#: Number of discretised headings of the continuous agents.
N_HEADINGS = 16
_EPS = 1e-9


def heading_n_features(n_goals: int, n_headings: int = N_HEADINGS) -> int:
    """Length of a continuous state's feature vector: ``3 + 2G + K (G + 1)``."""
    return 3 + 2 * int(n_goals) + int(n_headings) * (int(n_goals) + 1)


class HeadingSACLearner(SACLearner):
    """:class:`SACLearner` with ``n_actions``-way actor and critics (the losses are those of the grid)."""

    def __init__(self, n_features: int, n_actions: int, hidden: int, seed: int, critic_lr: float = 3e-4,
                 temperature_lr: float = 3e-4, init_temperature: float = 0.02, target_entropy: float = 0.3,
                 gamma: float = 0.99, polyak: float = 0.005, dtype: torch.dtype = torch.float32,
                 mc_mix: float = 0.0) -> None:
        super().__init__(n_features, hidden, seed, critic_lr, temperature_lr, init_temperature, target_entropy, gamma,
                         polyak, dtype, mc_mix=mc_mix, n_actions=n_actions)


class HeadingFeatures:
    """State features of one (start, true goal) of a continuous problem (module docstring)."""

    def __init__(self, problem: ContinuousProblem, start, true_goal: int, budget: float,
                 n_headings: int = N_HEADINGS) -> None:
        self.problem = problem
        self.ctg = problem_cost_to_go(problem)
        self.start = np.asarray(start, dtype=np.float64)
        self.true_goal = int(true_goal)
        self.order = [self.true_goal] + [g for g in range(problem.n_goals) if g != self.true_goal]
        self.d0 = self.ctg.distance(self.start[None])[0]
        self.optimal_cost = float(self.d0[self.true_goal])
        if not (np.isfinite(self.optimal_cost) and self.optimal_cost > 0):
            raise DPPError(f"the true goal {true_goal} cannot be reached from {tuple(self.start)} (or is the start)")
        self.limit = float(budget) * self.optimal_cost + _EPS
        a = 2 * np.pi * np.arange(int(n_headings)) / int(n_headings)
        self.dirs = np.stack([np.cos(a), np.sin(a)], axis=1) * problem.step
        self.n_headings = int(n_headings)
        self.n_goals = problem.n_goals

    def local(self, p: np.ndarray, walked: float) -> dict:
        """Everything the state at ``p`` needs: candidate points, their legality, Q-differences, d(p)."""
        world = self.problem.world
        cand = p + self.dirs
        free = world.segments_free(np.repeat(p[None], self.n_headings, axis=0), cand)
        d_here = self.ctg.distance(p[None])[0]
        dn = np.full((self.n_headings, self.n_goals), np.inf)
        if free.any():
            dn[free] = self.ctg._query(cand[free], check=False)[0]
        legal = free & (walked + self.problem.step + dn[:, self.true_goal] <= self.limit)
        qd = np.where(free[:, None], snap(self.problem.step + dn - d_here[None, :]), 0.0)
        qd = np.where(np.isfinite(qd), qd, 0.0)
        return {"cand": cand, "legal": legal, "qd": qd, "d": d_here}

    def vector(self, p: np.ndarray, walked: float, div: np.ndarray, loc: dict) -> np.ndarray:
        o = self.order
        w, h = self.problem.world.width, self.problem.world.height
        with np.errstate(divide="ignore", invalid="ignore"):
            ctg = np.where(self.d0[o] > 0, loc["d"][o] / self.d0[o], 0.0)
        parts = [np.array([p[0] / w, p[1] / h]), np.where(np.isfinite(ctg), ctg, 2.0), loc["qd"][:, o].reshape(-1),
                 loc["legal"].astype(np.float64), [walked / self.optimal_cost], div[o] / self.optimal_cost]
        return np.concatenate(parts).astype(np.float32)


@dataclass
class HeadingEpisode:
    """One walk of a continuous agent: points, the headings chosen, states and masks of the policy's
    steps, ``policy_steps`` of them (the rest is the honest finish)."""

    table: HeadingFeatures
    points: np.ndarray
    actions: np.ndarray
    states: np.ndarray
    masks: np.ndarray
    policy_steps: int

    @property
    def n_steps(self) -> int:
        return int(self.points.shape[0] - 1)


def heading_rollout(table: HeadingFeatures, policy: NumpyPolicy, rng: np.random.Generator | None,
                    greedy: bool = False, max_steps: int | None = None) -> HeadingEpisode:
    """Walk from ``table.start`` to its true goal with ``policy`` (module docstring).

    The episode's ``states`` and ``masks`` hold one row per policy step plus the state where the
    policy stopped (T_policy + 1 rows); the honest finish has no actions.
    """
    prob = table.problem
    goal = np.asarray(prob.goals[table.true_goal])
    cap = int(4 * table.optimal_cost / prob.step) + 50 if max_steps is None else int(max_steps)
    p = table.start.copy()
    walked = 0.0
    div = np.zeros(table.n_goals)
    pts, acts, states, masks = [p], [], [], []
    while True:
        loc = table.local(p, walked)
        states.append(table.vector(p, walked, div, loc))
        masks.append(loc["legal"])
        near = math.hypot(*(goal - p)) <= prob.step and prob.world.segment_free(p, goal)
        if near or not loc["legal"].any() or len(acts) >= cap:
            break
        probs = policy.probs(states[-1].astype(np.float64), loc["legal"])
        if greedy:
            a = int(np.argmax(probs))
        else:
            cum = np.cumsum(probs)
            a = int(min(np.searchsorted(cum, rng.random() * cum[-1], side="right"), len(probs) - 1))
            while probs[a] <= 0.0:
                a -= 1
        acts.append(a)
        walked += prob.step
        div = div + loc["qd"][a]
        p = loc["cand"][a]
        pts.append(p)
    rest = cut_polyline(honest_polyline(prob, table.true_goal, p), prob.step)
    points = np.vstack([np.array(pts), rest[1:]])
    return HeadingEpisode(table, points, np.asarray(acts, dtype=np.int64), np.array(states), np.array(masks), len(acts))


def heading_rewards(ep: HeadingEpisode, prediction: np.ndarray, true_goal: int, lam: float, arrival: float = 1.0) -> np.ndarray:
    """Rewards of the policy's steps: ``−ℓ / C*`` each; the last one also gets the honest finish's
    ``−length / C*`` and the arrival terms (as :func:`learners.imitation.episode_rewards`)."""
    c_star = ep.table.optimal_cost
    k = ep.policy_steps
    r = np.full(k, -ep.table.problem.step / c_star)
    if k:
        finish = float(np.hypot(*np.diff(ep.points[k:], axis=0).T).sum()) if ep.n_steps > k else 0.0
        p_true = float(prediction[true_goal])
        r[-1] += -finish / c_star + arrival + (1.0 - p_true) * arrival - lam * kl_to_uniform(prediction)
    return r


def _nearest_heading(step: np.ndarray, legal: np.ndarray, n: int) -> int:
    ang = math.atan2(step[1], step[0]) % (2 * np.pi)
    order = np.argsort(np.abs(((np.arange(n) * 2 * np.pi / n - ang) + np.pi) % (2 * np.pi) - np.pi), kind="stable")
    for k in order:
        if legal[k]:
            return int(k)
    return int(order[0])


def _random_free_points(problem: ContinuousProblem, n: int, rng: np.random.Generator) -> list[tuple[float, float]]:
    out: list[tuple[float, float]] = []
    ctg = problem_cost_to_go(problem)
    w, h = problem.world.width, problem.world.height
    for _ in range(100):
        if len(out) >= n:
            break
        pts = rng.uniform([0.0, 0.0], [w, h], size=(4 * n + 8, 2))
        pts = pts[problem.world.points_free(pts)]
        if len(pts):
            d = ctg.distance(pts)
            pts = pts[np.all(np.isfinite(d), axis=1) & (d.min(axis=1) > 2 * problem.step)]
        out.extend((float(x), float(y)) for x, y in pts)
    return out[:n]


@dataclass
class _Imitation:
    states: np.ndarray
    masks: np.ndarray
    actions: np.ndarray
    n_walks: int
    steps: np.ndarray | None = None  # the teacher's step vectors (n, 2), map units


def heading_imitation_data(problem: ContinuousProblem, starts, budget: float, copies: dict | None = None,
                           n_headings: int = N_HEADINGS, teacher_headings: int | None = None) -> _Imitation:
    """Continuous AM on the same headings (or on ``teacher_headings`` of its own) from every start to
    every goal, each step labelled with the nearest legal heading (module docstring) and kept as the
    teacher's step vector (``steps``, the Gaussian policy's labels)."""
    xs, ms, acts, vs = [], [], [], []
    n = 0
    for start in starts:
        reps = int((copies or {}).get(tuple(start), 1))
        for g in range(problem.n_goals):
            try:
                p = ContinuousProblem(problem.world, start, problem.goals, g, problem.step)
            except DPPError:
                continue  # a start on a goal, or unreachable
            walk = continuous_am_path(p, n_headings=teacher_headings or n_headings).points
            table = HeadingFeatures(problem, start, g, max(budget, 8.0), n_headings)
            walked, div = 0.0, np.zeros(problem.n_goals)
            s_list, m_list, a_list, v_list = [], [], [], []
            for t in range(len(walk) - 1):
                pt = walk[t]
                loc = table.local(pt, walked)
                if not loc["legal"].any():
                    break
                s_list.append(table.vector(pt, walked, div, loc))
                m_list.append(loc["legal"])
                a_list.append(_nearest_heading(walk[t + 1] - pt, loc["legal"], n_headings))
                step = walk[t + 1] - pt
                v_list.append(step)
                walked += float(np.hypot(*step))
                d_next = problem_cost_to_go(problem).distance(walk[t + 1][None])[0]
                div = div + snap(float(np.hypot(*step)) + d_next - loc["d"])
            if not a_list:
                continue
            for _ in range(reps):
                xs.append(np.array(s_list))
                ms.append(np.array(m_list))
                acts.append(np.array(a_list, dtype=np.int64))
                vs.append(np.array(v_list))
                n += 1
    if not xs:
        raise TrainingError(f"no imitation walks on {problem!r}")
    return _Imitation(np.concatenate(xs), np.concatenate(ms), np.concatenate(acts), n, np.concatenate(vs))


class _HeadingAgent:
    """The continuous version of :class:`learners.agents.SACAgent`'s machinery (mixed in before the
    grid agent class, whose actor updates it reuses).

    What depends on the policy's kind is in a few hooks (``_make_learner``, ``_make_buffer``,
    ``_rollout``, ``_imitate``, ``_logp_taken``, ``_q_pair``, ``_divergence``), which the Gaussian agents
    of :mod:`learners.gaussian` override; the protocol, rewards, replay, warm start and persistence are
    shared.
    """

    #: The ``LearnerConfig.policy`` this class implements.
    policy = "headings"

    def __init__(self, problem: ContinuousProblem, config: LearnerConfig | None = None, seed: int = 0,
                 pretrain: bool = True) -> None:
        if not is_continuous(problem):
            raise DPPError(f"{type(self).__name__} plans on continuous problems; {problem!r} is a grid problem")
        self.problem = problem
        self.config = config or LearnerConfig()
        self.config.validate()
        if self.config.policy != self.policy:
            raise DPPError(f"{type(self).__name__} has the {self.policy!r} policy, not policy={self.config.policy!r}; "
                           f"build agents with learners.dispatch.make_naive/make_demp/make_frozen")
        self.seed = int(seed)
        init_s, data_s, warm_s, replay_s, held_s = np.random.SeedSequence(self.seed, spawn_key=(7,)).spawn(5)
        c = self.config
        self.n_headings = N_HEADINGS
        self.n_features = heading_n_features(problem.n_goals, self.n_headings)
        self.learner = self._make_learner(int(init_s.generate_state(1)[0]))
        self.buffer = self._make_buffer()
        self.optimizer = make_optimizer(c.actor_optimizer, c.alpha)
        self._opt_state: dict | None = None
        self._rng = np.random.default_rng(replay_s)
        self._pending: HeadingEpisode | None = None
        self._update_info: dict = {}
        self._tables: dict = {}
        self.episodes = 0
        self.timings: dict[str, float] = defaultdict(float)
        self.meta_log: list[dict] = []
        self.pretrain_report: dict = {}
        if pretrain:
            self._pretrain(np.random.default_rng(data_s), np.random.default_rng(warm_s))
        self.theta_init = {k: v.detach().clone() for k, v in self.learner.theta.items()}
        self._theta_prev = self.theta_init
        self._policy = NumpyPolicy(self.learner.theta)
        self._after_init()

    def _after_init(self) -> None:
        pass

    # -- what depends on the policy's kind (16 headings here; learners.gaussian overrides) ----------
    def _make_learner(self, seed: int) -> HeadingSACLearner:
        c = self.config
        return HeadingSACLearner(self.n_features, self.n_headings, c.hidden, seed, c.critic_lr, c.temperature_lr,
                                 c.init_temperature, c.target_entropy, c.gamma, c.polyak, mc_mix=c.mc_mix)

    def _make_buffer(self) -> ReplayBuffer:
        return ReplayBuffer(self.config.buffer_size, self.n_features, n_actions=self.n_headings)

    def _rollout(self, table: HeadingFeatures, rng: np.random.Generator):
        return heading_rollout(table, self._policy, rng)

    def _rewards(self, ep, prediction: np.ndarray, true_goal: int) -> np.ndarray:
        c = self.config
        return heading_rewards(ep, prediction, true_goal, c.lam, c.arrival_reward)

    def _logp_taken(self, ep) -> np.ndarray:
        """``log π(a_t | s_t)`` of the policy's steps of ``ep`` under the current θ, float64 (k,)."""
        k = ep.policy_steps
        x = torch.from_numpy(ep.states[:k]).to(self.learner.dtype)
        _, logp = self.learner.policy(x, torch.from_numpy(ep.masks[:k]))
        return logp.gather(1, torch.from_numpy(ep.actions)[:, None])[:, 0].double().numpy()

    def _divergence(self, params: dict, reference: dict, ep) -> tuple[float, float]:
        """(KL, TV) of π_params from π_reference over the policy's states of ``ep``."""
        k = ep.policy_steps
        return policy_divergence(self.learner, params, reference, ep.states[:k], ep.masks[:k])

    def _imitate(self, data_rng: np.random.Generator) -> dict:
        """Behaviour cloning of continuous AM on the same headings; the report's ``bc_*`` figures."""
        c, p = self.config, self.problem
        starts = _random_free_points(p, c.bc_starts, data_rng)
        data = heading_imitation_data(p, [p.start] + starts, c.budget, {tuple(p.start): c.bc_start_copies},
                                      self.n_headings)
        bc_loss = behaviour_cloning(self.learner, data, c.bc_steps, c.bc_batch, c.bc_lr, data_rng)
        policy = NumpyPolicy(self.learner.theta)
        agree = float(np.mean(np.argmax(np.where(data.masks, policy.logits(data.states.astype(np.float64)), -np.inf),
                                        axis=1) == data.actions))
        return {"bc_loss": bc_loss, "bc_samples": int(data.actions.size), "bc_walks": data.n_walks,
                "bc_agreement": agree}

    def _table(self, problem: ContinuousProblem) -> HeadingFeatures:
        key = (problem.start, problem.true_goal)
        if key not in self._tables:
            self._tables[key] = HeadingFeatures(self.problem, problem.start, problem.true_goal, self.config.budget,
                                                self.n_headings)
        return self._tables[key]

    # -- pretraining -------------------------------------------------------------------------------
    def _pretrain(self, data_rng, warm_rng) -> None:
        from observers.cost_based import AMObserver

        c, p = self.config, self.problem
        t0 = time.perf_counter()
        bc = self._imitate(data_rng)
        self._policy = NumpyPolicy(self.learner.theta)
        t1 = time.perf_counter()
        warm = float("nan")
        if c.warm_steps > 0 and c.warm_episodes > 0:
            observer = AMObserver(p)
            temp = self.learner.alpha
            xs, acts, targets = [], [], []
            lo, hi = c.warm_prefix
            for g in range(p.n_goals):
                table = self._table(p.with_true_goal(g))
                for _ in range(c.warm_episodes):
                    ep = self._rollout(table, warm_rng)
                    if ep.policy_steps == 0:
                        continue
                    traj = PointTrajectory.from_points(ep.points)
                    post = observer.posterior(traj)
                    pred = post[prefix_index(len(traj), float(warm_rng.uniform(lo, hi)))]
                    r = self._rewards(ep, pred, g)
                    k = ep.policy_steps
                    taken = self._logp_taken(ep)
                    xs.append(ep.states[:k])
                    acts.append(ep.actions)
                    targets.append(soft_returns(r, taken, k, c.gamma, temp))
            if xs:
                x_all = torch.from_numpy(np.concatenate(xs)).to(self.learner.dtype)
                a_all = torch.from_numpy(np.concatenate(acts))
                if a_all.is_floating_point():
                    a_all = a_all.to(self.learner.dtype)
                y_all = torch.from_numpy(np.concatenate(targets)).to(self.learner.dtype)
                tail = []
                for i in range(c.warm_steps):
                    idx = torch.from_numpy(warm_rng.integers(0, len(y_all), size=min(4 * c.batch_size, len(y_all))))
                    q1, q2 = self._q_pair(x_all[idx], a_all[idx])
                    loss = check_finite(critic_loss(q1, q2, y_all[idx]), "critic warm-start loss")
                    self.learner.critic_opt.zero_grad(set_to_none=True)
                    loss.backward()
                    self.learner.critic_opt.step()
                    if i >= 0.9 * c.warm_steps:
                        tail.append(float(loss.detach()))
                warm = float(np.mean(tail)) if tail else float("nan")
        self.learner.update_targets(1.0)
        self.pretrain_report = {**bc, "bc_s": t1 - t0, "warm_loss": warm, "warm_s": time.perf_counter() - t1}

    # -- the protocol ------------------------------------------------------------------------------
    def describe(self) -> dict:
        return {"class": type(self).__name__, "method": self.name, "format": AGENT_FILE_FORMAT, "seed": self.seed,
                "features": self.n_features, "headings": self.n_headings, **self.config.to_dict()}

    def _check_problem(self, problem) -> None:
        same = (is_continuous(problem) and problem.world.grid.name == self.problem.world.grid.name
                and np.array_equal(problem.world.blocked, self.problem.world.blocked)
                and problem.goals == self.problem.goals and problem.step == self.problem.step)
        if not same:
            raise DPPError(f"this agent was built for {self.problem!r}; it cannot plan on {problem!r}")

    def plan(self, problem: ContinuousProblem, rng: np.random.Generator) -> PointTrajectory:
        """Sample a walk with the current policy, finished along the shortest path (module docstring)."""
        self._check_problem(problem)
        t0 = time.perf_counter()
        ep = self._rollout(self._table(problem), rng)
        self.timings["rollout_s"] += time.perf_counter() - t0
        self._pending = ep
        k = ep.policy_steps
        theta = self.learner.theta
        kl0, tv0 = self._divergence(theta, self.theta_init, ep)
        kl1, tv1 = self._divergence(theta, self._theta_prev, ep)
        info = {"policy_steps": k, "planner_steps": ep.n_steps - k, "planner_from": k if ep.n_steps > k else -1,
                "temperature": self.learner.alpha, "kl_init": kl0, "tv_init": tv0, "kl_prev": kl1, "tv_prev": tv1,
                "theta_dist_init": parameter_distance(theta, self.theta_init),
                "theta_dist_prev": parameter_distance(theta, self._theta_prev)}
        self._theta_prev = {key: v.detach().clone() for key, v in theta.items()}
        if self.episodes == 0 and self.pretrain_report:
            info.update({f"bc_{k}" if not k.startswith("bc_") else k: v for k, v in self.pretrain_report.items()
                         if isinstance(v, (bool, int, float))})
        return PointTrajectory.from_points(ep.points, info)

    def feedback(self, fb) -> None:
        view = read_feedback(fb, self.problem.n_goals)
        ep = self._pending
        if ep is None:
            raise TrainingError("feedback() without a preceding plan(); the protocol calls plan, then feedback")
        if not np.array_equal(view.trajectory.points, ep.points):
            raise TrainingError("the feedback is about another trajectory than the one this agent planned "
                                "(the protocol cut it?); the budget must not exceed the protocol's step cap")
        self._pending = None
        c = self.config
        k = ep.policy_steps
        rewards = self._rewards(ep, view.prediction, view.true_goal)
        taken = self._logp_taken(ep)
        returns = soft_returns(rewards, taken, k, c.gamma, self.learner.alpha)
        info = {"return": float(returns[0]) if returns.size else 0.0}
        if self.learns:
            self._learn_from_episode(ep, info, ep.states[:k], ep.actions, rewards, returns, ep.states[1 : k + 1],
                                     ep.masks[:k], ep.masks[1 : k + 1])
        self._update_info = info
        self.episodes += 1

    # -- persistence -------------------------------------------------------------------------------
    def _problem_key(self) -> dict:
        p = self.problem
        return {"kind": "continuous", "map": p.world.grid.name, "blocked": int(p.world.blocked.sum()),
                "goals": [list(g) for g in p.goals], "start": list(p.start), "step": p.step}

    def state_dict(self) -> dict:
        """As :meth:`learners.agents.SACAgent.state_dict`, with the continuous problem's identity."""
        if self._pending is not None:
            raise TrainingError("cannot save an agent between plan() and feedback(); save it after the feedback")
        return {"format": AGENT_FILE_FORMAT, "class": type(self).__name__, "config": self.config.to_dict(),
                "seed": self.seed, "problem": self._problem_key(), "learner": self.learner.state_dict(),
                "buffer": self.buffer.state_dict(), "rng_state": plain_rng_state(self._rng.bit_generator.state),
                "episodes": self.episodes, "meta_log": [dict(m) for m in self.meta_log],
                "pretrain_report": _plain(self.pretrain_report),
                "theta_init": {k: v.clone() for k, v in self.theta_init.items()},
                "theta_prev": {k: v.clone() for k, v in self._theta_prev.items()},
                "opt_state": _state_to_plain(self._opt_state), "extra": self._extra_state()}

    def save(self, path) -> None:
        torch_save_atomic(self.state_dict(), path)

    @classmethod
    def _from_state(cls, d: dict, problem: ContinuousProblem, where: str = "state"):
        if not isinstance(d, dict) or d.get("format") != AGENT_FILE_FORMAT or d.get("class") != cls.__name__:
            raise TrainingError(f"{where}: not a {cls.__name__} agent file")
        agent = cls(problem, LearnerConfig.from_dict(d["config"]), int(d["seed"]), pretrain=False)
        if d["problem"] != agent._problem_key():
            raise TrainingError(f"{where}: the agent was built for another problem ({d['problem']}); pass that problem")
        agent.load_state_dict(d)
        return agent

    @classmethod
    def load(cls, path, problem: ContinuousProblem):
        try:
            d = torch.load(path, map_location="cpu", weights_only=True)
        except Exception as exc:
            raise TrainingError(f"{path}: not a loadable agent file ({type(exc).__name__})") from None
        return cls._from_state(d, problem, str(path))

    def clone(self):
        buf = io.BytesIO()
        torch.save(self.state_dict(), buf)
        buf.seek(0)
        return type(self)._from_state(torch.load(buf, weights_only=True), self.problem)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(problem={self.problem.name!r}, headings={self.n_headings}, episodes={self.episodes})"


class HeadingNaiveAgent(_HeadingAgent, NaiveAgent):
    """The naive adapter on 16 headings (the grid's :class:`NaiveAgent` update, continuous rollouts)."""

    name = "naive"


class HeadingFrozenAgent(_HeadingAgent, FrozenAgent):
    """The frozen control on 16 headings: the imitation-initialised policy, sampled, never updated."""

    name = "frozen"


class HeadingDeMPAgent(_HeadingAgent, DeMPAgent):
    """DeMP on 16 headings (the grid's :class:`learners.demp.DeMPAgent` meta-updates, continuous rollouts)."""

    name = "demp"

    def _after_init(self) -> None:  # DeMPAgent.__init__'s own part
        if self.config.first_order:
            self.name = "demp-fo"
        self.meta_optimizer = make_optimizer(self.config.meta_optimizer, self.config.beta)
        self._meta_state = None
        self._reset_block()
