"""The action spaces of the learned agents in the continuous plane: :class:`PlaneActions` (what they
share) and :class:`Headings`, a discretised heading.

The one SAC agent (:class:`learners.agents.SACAgent`, with its update rules: the naive adapter, DeMP,
the frozen control) acts through an action space (:mod:`learners.action_space`).  On the grid an action
is one of the 8 moves; here, with :class:`Headings`, one of :data:`N_HEADINGS` = 16 headings
``θ_k = 2πk / 16``, a full step of the problem's step length ``ℓ`` along it: the same discrete SAC
(:class:`learners.sac.SACLearner`'s losses and updates with 16-way actor and critics, a
:class:`~learners.action_space.CategoricalHead` of 16), the same episode-level and meta-level updates
and the same rewards (``−ℓ / C*`` per step; on arrival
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

The second action space, a tanh-squashed Gaussian over the step vector with SAC for continuous actions,
is :class:`learners.gaussian.GaussianSteps` (``LearnerConfig.policy = "gaussian"``;
:func:`learners.actions.action_strategy` chooses it): a :class:`PlaneActions` with its own head, rollout
and imitation.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from dpp.continuous import ContinuousProblem, PointTrajectory, problem_cost_to_go
from dpp.continuous.problem import is_continuous
from dpp.errors import DPPError, TrainingError
from dpp.metrics import prefix_index
from planners.continuous.am import continuous_am_path
from planners.continuous.common import cut_polyline, honest_polyline, snap

from .action_space import ActionSpace, CategoricalHead
from .config import LearnerConfig
from .imitation import behaviour_cloning, kl_to_uniform, regress_critics, soft_returns
from .networks import NumpyPolicy

__all__ = [
    "N_HEADINGS",
    "HeadingFeatures",
    "HeadingEpisode",
    "heading_rollout",
    "heading_n_features",
    "heading_rewards",
    "heading_imitation_data",
    "PlaneActions",
    "Headings",
]

#: Number of discretised headings of the continuous agents.
N_HEADINGS = 16
_EPS = 1e-9


def heading_n_features(n_goals: int, n_headings: int = N_HEADINGS) -> int:
    """Length of a continuous state's feature vector: ``3 + 2G + K (G + 1)``."""
    return 3 + 2 * int(n_goals) + int(n_headings) * (int(n_goals) + 1)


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


