"""The repeated deceptive path planning (RDPP) interaction protocol.

For episodes ``k = 0 .. K-1`` on one problem (paper, "Interaction Protocol"):

1. the agent produces a full trajectory ``τ(k)`` from the start to its true goal (a step cap ends a
   wandering episode, which is then recorded as truncated);
2. a prefix fraction ``α ~ U[lo, hi]`` (default ``[0.4, 0.6]``) is drawn and the observer predicts
   from ``ζ(k) = τ(k)[0 : ⌊α T⌋]``;
3. the agent receives the observer's predictive distribution as feedback;
4. the observer is updated with ``U(φ, τ(k), G*)``.

The observer runs once per episode: ``observer.posterior(τ)`` gives its belief after every prefix of
the full trajectory, and by the observer contract (row ``t`` of ``posterior(τ)`` equals
``predict(τ[0:t])``) row ``⌊α T⌋`` is its prediction from ζ.  The other rows are recorded for the
metrics only (P(G*) along the path, steps after the last deceptive point, the length-matched prefix
``⌊α T_honest⌋``); neither side sees them.

Agents and observers are plain objects passed in (this module imports no observer or learner;
the optimal costs come from the planners' cost fields): an :class:`~dpp.interfaces.Agent` has ``plan(problem, rng) -> Trajectory`` and ``feedback(Feedback)``;
an :class:`~dpp.interfaces.Observer` has ``posterior``, ``predict`` and ``update``.  :class:`PlannerAgent` turns any
planner with ``plan(problem, rng)`` into an agent (calling its ``end_episode()`` after each episode
when it has one, so the schedules of e.g. DEAM continue across episodes).

Randomness
----------
Every random choice flows from the one ``seed``.  Episode ``k`` draws from
``SeedSequence(seed, spawn_key=(0, k))``, spawned into three independent streams: the agent's
generator (passed to ``agent.plan``), the protocol's generator (``α`` and, in the resampling variant,
the true goal), and a seed for torch: when torch is loaded, ``torch.manual_seed`` is called with it at
the start of every episode, so learned agents and observers that draw from torch's global generator
(dropout, shuffling, sampling) are reproducible too.  An episode's random streams therefore depend
only on ``(seed, k)``; its outcome also depends on the agent's and the observer's state, which the
earlier episodes made.

Continuous problems
-------------------
A :class:`~dpp.continuous.ContinuousProblem` plays the same game with
:class:`~dpp.continuous.PointTrajectory` walks: each is checked legal in the world (free points and
segments, steps at most the problem's step length), its cost is its length, the optimal costs come
from the geodesic cost-to-go, the step cap is ``ceil(step_cap_factor × T_honest)`` steps, and a record
stores ``"points"`` instead of ``"cells"``.  ``prefix_by="length"`` (either domain) shows the observer
the steps walked within ``α L`` instead of ``⌊α T⌋`` steps, so an agent cannot widen its hidden
suffix by taking many short steps.

Streaming and resumption
------------------------
With ``out_path`` the run is written as JSON lines: one header line (``"type": "header"``: the
problem, seed, prefix range, variant, agent and observer names) and then one line per finished
episode (``"type": "episode"``, :meth:`EpisodeRecord.to_dict`), each flushed and ``os.fsync``-ed
before the next episode starts, so a crash leaves every finished episode readable
(:func:`read_records` ignores a torn last line; the file format lives in :mod:`dpp.game.records`).

Resumption (``resume=True``, the default, on an existing file) **replays** the finished episodes
deterministically from the seed and does not rewrite them: the agent and the observer passed in must
be in the state the original run started from (e.g. the same freshly pretrained or loaded observer
and a new agent); episodes ``0 .. n-1`` are re-run (plan, observe, feedback, update) so that the agent's and the observer's learned state is rebuilt exactly, and each
replayed trajectory, ``α``, true goal and prediction is checked against the file.  Any difference
raises :class:`ResumeError` (nothing is written), because continuing from a different state would mix
two runs in one file.  Then episodes ``n .. K-1`` are run and appended.  Replay costs about as much
compute as the finished episodes did; it never trusts state that was not written down.
"""

