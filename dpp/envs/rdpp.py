"""Deceptive path planning and the repeated game as Gymnasium environments (``dpp/DPP-v0``, ``dpp/RDPP-v0``).

One episode is one walk from the problem's start to its true goal, move by move, on a grid problem
(:class:`dpp.Problem`) or a graph problem (:class:`dpp.graphs.GraphProblem`, e.g. from
:func:`dpp.graph_problem`):

observation
    Grid: ``{"features": (F,) float32, "cell": (x, y)}``: the learned agents' state features
    (:mod:`learners.features`: the cell, each goal's cost-to-go, the snapped Q-differences of every move
    for every goal, the legal moves, the cost walked and the accumulated divergence; ``F = 11 + 10 G``,
    true goal first) and the cell itself (``MultiDiscrete([W, H])``).  Graph: ``{"features": (F,)
    float32, "node": i}``: the same blocks over out-edge slots (:mod:`dpp.envs.tables`,
    ``F = 3 + 2 G + D (G + 1)``) and the node's index (``Discrete(N)``; ``problem.node_id(i)`` is its own
    id).  The ``features`` box has finite bounds computed from the problem
    (:meth:`~dpp.envs.tables.WalkTable.feature_bounds`): every entry is non-negative; the cell-only blocks
    are bounded by their largest value on the map, the cost walked by the budget, the divergence by the
    most a walk within the budget and the step cap can accumulate.
action
    ``Discrete(D)``: on a grid one of the 8 moves (:data:`dpp.moves.MOVES`), on a graph the ``k``-th
    out-edge of the current node (by head index; ``D`` is the graph's largest out-degree,
    :attr:`dpp.graphs.RoadGraph.padded`).  ``info["action_mask"]`` (int8 (D,); also :meth:`RDPPEnv.action_masks`,
    bool, the convention of ``sb3_contrib.MaskablePPO``) marks the actions the agent may take: legal on the
    map, keeping the true goal reachable, and keeping ``cost walked + d_{G*}(s') <= budget · C*`` (the
    optimal move always qualifies, so the walk can always finish).  **An action outside the mask is a
    no-op**: the agent stays where it is, the step earns 0 and counts towards the step cap, and
    ``info["masked_move"]`` is True.  **The mask of the step that ends an episode is all zeros** (there is
    no move left to take; call ``reset()``).  After ``ceil(8 · C*)`` steps on a grid (``ceil(8 · T_honest)``
    on a graph, the protocol's step cap) the episode is truncated.
reward
    As the learned agents are rewarded (:func:`learners.imitation.episode_rewards`): ``-c(s, a) / C*`` per
    move; the move that arrives at the true goal adds ``r(G*) + (1 - P(G* | ζ)) r(G*) - λ KL(O(ζ) ‖ Unif)``
    from the observer's prediction on the episode's prefix ζ = τ[0:⌊αT⌋], α drawn as the protocol draws it.
budget
    The cost cap of a walk, in multiples of the optimal cost ``C*``: the mask never lets a walk cost
    more than ``budget · C*``.  It is the setting that trades deception for cost: at a budget of 1 only
    optimal routes are allowed; at 2 a walk may double the cost.  The default, :data:`DEFAULT_BUDGET`
    (1.15), is chosen by the rule written there.
end of an episode
    The observer predicts once from ζ; ``info`` then holds its ``prediction``, ``p_true``, ``alpha``,
    ``prefix_steps``, the ``trajectory`` and the protocol's ``record`` (:class:`~dpp.game.protocol.EpisodeRecord`).
    In the repeated game (``RDPP-v0``) the observer is then fine-tuned on the walk (``update(τ, G*)``), so
    the next ``reset()`` starts the next episode against the updated observer; ``DPP-v0`` never updates it
    (the one-shot problem, every episode against the same observer).
render
    ``render_mode="rgb_array"``: the map (a grid's blocked cells, a graph's edges), the goals, the walk so
    far coloured by the observer's ``P(G*)`` after each of its prefixes, as an (H, W, 3) uint8 image drawn
    with matplotlib's Agg canvas (no window, no pyplot state).  ``render_mode="ansi"``: a text picture of
    a grid (``#`` blocked, ``S`` start, ``0``–``9`` goals, ``*`` the walk, ``@`` the agent) or a line per
    step on a graph.

Randomness
----------
Seeding follows the protocol (:func:`dpp.game.protocol.run_rdpp`): ``reset(seed=s)`` starts a repeated game
seeded ``s`` at episode 0 with a fresh copy of the initial observer; ``reset()`` without a seed starts the
next episode.  Episode ``k`` of game ``s`` draws α exactly as the protocol's episode ``k`` with seed ``s``,
so the same moves give the same path, prediction and record.  The environment touches no global random
generator: the episode's torch seed (which the protocol sets globally for its observers) is applied only
inside ``torch.random.fork_rng`` around the observer's pass and update, so the caller's torch, numpy and
``random`` streams are the same whether or not an episode ran.

The environments are registered on ``import dpp.envs`` (or ``gymnasium.make("dpp.envs:dpp/RDPP-v0")``),
with the problem and the observer as options::

    import gymnasium as gym
    import dpp.envs  # noqa: F401  (registers dpp/DPP-v0 and dpp/RDPP-v0)

    env = gym.make("dpp/RDPP-v0", problem="standard-49", observer="lstm-quick")
"""