class PlaneActions(ActionSpace):
    """What the action spaces of the continuous plane share: the features of a (start, true goal)
    (:class:`HeadingFeatures`, built on first use), the honest finish along the shortest path, the
    rewards' step costs, the critics' warm start on rollouts of the cloned policy judged by AM's
    cost-based observer, and the continuous problem's identity.  :class:`Headings` and
    :class:`learners.gaussian.GaussianSteps` add the policy head, the rollout and the imitation.

    Parameters
    ----------
    problem : ContinuousProblem
    config : LearnerConfig

    Raises
    ------
    DPPError
        ``problem`` is a grid problem, or ``config.policy`` is another action space's.
    """

    names_demp_variant = False

    def __init__(self, problem: ContinuousProblem, config: LearnerConfig) -> None:
        name = type(self).__name__
        if not is_continuous(problem):
            raise DPPError(f"the {name} action space plans on continuous problems; {problem!r} is a grid problem")
        if config.policy != self.policy:
            raise DPPError(f"the {name} action space has the {self.policy!r} policy, not policy={config.policy!r}; "
                           f"build agents with learners.factories.make_naive/make_demp/make_frozen")
        self.problem = problem
        self.budget = float(config.budget)
        self.n_headings = N_HEADINGS
        self.n_features = heading_n_features(problem.n_goals, self.n_headings)
        self.mask_width = self.n_headings
        self._tables: dict = {}

    def table(self, problem: ContinuousProblem) -> HeadingFeatures:
        """The features of ``problem``'s (start, true goal) on this agent's map."""
        key = (problem.start, problem.true_goal)
        if key not in self._tables:
            self._tables[key] = HeadingFeatures(self.problem, problem.start, problem.true_goal, self.budget,
                                                self.n_headings)
        return self._tables[key]

    def walk(self, table: HeadingFeatures, policy: NumpyPolicy, rng: np.random.Generator):  # pragma: no cover
        """The rollout of this action space from ``table``'s start."""
        raise NotImplementedError

    def imitate(self, learner, config: LearnerConfig, data_rng: np.random.Generator) -> dict:  # pragma: no cover
        """Behaviour cloning of continuous AM; the report's ``bc_*`` figures."""
        raise NotImplementedError

    def rollout(self, problem, policy: NumpyPolicy, rng: np.random.Generator, budget: float):
        return self.walk(self.table(problem), policy, rng)

    def rewards(self, ep, prediction: np.ndarray, true_goal: int, config: LearnerConfig) -> np.ndarray:
        return heading_rewards(ep, prediction, true_goal, config.lam, config.arrival_reward)

    def pretrain(self, learner, config: LearnerConfig, data_rng, warm_rng, held_rng) -> dict:
        """Behaviour cloning (:meth:`imitate`), then the critics regressed on the soft Monte-Carlo returns
        of the cloned policy's rollouts (module docstring); ``held_rng`` is the grid's and unused here."""
        from observers.cost_based import AMObserver

        c, p = config, self.problem
        t0 = time.perf_counter()
        bc = self.imitate(learner, c, data_rng)
        policy = NumpyPolicy(learner.theta)
        t1 = time.perf_counter()
        warm = float("nan")
        if c.warm_steps > 0 and c.warm_episodes > 0:
            observer = AMObserver(p)
            temp = learner.alpha
            xs, acts, targets = [], [], []
            lo, hi = c.warm_prefix
            for g in range(p.n_goals):
                table = self.table(p.with_true_goal(g))
                for _ in range(c.warm_episodes):
                    ep = self.walk(table, policy, warm_rng)
                    if ep.policy_steps == 0:
                        continue
                    traj = PointTrajectory.from_points(ep.points)
                    post = observer.posterior(traj)
                    pred = post[prefix_index(len(traj), float(warm_rng.uniform(lo, hi)))]
                    r = self.rewards(ep, pred, g, c)
                    k = ep.policy_steps
                    taken = self.head.log_prob_taken(learner, ep)
                    xs.append(ep.states[:k])
                    acts.append(ep.actions)
                    targets.append(soft_returns(r, taken, k, c.gamma, temp))
            if xs:
                warm = regress_critics(learner, lambda x, a: self.head.q_pair(learner, x, a), np.concatenate(xs),
                                       np.concatenate(acts), np.concatenate(targets), c.warm_steps, c.batch_size,
                                       warm_rng)
        learner.update_targets(1.0)
        return {**bc, "bc_s": t1 - t0, "warm_loss": warm, "warm_s": time.perf_counter() - t1}

    def first_record_info(self, report: dict) -> dict:
        return {f"bc_{k}" if not k.startswith("bc_") else k: v for k, v in report.items()
                if isinstance(v, (bool, int, float))}

    def describe(self) -> dict:
        return {"headings": self.n_headings}

    def check_problem(self, problem) -> None:
        own = self.problem
        same = (is_continuous(problem) and problem.world.grid.name == own.world.grid.name
                and np.array_equal(problem.world.blocked, own.world.blocked)
                and problem.goals == own.goals and problem.step == own.step)
        if not same:
            raise DPPError(f"this agent was built for {own!r}; it cannot plan on {problem!r}")

    def problem_key(self, problem) -> dict:
        return {"kind": "continuous", "map": problem.world.grid.name, "blocked": int(problem.world.blocked.sum()),
                "goals": [list(g) for g in problem.goals], "start": list(problem.start), "step": problem.step}

    def trajectory(self, problem, ep, info: dict) -> PointTrajectory:
        return PointTrajectory.from_points(ep.points, info)

    def same_walk(self, trajectory, ep) -> bool:
        return np.array_equal(trajectory.points, ep.points)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(headings={self.n_headings})"


class Headings(PlaneActions):
    """The 16 headings ``θ_k = 2πk / 16`` of a full step, a masked categorical policy over them
    (discrete SAC with 16-way actor and critics) and behaviour cloning of continuous AM on the same
    headings (module docstring)."""

    policy = "headings"
    class_prefix = "Heading"

    def __init__(self, problem: ContinuousProblem, config: LearnerConfig) -> None:
        super().__init__(problem, config)
        self.head = CategoricalHead(self.n_headings)

    def walk(self, table: HeadingFeatures, policy: NumpyPolicy, rng: np.random.Generator) -> HeadingEpisode:
        return heading_rollout(table, policy, rng)

    def imitate(self, learner, config: LearnerConfig, data_rng: np.random.Generator) -> dict:
        c, p = config, self.problem
        starts = _random_free_points(p, c.bc_starts, data_rng)
        data = heading_imitation_data(p, [p.start] + starts, c.budget, {tuple(p.start): c.bc_start_copies},
                                      self.n_headings)
        bc_loss = behaviour_cloning(learner, data, c.bc_steps, c.bc_batch, c.bc_lr, data_rng)
        policy = NumpyPolicy(learner.theta)
        agree = float(np.mean(np.argmax(np.where(data.masks, policy.logits(data.states.astype(np.float64)), -np.inf),
                                        axis=1) == data.actions))
        return {"bc_loss": bc_loss, "bc_samples": int(data.actions.size), "bc_walks": data.n_walks,
                "bc_agreement": agree}