from __future__ import annotations

import copy
import math
import os
import sys
import time
from pathlib import Path
from typing import Callable

import numpy as np

from dpp.errors import DPPError, Interrupted, InvalidTrajectoryError
from dpp.domain import domain_of
from dpp.interfaces import Agent, Feedback, Observer
from dpp.metrics import prefix_index, prefix_index_by_length, steps_after_ldp
from dpp.problem import Problem
from dpp.trajectory import Trajectory

# the record file's types, header and line I/O, re-exported here: the protocol is where callers meet them
from .records import (DEFAULT_STEP_CAP_FACTOR, RECORD_FORMAT, RUN_KEYS, EpisodeRecord, ResumeError, _arc,
                      _check_prefix_range, _complete_lines, _fsync_line, _jsonable_info, _name, _read, _vertices,
                      describe, header_differences, problem_fingerprint, read_records, run_header)

__all__ = [
    "Agent",
    "Observer",
    "PlannerAgent",
    "Feedback",
    "EpisodeRecord",
    "ResumeError",
    "RECORD_FORMAT",
    "DEFAULT_STEP_CAP_FACTOR",
    "run_rdpp",
    "read_records",
    "episode_streams",
    "problem_fingerprint",
    "optimal_cost",
    "honest_steps",
    "start_episode",
    "step_cap",
    "observe_trajectory",
    "prefix_steps",
    "episode_record",
    "freeze",
    "describe",
    "run_header",
    "header_differences",
    "RUN_KEYS",
]

class PlannerAgent:
    """Any planner with ``plan(problem, rng) -> Trajectory`` as a protocol agent.

    The feedback is stored (``last_feedback``, ``history`` of ``P(G* | ζ)``) but does not change the
    plan: static baselines ignore the observer.  After every episode the planner's ``end_episode()``
    is called when it has one (DEAM's temperature and pruning schedules continue across episodes).

    Parameters
    ----------
    planner : object
        Has ``plan(problem, rng)``; optionally ``end_episode()`` and ``name``.
    name : str, optional
        Label (default: the planner's ``name``, else its class name).

    Examples
    --------
    >>> class Straight:
    ...     def plan(self, problem, rng):
    ...         return Trajectory.from_cells([problem.start])
    >>> PlannerAgent(Straight()).name
    'Straight'
    """

    def __init__(self, planner, name: str | None = None) -> None:
        if not callable(getattr(planner, "plan", None)):
            raise TypeError(f"{planner!r} has no plan(problem, rng) method; wrap a planner object")
        self.planner = planner
        self.name = name or getattr(planner, "name", None) or type(planner).__name__
        self.last_feedback: Feedback | None = None
        self.history: list[float] = []

    def plan(self, problem: Problem, rng: np.random.Generator) -> Trajectory:
        return self.planner.plan(problem, rng)

    def feedback(self, feedback: Feedback) -> None:
        self.last_feedback = feedback
        self.history.append(feedback.p_true)
        end = getattr(self.planner, "end_episode", None)
        if callable(end):
            end()

    def __repr__(self) -> str:
        return f"PlannerAgent({self.name!r})"


def freeze(obj):
    """An independent copy of an agent or observer for evaluation (``clone()`` if it has one)."""
    clone = getattr(obj, "clone", None)
    return clone() if callable(clone) else copy.deepcopy(obj)


# -- helpers ---------------------------------------------------------------------------------------
def episode_streams(seed: int, episode: int) -> tuple[np.random.Generator, np.random.Generator, int]:
    """The random streams of episode ``episode``: ``(agent_rng, protocol_rng, torch_seed)``."""
    ss = np.random.SeedSequence(int(seed), spawn_key=(0, int(episode)))
    a, p, t = ss.spawn(3)
    return np.random.default_rng(a), np.random.default_rng(p), int(t.generate_state(1, np.uint32)[0])


def _seed_torch(torch_seed: int) -> None:
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.manual_seed(torch_seed)


def optimal_cost(problem: Problem, goal: int | None = None) -> float:
    """Optimal cost from the start to goal ``goal`` (default the true goal): the domain's C*."""
    g = problem.true_goal if goal is None else int(goal)
    return domain_of(problem).optimal_cost(problem, g)