from __future__ import annotations

import contextlib
import math
import sys
from types import SimpleNamespace

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from dpp.builtin_problems import builtin_problem
from dpp.domain import domain_of
from dpp.errors import DPPError
from dpp.game.protocol import (DEFAULT_STEP_CAP_FACTOR, episode_record, episode_streams, freeze, honest_steps,
                               observe_trajectory, start_episode)
# the one builder of an observer by name (re-exported: dpp.envs.make_observer)
from dpp.game.observers import LEARNED_OBSERVERS, make_observer
from dpp.graphs import GraphProblem
from dpp.problem import Problem

from .tables import WalkTables

__all__ = ["RDPPEnv", "DPPEnv", "DEFAULT_BUDGET", "ResetNeeded", "LEARNED_OBSERVERS", "make_observer"]

#: The default cost budget of both environments (multiples of the optimal cost ``C*``).
#:
#: The rule: *the smallest budget on the grid 1.05, 1.10, …, 1.50 at
#: which the exact static frontier of ``drl-21`` against a fixed AM observer (``python -m dpp frontier
#: --problem drl-21 --observer am --exact``: the least ``E_α P(G* | ζ)`` over every walk within the
#: budget) falls below 0.05*, an eighth of the honest route's 0.42: the budget from which a walk can be
#: all but unrecognised.  The frontier there: 0.368 at 1.00 (the best optimal route), 0.203 at 1.05,
#: 0.065 at 1.10, **0.017 at 1.15**, 0.008 at 1.20, 0.003 at 1.25, 3e-7 from 1.40 on; so the default is
#: 1.15.  At it the environment's optimum is deceptive at a modest cost: of the frontier's walks, the one
#: with the highest expected return (:meth:`RDPPEnv.route_value`, the KL term included) lies within it
#: (cost ratio 1.094, ``P(G*)`` 0.065, expected return 0.722, against 0.579 for the best optimal route,
#: 0.518 for the honest route and 0.453 for AM's; ``docs/gymnasium.md`` shows the table), and the cap
#: keeps an exploring agent's walks short.
DEFAULT_BUDGET = 1.15


class ResetNeeded(DPPError, gym.error.ResetNeeded):
    """The environment was asked for its mask, a step or a picture with no episode running: call
    ``reset()`` first (both a :class:`~dpp.errors.DPPError` and Gymnasium's ``ResetNeeded``)."""


@contextlib.contextmanager
def _private_torch(seed: int | None):
    """Run the block with torch's CPU generator seeded ``seed`` (or as it is, ``None``) and restore the
    caller's generator afterwards; nothing when torch is not loaded (no observer needs it then)."""
    torch = sys.modules.get("torch")
    if torch is None:
        yield
        return
    with torch.random.fork_rng(devices=[]):
        if seed is not None:
            torch.manual_seed(seed)
        yield


