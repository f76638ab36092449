"""Deceptive path planning and the repeated game as Gymnasium environments (``dpp/DPP-v0``, ``dpp/RDPP-v0``).

One episode is one walk from the problem's start to its true goal, move by move:

observation
    ``{"features": (F,) float32, "cell": (x, y)}``: the learned agents' state features
    (:mod:`learners.features`: the cell, each goal's cost-to-go, the snapped Q-differences of every move
    for every goal, the legal moves, the cost walked and the accumulated divergence; ``F = 11 + 10 G``,
    true goal first) and the cell itself.
action
    One of the 8 moves (:data:`dpp.moves.MOVES`).  ``info["action_mask"]`` (and :meth:`RDPPEnv.action_masks`,
    the convention of ``sb3_contrib.MaskablePPO``) marks the moves the agent may take: legal on the map,
    keeping the true goal reachable, and keeping ``cost walked + d_{G*}(s') <= budget · C*`` (the learned
    agents' budget, ``learners.rollout``; the optimal move always qualifies, so the walk can always
    finish).  A move outside the mask leaves the agent where it is (reward 0, ``info["masked_move"]``);
    after the protocol's step cap of ``ceil(8 · C*)`` steps the episode is truncated.
reward
    As the learned agents are rewarded (:func:`learners.imitation.episode_rewards`): ``-c(s, a) / C*`` per
    move; the move that arrives at the true goal adds ``r(G*) + (1 - P(G* | ζ)) r(G*) - λ KL(O(ζ) ‖ Unif)``
    from the observer's prediction on the episode's prefix ζ = τ[0:⌊αT⌋], α drawn as the protocol draws it.
end of an episode
    The observer predicts once from ζ; ``info`` then holds its ``prediction``, ``p_true``, ``alpha``,
    ``prefix_steps``, the ``trajectory`` and the protocol's ``record`` (:class:`~dpp.game.protocol.EpisodeRecord`).
    In the repeated game (``RDPP-v0``) the observer is then fine-tuned on the walk (``update(τ, G*)``), so
    the next ``reset()`` starts the next episode against the updated observer; ``DPP-v0`` never updates it
    (the one-shot problem, every episode against the same observer).

Seeding follows the protocol (:func:`dpp.game.protocol.run_rdpp`): ``reset(seed=s)`` starts a repeated game
seeded ``s`` at episode 0 with a fresh copy of the initial observer; ``reset()`` without a seed starts the
next episode.  Episode ``k`` of game ``s`` draws α (and torch's seed) exactly as the protocol's episode
``k`` with seed ``s``, so the same moves give the same path, prediction and record.

The environments are registered on ``import dpp.envs`` (or ``gymnasium.make("dpp.envs:dpp/RDPP-v0")``),
with the problem and the observer as options::

    import gymnasium as gym
    import dpp.envs  # noqa: F401  (registers dpp/DPP-v0 and dpp/RDPP-v0)

    env = gym.make("dpp/RDPP-v0", problem="standard-49", observer="lstm-quick")
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from dpp.builtin_problems import builtin_problem
from dpp.errors import DPPError
from dpp.game.protocol import (DEFAULT_STEP_CAP_FACTOR, episode_record, freeze, observe_trajectory, start_episode,
                               step_cap)
# the one builder of an observer by name (re-exported: dpp.envs.make_observer)
from dpp.game.observers import LEARNED_OBSERVERS, make_observer
from dpp.problem import Problem
from dpp.trajectory import Trajectory

__all__ = ["RDPPEnv", "DPPEnv", "LEARNED_OBSERVERS", "make_observer"]

class RDPPEnv(gym.Env):
    """The repeated deceptive path planning game, one walk per episode (module docstring).

    Parameters
    ----------
    problem : str or Problem
        A built-in problem's name (:func:`dpp.builtin_problems.builtin_problem`, e.g. ``standard-49``,
        ``drl-13/g2``) or a problem.
    observer : str or Observer
        A cost-based observer's name (``am``, ``deam``, ``ms-...``), a learned one's (``lstm``,
        ``lstm-quick``: pretrained once per ``observer_seed``, cached), or an observer object (the
        initial observer; it is copied, never changed).
    repeated : bool
        Fine-tune the observer on every finished walk (the repeated game); False: never (``DPP-v0``).
    prefix_range : (lo, hi)
        ``α ~ U[lo, hi]``.
    budget, lam, arrival_reward : float, optional
        The learned agents' cost budget, KL weight λ and ``r(G*)`` (default: ``learners.LearnerConfig``'s).
    step_cap_factor : float
        The episode is truncated after ``ceil(factor · C*)`` steps.
    resample_true_goal : bool
        Draw the true goal anew each episode (the protocol's variant).
    observer_seed : int
        Seed of a learned observer's pretraining.
    cache_dir : path, optional
        The pretrained-observer cache (default ``$DPP_CACHE_DIR`` or ``~/.cache/dpp``).

    Raises
    ------
    DPPError
        Unknown problem or observer name, bad prefix range, budget or step cap.
    """

    metadata = {"render_modes": []}

    def __init__(self, problem: str | Problem = "standard-49", observer="am", *, repeated: bool = True,
                 prefix_range: tuple[float, float] = (0.4, 0.6), budget: float | None = None, lam: float | None = None,
                 arrival_reward: float | None = None, step_cap_factor: float = DEFAULT_STEP_CAP_FACTOR,
                 resample_true_goal: bool = False, observer_seed: int = 0, cache_dir=None) -> None:
        from learners.config import LearnerConfig
        from learners.features import FeatureCache, n_features

        self.problem = builtin_problem(problem) if isinstance(problem, str) else problem
        if not isinstance(self.problem, Problem):
            raise DPPError(f"problem must be a built-in problem's name or a Problem, got {type(problem).__name__}")
        lo, hi = (float(v) for v in prefix_range)
        if not 0.0 <= lo <= hi <= 1.0:
            raise DPPError(f"prefix_range must satisfy 0 <= lo <= hi <= 1, got {prefix_range!r}")
        defaults = LearnerConfig()
        self.budget = float(defaults.budget if budget is None else budget)
        self.lam = float(defaults.lam if lam is None else lam)
        self.arrival_reward = float(defaults.arrival_reward if arrival_reward is None else arrival_reward)
        if not (math.isfinite(self.budget) and self.budget >= 1.0):
            raise DPPError(f"budget must be a finite number >= 1 (multiples of the optimal cost), got {budget!r}")
        if not (math.isfinite(step_cap_factor) and step_cap_factor >= 1.0):
            raise DPPError(f"step_cap_factor must be a finite number >= 1, got {step_cap_factor!r}")
        self.prefix_range = (lo, hi)
        self.step_cap_factor = float(step_cap_factor)
        self.repeated = bool(repeated)
        self.resample_true_goal = bool(resample_true_goal)
        initial = make_observer(observer, self.problem, observer_seed, cache_dir=cache_dir) if isinstance(observer, str) else observer
        for method in ("posterior", "predict", "update"):
            if not callable(getattr(initial, method, None)):
                raise DPPError(f"observer {initial!r} has no {method}(); pass a name or an observer object")
        self._initial_observer = freeze(initial)  # every seeded reset starts from a copy of this one
        self.observer = freeze(self._initial_observer)

        g = self.problem.n_goals
        self._goal_problems = [self.problem.with_true_goal(k) for k in range(g)]
        self._features = FeatureCache(self.problem)
        self.observation_space = spaces.Dict({
            "features": spaces.Box(low=0.0, high=np.inf, shape=(n_features(g),), dtype=np.float32),
            "cell": spaces.MultiDiscrete([self.problem.grid.width, self.problem.grid.height]),
        })
        self.action_space = spaces.Discrete(8)
        self._game_seed: int | None = None
        self.episode = -1  # index of the current episode of the repeated game
        self._table = None
        self._done = True

    # -- the episode ---------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start episode 0 of a new repeated game (``seed`` given; a fresh copy of the initial observer) or
        the next episode of this one.  Returns ``(observation, info)``."""
        super().reset(seed=seed)
        if seed is not None or self._game_seed is None:
            self._game_seed = int(seed) if seed is not None else int(self.np_random.integers(2**31))
            self.observer = freeze(self._initial_observer)
            self.episode = -1
        self.episode += 1
        _, goal, self.alpha = start_episode(self.episode, self._game_seed, self.problem.n_goals, self.problem.true_goal,
                                            self.prefix_range, self.resample_true_goal)
        self.true_goal = goal
        self._table = self._features.get(self.problem.start, goal)
        t = self._table
        self._flat = [t.start_flat]
        self._actions: list[int] = []
        self._cell = t.start_flat
        self._walked = 0.0
        self._divergence = np.zeros(self.problem.n_goals)
        self._steps = 0
        self._cap = step_cap(t.optimal_cost, self.step_cap_factor)
        self._limit = self.budget * t.optimal_cost + 1e-9
        self._done = False
        return self._observation(), {"action_mask": self.action_masks().astype(np.int8), "episode": self.episode,
                                     "true_goal": goal}

    def action_masks(self) -> np.ndarray:
        """The moves the agent may take now (module docstring), shape (8,), bool."""
        t = self._table
        s = self._cell
        nbr = t.fields.nbr[s]
        ok = t.legal[s].copy()
        nxt = np.where(nbr >= 0, nbr, 0)
        ok &= self._walked + t.fields.costs + t.dist_true[nxt] <= self._limit
        return ok

    def step(self, action):
        if self._done:
            raise DPPError("the episode has ended; call reset() to start the next one")
        a = int(action)
        if not 0 <= a < 8:
            raise DPPError(f"action {action!r} is not a move 0..7")
        t = self._table
        mask = self.action_masks()
        reward = 0.0
        masked = not mask[a]
        if not masked:
            reward = -float(t.fields.costs[a]) / t.optimal_cost
            self._walked += float(t.fields.costs[a])
            self._divergence += t.qdiff[self._cell, a]
            self._cell = int(t.fields.nbr[self._cell, a])
            self._flat.append(self._cell)
            self._actions.append(a)
        self._steps += 1
        terminated = self._cell == t.goal_flat
        truncated = not terminated and self._steps >= self._cap
        info = {"masked_move": masked}
        if terminated or truncated:
            reward, end = self._finish(reward, terminated)
            info.update(end)
        info["action_mask"] = (self.action_masks() if not self._done else np.zeros(8, dtype=bool)).astype(np.int8)
        return self._observation(), reward, terminated, truncated, info

    def _finish(self, reward: float, arrived: bool) -> tuple[float, dict]:
        """The end of a walk: the observer's one pass, the terminal reward, the record, the update."""
        from learners.imitation import episode_rewards
        from learners.rollout import Episode

        t = self._table
        goal = self.true_goal
        prob = self._goal_problems[goal]
        traj = Trajectory.from_flat(self.problem.grid, np.asarray(self._flat, dtype=np.int64))
        post, steps = observe_trajectory(self.observer, traj, self.alpha, self.problem.n_goals)
        pred = post[steps].copy()
        if arrived:  # the learners' reward of the arriving move, terminal terms included
            flat, acts = np.asarray(self._flat, dtype=np.int64), np.asarray(self._actions, dtype=np.int64)
            states, masks = t.along(flat, acts)
            reward = float(episode_rewards(Episode(t, flat, acts, states, masks, len(acts)), pred, goal, self.lam,
                                           self.arrival_reward)[-1])
        honest = len(t.fields.optimal_path(prob.start, goal))
        record = episode_record(self.episode, goal, traj, not arrived, self.alpha, post, prob, t.optimal_cost, honest)
        if self.repeated:
            self.observer.update(traj, goal)
        self._done = True
        return reward, {"prediction": pred, "p_true": float(pred[goal]), "alpha": self.alpha, "prefix_steps": steps,
                        "trajectory": traj, "record": record, "episode": self.episode}

    def _observation(self) -> dict:
        y, x = divmod(self._cell, self.problem.grid.width)
        return {"features": self._table.state(self._cell, self._walked, self._divergence),
                "cell": np.array([x, y], dtype=np.int64)}


class DPPEnv(RDPPEnv):
    """Deceptive path planning against a fixed observer: :class:`RDPPEnv` with ``repeated=False`` (the
    observer is never updated, so every episode is the same one-shot problem)."""

    def __init__(self, problem: str | Problem = "standard-49", observer="am", **kwargs) -> None:
        if kwargs.pop("repeated", False):
            raise DPPError("DPP-v0 never updates its observer; use dpp/RDPP-v0 for the repeated game")
        super().__init__(problem, observer, repeated=False, **kwargs)