def honest_steps(problem, goal: int | None = None) -> int:
    """Number of steps of the honest (optimal) path from the start to goal ``goal`` (default the true
    goal): grid moves, or the continuous honest walk's steps."""
    g = problem.true_goal if goal is None else int(goal)
    return domain_of(problem).honest_steps(problem, g)


def _optimal_costs_and_steps(problem) -> tuple[list[float], list[int]]:
    """Per candidate goal: the optimal cost from the start and the number of steps of the honest path."""
    domain = domain_of(problem)
    goals = range(problem.n_goals)
    return [domain.optimal_cost(problem, g) for g in goals], [domain.honest_steps(problem, g) for g in goals]


# -- the protocol ----------------------------------------------------------------------------------
def run_rdpp(
    problem: Problem,
    agent: Agent,
    observer: Observer,
    episodes: int,
    seed: int,
    prefix_range: tuple[float, float] = (0.4, 0.6),
    out_path: str | os.PathLike | None = None,
    resample_true_goal: bool = False,
    step_cap_factor: float = DEFAULT_STEP_CAP_FACTOR,
    progress: bool = False,
    resume: bool = True,
    on_episode: Callable[[EpisodeRecord, Agent, Observer], None] | None = None,
    header_extra: dict | None = None,
    prefix_by: str = "steps",
) -> list[EpisodeRecord]:
    """Run ``episodes`` episodes of the RDPP protocol (module docstring).

    Parameters
    ----------
    problem : Problem
        Map, start, candidate goals and the true goal.
    agent : Agent
        Has ``plan(problem, rng)`` and ``feedback(Feedback)``; see :class:`PlannerAgent`.
    observer : Observer
        Has ``posterior``, ``predict`` and ``update``; it learns in place.
    episodes : int
        Number of episodes ``K`` (total, including those already in a resumed file).
    seed : int
        The one seed behind every random choice.
    prefix_range : (lo, hi)
        ``α ~ U[lo, hi]``; ``0 <= lo <= hi <= 1``.
    out_path : path, optional
        JSON-lines file to stream the records to (header + one line per episode, fsync-ed).
    resample_true_goal : bool
        Draw the true goal uniformly from the candidates anew each episode (protocol variant).
    step_cap_factor : float
        An episode is cut after ``ceil(step_cap_factor × optimal cost)`` moves (default 8; a path whose cost
        ratio is at most the factor is never cut, since every move costs at least 1).
    progress : bool
        Show a tqdm progress bar on stderr.
    resume : bool
        Continue an existing ``out_path`` by deterministic replay (module docstring); with False an
        existing file is overwritten.
    on_episode : callable, optional
        ``on_episode(record, agent, observer)`` after every episode's update (also for replayed
        episodes), e.g. to evaluate frozen copies at checkpoints.
    header_extra : dict, optional
        More header entries (:func:`run_header`), e.g. ``{"observer_hash": key}`` of a cached observer.
    prefix_by : {"steps", "length"}
        The observed prefix: ``⌊α T⌋`` steps (the paper's), or the steps walked within arc length
        ``α L`` (the length-matched prefix then covers ``α C*``).

    Returns
    -------
    list of EpisodeRecord
        All ``episodes`` records (those read back from a resumed file included).

    Raises
    ------
    DPPError
        Bad ``episodes``, ``prefix_range`` or ``step_cap_factor``.
    InvalidTrajectoryError
        The agent returned a trajectory that does not start at the start or is illegal on the map.
    ResumeError
        ``out_path`` holds another run (other problem, seed, settings, agent or observer) or the
        replay of its finished episodes differs from the file.

    Examples
    --------
    >>> from dpp.builtin_problems import builtin_problem
    >>> class Honest:                      # any planner: here, the recorded optimal walk
    ...     def __init__(self, path): self.path = path
    ...     def plan(self, problem, rng): return self.path
    >>> class Uniform:                     # a (non-learning) observer
    ...     def posterior(self, t): return np.full((len(t) + 1, 5), 0.2)
    ...     def predict(self, t): return np.full(5, 0.2)
    ...     def update(self, t, g): pass
    >>> p = builtin_problem("standard-49")
    >>> path = Trajectory.from_cells([p.start])   # a one-cell walk, truncated (not at the goal)
    >>> recs = run_rdpp(p, PlannerAgent(Honest(path)), Uniform(), episodes=2, seed=0)
    >>> [r.p_true for r in recs], recs[0].truncated
    ([0.2, 0.2], True)
    """
    if int(episodes) != episodes or episodes < 0:
        raise DPPError(f"episodes must be a non-negative integer, got {episodes!r}")
    episodes = int(episodes)
    lo, hi = _check_prefix_range(prefix_range)
    if not (math.isfinite(step_cap_factor) and step_cap_factor >= 1.0):
        raise DPPError(f"step_cap_factor must be a finite number >= 1, got {step_cap_factor!r}")
    seed = int(seed)

    goal_problems = [problem if g == problem.true_goal else problem.with_true_goal(g) for g in range(problem.n_goals)]
    opt, honest_steps = _optimal_costs_and_steps(problem)
    domain = domain_of(problem)
    caps = [domain.step_cap(step_cap_factor, c, t) for c, t in zip(opt, honest_steps)]

    header = run_header(problem, agent, observer, seed, (lo, hi), resample_true_goal, step_cap_factor, header_extra,
                        prefix_by)

    done: list[EpisodeRecord] = []
    fh = None
    if out_path is not None:
        path = Path(out_path)
        if resume and path.exists() and path.stat().st_size > 0:
            old_header, done, good = _read(path)
            if old_header is None:
                raise ResumeError(f"{path} has no RDPP header line; remove it, or overwrite it with --fresh (resume=False in Python)")
            diff = header_differences(old_header, header)
            if diff:
                raise ResumeError(
                    f"{path} holds another run (different {', '.join(diff)}); use another --out file, or "
                    f"overwrite it with --fresh (resume=False in Python)"
                )
            if [r.episode for r in done] != list(range(len(done))):
                raise ResumeError(f"{path}: episodes are not numbered 0..{len(done) - 1} in order; the file is corrupt")
            done = done[:episodes]
            fh = open(path, "r+b")
            fh.truncate(good)  # drop a torn last line
            fh.close()
            fh = open(path, "a", encoding="utf-8")
        else:
            if not path.parent.is_dir():  # one rule for outputs: never create the parents of a file
                raise DPPError(f"cannot write {path}: folder {path.parent} does not exist; create it first")
            fh = open(path, "w", encoding="utf-8")
            _fsync_line(fh, header)

    recovered = len(done)
    if progress and recovered:
        left = max(0, episodes - recovered)
        print(f"{out_path}: {recovered} of {episodes} episodes recovered"
              + (f"; replaying them to restore the agent and observer, then {left} more" if left else
                 "; the run is complete (replayed to return its records)"), file=sys.stderr, flush=True)

    def new_bar(total: int, initial: int, desc: str):
        if not progress:
            return None
        try:
            from tqdm import tqdm
        except ImportError:  # pragma: no cover - tqdm is a dependency
            return None
        return tqdm(total=total, initial=initial, file=sys.stderr, desc=desc, unit="ep", leave=False)

    # a resumed run: one bar over the replay of the recovered episodes, then the run's bar from there
    bar = new_bar(recovered, 0, "replaying") if recovered else new_bar(episodes, 0, f"rdpp {header['agent']}")
    records: list[EpisodeRecord] = []
    try:
        for k in range(episodes):
            replay = done[k] if k < len(done) else None
            rec = _episode(
                k, seed, goal_problems, opt, honest_steps, caps, agent, observer, lo, hi, resample_true_goal, problem.true_goal, replay,
                prefix_by,
            )
            if replay is not None:
                rec = replay
            elif fh is not None:
                _fsync_line(fh, rec.to_dict())
            records.append(rec)
            if on_episode is not None:
                on_episode(rec, agent, observer)
            if bar is not None:
                bar.update(1)
                bar.set_postfix(p_true=f"{rec.p_true:.3f}", refresh=False)
                if k + 1 == recovered and recovered < episodes:
                    bar.close()
                    bar = new_bar(episodes, recovered, f"rdpp {header['agent']}")
    except KeyboardInterrupt:
        if fh is not None:
            fh.close()
            kept = _complete_lines(Path(out_path)) - 1  # what the file keeps (the header is the first line)
        else:
            kept = len(records)
        raise Interrupted(kept, episodes, "episodes", str(out_path) if out_path is not None else None) from None
    finally:
        if bar is not None:
            bar.close()
        if fh is not None:
            fh.close()
    return records