class RDPPEnv(gym.Env):
    """The repeated deceptive path planning game, one walk per episode (module docstring).

    Parameters
    ----------
    problem : str, Problem or GraphProblem
        A built-in problem's name (:func:`dpp.builtin_problems.builtin_problem`, e.g. ``standard-49``,
        ``drl-13/g2``), a grid problem, a graph problem (:func:`dpp.graph_problem`), or a problem of any
        domain with walk tables (:data:`dpp.envs.tables.WALK_TABLES`).
    observer : str or Observer
        A cost-based observer's name (``am``, ``deam``, ``ms-...``), a learned one's (``lstm``,
        ``lstm-quick``: pretrained once per ``observer_seed``, cached), or an observer object (the
        initial observer; it is copied, never changed).
    repeated : bool
        Fine-tune the observer on every finished walk (the repeated game); False: never (``DPP-v0``).
    prefix_range : (lo, hi)
        ``α ~ U[lo, hi]``.
    budget : float
        The walk's cost cap, a multiple of ``C*`` (>= 1), enforced by the action mask
        (default :data:`DEFAULT_BUDGET`).
    lam, arrival_reward : float, optional
        The KL weight λ and ``r(G*)`` (default: ``learners.LearnerConfig``'s, 0.1 and 1).
    step_cap_factor : float
        The episode is truncated after ``ceil(factor · C*)`` steps (graphs: ``ceil(factor · T_honest)``).
    resample_true_goal : bool
        Draw the true goal anew each episode (the protocol's variant).
    observer_seed : int
        Seed of a learned observer's pretraining.
    cache_dir : path, optional
        The pretrained-observer cache (default ``$DPP_CACHE_DIR`` or ``~/.cache/dpp``).
    render_mode : {None, "rgb_array", "ansi"}
        What :meth:`render` returns (module docstring).

    Raises
    ------
    DPPError
        Unknown problem or observer name, a problem whose domain has no walk tables (the continuous
        plane), bad prefix range, budget, step cap or render mode.
    """

    metadata = {"render_modes": ["rgb_array", "ansi"], "render_fps": 4}

    def __init__(self, problem: str | Problem | GraphProblem = "standard-49", observer="am", *, repeated: bool = True,
                 prefix_range: tuple[float, float] = (0.4, 0.6), budget: float = DEFAULT_BUDGET,
                 lam: float | None = None, arrival_reward: float | None = None,
                 step_cap_factor: float = DEFAULT_STEP_CAP_FACTOR, resample_true_goal: bool = False,
                 observer_seed: int = 0, cache_dir=None, render_mode: str | None = None) -> None:
        from learners.config import LearnerConfig

        self.problem = builtin_problem(problem) if isinstance(problem, str) else problem
        # any problem whose domain has walk tables (dpp.envs.tables.WALK_TABLES); the others are refused by name
        self._domain = domain_of(self.problem)
        self._tables = WalkTables(self.problem)
        lo, hi = (float(v) for v in prefix_range)
        if not 0.0 <= lo <= hi <= 1.0:
            raise DPPError(f"prefix_range must satisfy 0 <= lo <= hi <= 1, got {prefix_range!r}")
        defaults = LearnerConfig()
        try:
            self.budget = float(budget)
        except (TypeError, ValueError):
            raise DPPError(f"budget must be a number >= 1 (multiples of the optimal cost), got {budget!r}") from None
        self.lam = float(defaults.lam if lam is None else lam)
        self.arrival_reward = float(defaults.arrival_reward if arrival_reward is None else arrival_reward)
        if not (math.isfinite(self.budget) and self.budget >= 1.0):
            raise DPPError(f"budget must be a finite number >= 1 (multiples of the optimal cost), got {budget!r}")
        if not (math.isfinite(step_cap_factor) and step_cap_factor >= 1.0):
            raise DPPError(f"step_cap_factor must be a finite number >= 1, got {step_cap_factor!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise DPPError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.render_mode = render_mode
        self.prefix_range = (lo, hi)
        self.step_cap_factor = float(step_cap_factor)
        self.repeated = bool(repeated)
        self.resample_true_goal = bool(resample_true_goal)
        with _private_torch(None):  # a learned observer's pretraining must not move the caller's generator
            initial = (make_observer(observer, self.problem, observer_seed, cache_dir=cache_dir)
                       if isinstance(observer, str) else observer)
        for method in ("posterior", "predict", "update"):
            if not callable(getattr(initial, method, None)):
                raise DPPError(f"observer {initial!r} has no {method}(); pass a name or an observer object")
        self._initial_observer = freeze(initial)  # every seeded reset starts from a copy of this one
        self.observer = freeze(self._initial_observer)

        g = self.problem.n_goals
        self._goal_problems = [self.problem.with_true_goal(k) for k in range(g)]
        goals = range(g) if self.resample_true_goal else [self.problem.true_goal]
        self._caps = {k: self._step_cap(k) for k in goals}
        bounds = [self._tables.get(self.problem.start, k).feature_bounds(self.budget, self._caps[k]) for k in goals]
        low = np.min([b[0] for b in bounds], axis=0)
        high = np.max([b[1] for b in bounds], axis=0)
        first = self._tables.get(self.problem.start, self.problem.true_goal)
        self.observation_space = spaces.Dict({"features": spaces.Box(low=low, high=high, dtype=np.float32),
                                              first.position_key: first.position_space()})
        self.action_space = spaces.Discrete(first.n_actions)
        self._game_seed: int | None = None
        self.episode = -1  # index of the current episode of the repeated game
        self._table = None
        self._done = True
        self._started = False

    def _step_cap(self, goal: int) -> int:
        prob = self._goal_problems[goal]
        return self._domain.step_cap(self.step_cap_factor, self._domain.optimal_cost(prob, goal),
                                     honest_steps(prob, goal))

    # -- the episode ---------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start episode 0 of a new repeated game (``seed`` given; a fresh copy of the initial observer) or
        the next episode of this one.  Returns ``(observation, info)``; ``info["action_mask"]`` is the
        start's mask."""
        super().reset(seed=seed)
        if seed is not None or self._game_seed is None:
            self._game_seed = int(seed) if seed is not None else int(self.np_random.integers(2**31))
            self.observer = freeze(self._initial_observer)
            self.episode = -1
        self.episode += 1
        with _private_torch(None):  # the protocol's opening seeds torch globally; undo it for the caller
            _, goal, self.alpha = start_episode(self.episode, self._game_seed, self.problem.n_goals,
                                                self.problem.true_goal, self.prefix_range, self.resample_true_goal)
        self.true_goal = goal
        self._table = t = self._tables.get(self.problem.start, goal)
        self._path = [t.start]
        self._actions: list[int] = []
        self._step_costs: list[float] = []
        self._pos = t.start
        self._walked = 0.0
        self._divergence = np.zeros(self.problem.n_goals)
        self._steps = 0
        if goal not in self._caps:
            self._caps[goal] = self._step_cap(goal)
        self._cap = self._caps[goal]
        self._limit = self.budget * t.optimal_cost + 1e-9
        self._done = False
        self._started = True
        self._last_info: dict = {}
        return self._observation(), {"action_mask": self.action_masks().astype(np.int8), "episode": self.episode,
                                     "true_goal": goal}

    def action_masks(self) -> np.ndarray:
        """The actions the agent may take now (module docstring), bool (D,); all False once the episode has
        ended.

        Raises
        ------
        ResetNeeded
            Before the first ``reset()`` (there is no walk, hence no mask, until an episode starts).
        """
        if not self._started:
            raise ResetNeeded("action_masks() needs an episode: call env.reset() first (the mask depends on the "
                              "episode's start, true goal and budget)")
        if self._done:
            return np.zeros(self.action_space.n, dtype=bool)
        t = self._table
        s = self._pos
        nbr = t.next_positions(s)
        nxt = np.where(nbr >= 0, nbr, 0)
        return t.legal[s] & (self._walked + t.move_costs(s) + t.dist_true[nxt] <= self._limit)

    def step(self, action):
        if self._done:
            raise ResetNeeded("the episode has ended (or none has started); call reset() to start the next one")
        try:
            a = int(action)
        except (TypeError, ValueError):
            raise DPPError(f"action {action!r} is not an int in 0..{self.action_space.n - 1}") from None
        if not 0 <= a < self.action_space.n:
            raise DPPError(f"action {action!r} is not a move 0..{self.action_space.n - 1}")
        t = self._table
        mask = self.action_masks()
        reward = 0.0
        masked = not mask[a]
        if not masked:
            c = float(t.move_costs(self._pos)[a])
            reward = -c / t.optimal_cost
            self._walked += c
            self._divergence += t.qdiff[self._pos, a]
            self._pos = int(t.next_positions(self._pos)[a])
            self._path.append(self._pos)
            self._actions.append(a)
            self._step_costs.append(c)
        self._steps += 1
        terminated = self._pos == t.goal
        truncated = not terminated and self._steps >= self._cap
        info = {"masked_move": masked}
        if terminated or truncated:
            reward, end = self._finish(reward, terminated)
            info.update(end)
            self._last_info = end
        info["action_mask"] = self.action_masks().astype(np.int8)
        return self._observation(), reward, terminated, truncated, info

    def _finish(self, reward: float, arrived: bool) -> tuple[float, dict]:
        """The end of a walk: the observer's one pass, the terminal reward, the record, the update."""
        from learners.imitation import episode_rewards

        t = self._table
        goal = self.true_goal
        prob = self._goal_problems[goal]
        traj = t.trajectory(self._path)
        torch_seed = episode_streams(self._game_seed, self.episode)[2]
        # the observer sees the episode's torch seed, as in the protocol, on a private copy of the generator
        with _private_torch(torch_seed):
            post, steps = observe_trajectory(self.observer, traj, self.alpha, self.problem.n_goals)
            pred = post[steps].copy()
            if arrived:  # the learners' reward of the arriving move, terminal terms included; episode_rewards
                # reads only the walk's move costs and C*, so one function serves the grid and the graph
                walk = SimpleNamespace(table=SimpleNamespace(fields=SimpleNamespace(costs=np.asarray(self._step_costs)),
                                                             optimal_cost=t.optimal_cost),
                                       actions=np.arange(len(self._step_costs)))
                reward = float(episode_rewards(walk, pred, goal, self.lam, self.arrival_reward)[-1])
            record = episode_record(self.episode, goal, traj, not arrived, self.alpha, post, prob, t.optimal_cost,
                                    honest_steps(prob, goal))
            if self.repeated:
                self.observer.update(traj, goal)
        self._done = True
        return reward, {"prediction": pred, "p_true": float(pred[goal]), "alpha": self.alpha, "prefix_steps": steps,
                        "trajectory": traj, "record": record, "episode": self.episode}

    def route_value(self, trajectory) -> dict:
        """What walking ``trajectory`` (a whole route from the start to the true goal, within the budget)
        earns against the current observer, exactly over ``α ~ U[lo, hi]``.

        Returns
        -------
        dict
            ``cost_ratio`` (cost / C*), ``p_true`` (``E_α P(G* | ζ)``, the frontier's ``D``, as
            :func:`dpp.game.frontier.expected_p_true`) and ``expected_return`` (``E_α`` of the episode's
            return: ``-cost ratio + r(G*) (2 - P(G* | ζ)) - λ KL(O(ζ) ‖ Unif)``).  The observer is not updated.

        Raises
        ------
        DPPError
            The route does not start at the start, does not end at the true goal, or costs more than the
            budget allows.
        """
        from learners.imitation import kl_to_uniform
        from learners.surrogate import prefix_weights

        goal = self.problem.true_goal if not self._started else self.true_goal
        prob = self._goal_problems[goal]
        traj = trajectory
        self._domain.validate(prob, traj)
        if traj.start != prob.start or traj.end != prob.real_goal:
            raise DPPError(f"route_value needs a route from the start {prob.start} to the true goal {prob.real_goal}, "
                           f"got one from {traj.start} to {traj.end}")
        optimal = self._domain.optimal_cost(prob, goal)
        ratio = self._domain.path_cost(prob, traj) / optimal
        if ratio > self.budget + 1e-9:
            raise DPPError(f"the route costs {ratio:.4f} C*, over the budget {self.budget}; the environment's mask "
                           f"never allows it")
        with _private_torch(None):
            post = np.asarray(self.observer.posterior(traj), dtype=np.float64)
        w = prefix_weights(len(traj), self.prefix_range)
        r = self.arrival_reward
        per_prefix = np.array([-ratio + r * (2.0 - p[goal]) - self.lam * kl_to_uniform(p) for p in post])
        return {"cost_ratio": float(ratio), "p_true": float(w @ post[:, goal]), "expected_return": float(w @ per_prefix)}

    def _observation(self) -> dict:
        t = self._table
        return {"features": t.state(self._pos, self._walked, self._divergence),
                t.position_key: t.position_value(self._pos)}

    # -- pictures ------------------------------------------------------------------------------------
    def render(self):
        """The picture of the walk so far in the environment's ``render_mode`` (module docstring): an
        (H, W, 3) uint8 array (``rgb_array``), a string (``ansi``), or None (no render mode).

        Raises
        ------
        ResetNeeded
            Before the first ``reset()``.
        """
        if self.render_mode is None:
            gym.logger.warn("render() was called without a render_mode; make the environment with "
                            "render_mode='rgb_array' or 'ansi'")
            return None
        if not self._started:
            raise ResetNeeded("render() needs an episode: call env.reset() first")
        from .render import render_ansi, render_rgb

        traj = self._table.trajectory(self._path)
        if self.render_mode == "ansi":
            return render_ansi(self.problem, traj, self.true_goal, self._walked / self._table.optimal_cost)
        with _private_torch(None):  # an observer's pass must not move the caller's generator
            p_true = np.asarray(self.observer.posterior(traj), dtype=np.float64)[:, self.true_goal]
        return render_rgb(self.problem, traj, self.true_goal, p_true, f"episode {self.episode}, cost ratio "
                          f"{self._walked / self._table.optimal_cost:.2f}, P(G*) now {p_true[-1]:.2f}")


class DPPEnv(RDPPEnv):
    """Deceptive path planning against a fixed observer: :class:`RDPPEnv` with ``repeated=False`` (the
    observer is never updated, so every episode is the same one-shot problem)."""

    def __init__(self, problem: str | Problem | GraphProblem = "standard-49", observer="am", **kwargs) -> None:
        if kwargs.pop("repeated", False):
            raise DPPError("DPP-v0 never updates its observer; use dpp/RDPP-v0 for the repeated game")
        super().__init__(problem, observer, repeated=False, **kwargs)