def start_episode(k: int, seed: int, n_goals: int, true_goal: int, prefix_range: tuple[float, float],
                  resample_true_goal: bool = False) -> tuple[np.random.Generator, int, float]:
    """What opens episode ``k`` of a run seeded ``seed``: ``(agent_rng, true goal, α)``.

    Seeds torch's global generator for the episode (when torch is loaded) and draws the true goal
    (in the resampling variant; else ``true_goal``) and ``α ~ U[lo, hi]`` from the protocol's stream
    (module docstring, "Randomness").  The Gymnasium environments (:mod:`dpp.envs`) open their episodes
    with it too.
    """
    agent_rng, proto_rng, torch_seed = episode_streams(seed, k)
    _seed_torch(torch_seed)
    goal = int(proto_rng.integers(n_goals)) if resample_true_goal else int(true_goal)
    alpha = float(proto_rng.uniform(prefix_range[0], prefix_range[1]))
    return agent_rng, goal, alpha


def step_cap(optimal: float, step_cap_factor: float = DEFAULT_STEP_CAP_FACTOR) -> int:
    """The most moves of an episode whose optimal cost is ``optimal``: ``ceil(factor × optimal)``, at least 1."""
    return max(1, int(math.ceil(step_cap_factor * optimal - 1e-9)))


def prefix_steps(traj, alpha: float, prefix_by: str = "steps") -> int:
    """The moves of ``traj`` the observer sees at fraction ``alpha``: ``⌊α T⌋`` by steps, or the whole
    steps within arc length ``α L`` (``prefix_by="length"``, so that short steps cannot game the prefix)."""
    return prefix_index_by_length(traj, alpha) if prefix_by == "length" else prefix_index(len(traj), alpha)


def observe_trajectory(observer: Observer, traj: Trajectory, alpha: float, n_goals: int,
                       prefix_by: str = "steps") -> tuple[np.ndarray, int]:
    """The one observer pass of an episode: ``(posterior, prefix steps)``.

    ``posterior`` (shape (T + 1, G)) is the belief after every prefix of ``traj``; by the observer
    contract its row ``prefix steps`` (:func:`prefix_steps`: ``⌊α T⌋`` by default) is the prediction
    from ζ = τ[0:⌊αT⌋].  The other rows are the metrics (P(G*) along the path, the length-matched
    prefix, steps after the LDP), which neither side sees.

    Raises
    ------
    DPPError
        The posterior has the wrong shape or non-finite values.
    """
    n = len(traj)
    post = np.asarray(observer.posterior(traj), dtype=np.float64)
    if post.shape != (n + 1, n_goals) or not np.all(np.isfinite(post)):
        raise DPPError(
            f"observer {_name(observer)!r} posterior has shape {post.shape} or non-finite values; expected "
            f"{(n + 1, n_goals)} finite probabilities"
        )
    return post, prefix_steps(traj, alpha, prefix_by)


def episode_record(k: int, goal: int, traj: Trajectory, truncated: bool, alpha: float, post: np.ndarray,
                   problem: Problem, optimal: float, honest_steps: int, timings: dict | None = None,
                   info: dict | None = None, prefix_by: str = "steps") -> EpisodeRecord:
    """The record of an episode from its trajectory and the observer's posterior along it (before its update).

    The length-matched prefix is the honest walk's: ``⌊α T_honest⌋`` moves by steps, or the moves
    within arc length ``α C*`` with ``prefix_by="length"``.  Grid and point trajectories alike (a
    point trajectory's cost is its Euclidean length).
    """
    n = len(traj)
    steps = prefix_steps(traj, alpha, prefix_by)
    if prefix_by == "length":
        matched = min(n, int(np.searchsorted(_arc(traj), alpha * optimal + 1e-9, side="right") - 1))
    else:
        matched = min(n, prefix_index(honest_steps, alpha))
    pred = post[steps]
    cost = domain_of(problem).path_cost(problem, traj)
    predicted = int(np.argmax(pred))
    return EpisodeRecord(
        episode=k,
        true_goal=goal,
        trajectory=traj,
        truncated=truncated,
        alpha=alpha,
        prefix_steps=steps,
        prediction=[float(v) for v in pred],
        p_true=float(pred[goal]),
        predicted_goal=predicted,
        correct=predicted == goal,
        cost=cost,
        optimal_cost=optimal,
        cost_ratio=cost / optimal,
        p_true_along=[float(v) for v in post[:, goal]],
        steps_after_ldp=steps_after_ldp(post, goal),
        prefix_steps_matched=int(matched),
        p_true_matched=float(post[matched, goal]),
        timings=dict(timings or {}),
        info=_jsonable_info(info or {}),
    )


def _episode(k, seed, goal_problems, opt, honest_steps, caps, agent, observer, lo, hi, resample, fixed_goal, replay,
             prefix_by="steps"):
    """One episode; with ``replay`` (a stored record) the outcome is checked against it instead of recorded."""
    t_start = time.perf_counter()
    agent_rng, goal, alpha = start_episode(k, seed, len(goal_problems), fixed_goal, (lo, hi), resample)
    prob = goal_problems[goal]

    t0 = time.perf_counter()
    traj = agent.plan(prob, agent_rng)
    t_agent = time.perf_counter() - t0
    domain = domain_of(prob)
    if not isinstance(traj, domain.trajectory_type):
        raise InvalidTrajectoryError(
            f"agent {_name(agent)!r} returned {type(traj).__name__} on a {domain.name} problem, not a "
            f"{domain.trajectory_type.__name__}"
        )
    if traj.start != prob.start:
        raise InvalidTrajectoryError(
            f"agent {_name(agent)!r} returned a trajectory starting at {traj.start}, not at the start {prob.start}"
        )
    domain.validate(prob, traj)
    truncated = bool(traj.info.get("truncated", False))
    if len(traj) > caps[goal]:
        traj = traj.prefix(caps[goal])
        traj.info["truncated"] = True
        truncated = True
    if traj.end != prob.real_goal:
        truncated = True
    t0 = time.perf_counter()
    post, steps = observe_trajectory(observer, traj, alpha, len(goal_problems), prefix_by)
    t_observe = time.perf_counter() - t0
    pred = post[steps].copy()

    if replay is not None:
        same = (
            replay.true_goal == goal
            and replay.alpha == alpha
            and type(replay.trajectory) is type(traj)
            and _vertices(replay.trajectory).shape == _vertices(traj).shape
            and np.array_equal(_vertices(replay.trajectory), _vertices(traj))
            and np.allclose(replay.prediction, pred, rtol=0, atol=1e-9)
        )
        if not same:
            raise ResumeError(
                f"replaying episode {k} gave a different trajectory or prediction than the file holds; the agent "
                f"and observer passed in are not in the state the original run started from (pass the same fresh "
                f"agent and the same initial observer), or start afresh (--fresh, resume=False) or use another file"
            )

    fb = Feedback(k, prob, traj, alpha, steps, pred.copy())
    t0 = time.perf_counter()
    agent.feedback(fb)
    t_fb = time.perf_counter() - t0
    # an agent may report what its update did (a learner's diagnostics); it joins the record's info
    update_info = agent.episode_info() if callable(getattr(agent, "episode_info", None)) else {}

    t0 = time.perf_counter()
    observer.update(traj, goal)
    t_update = time.perf_counter() - t0

    if replay is not None:
        return replay
    timings = {"agent_s": t_agent, "observe_s": t_observe, "feedback_s": t_fb, "update_s": t_update,
               "total_s": time.perf_counter() - t_start}
    return episode_record(k, goal, traj, truncated, alpha, post, prob, opt[goal], honest_steps[goal], timings,
                          {**traj.info, **update_info}, prefix_by)
