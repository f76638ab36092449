"""The pirate deception setting (Nichols et al.; paper, "Results of Pirate Deception Experiment").

Pirates start on random free cells.  The agent walks its trajectory ``c_0 .. c_T``; at each step of
the agent the observer predicts from the agent's prefix so far, and every pirate moves one step along
a shortest path toward the candidate goal with the highest predicted probability.  One step
``t = 1 .. T`` is, in order:

1. the agent moves to ``c_t``; if a pirate stands on ``c_t`` the agent is captured (this includes a
   pirate standing on the true goal when the agent arrives there);
2. if ``t == T`` the agent has arrived and escaped;
3. the observer's belief after cells ``0..t`` names the target ``argmax_G P(G | c_0..c_t)`` (lowest
   index on ties); every pirate steps to the neighbour on a shortest path toward it (it stays once
   there; ties between equally short moves go to the lowest action index of ``dpp.moves.MOVES``);
4. if a pirate now stands on ``c_t`` the agent is captured.

Moves alternate (agent, then pirates), so the two can never swap cells unnoticed.  Pirate start cells
are drawn uniformly, without replacement, from the free cells other than the start and the candidate
goals from which every candidate goal can be reached, restricted further by the *pirate rule*
(:data:`PIRATE_RULES`, parameter ``rule``):

``"anywhere"``      any such cell; capture as above (the rule of the first implementation, kept by
                    name).  A pirate
                    that starts near the true goal gets there first whenever the observer names it
                    in time, so against a learned observer nearly every agent that detours is caught
                    (capture 0.9-1.0 for every method on ``pirate-49``): the study cannot rank methods.
``"no-closer"``     only cells whose cost-to-go to *every* candidate goal is at least the agent's
                    start's: no pirate starts with a head start to any goal, and the placement does
                    not depend on which goal is true.  Where the agent starts in a corner few cells
                    qualify (4 on ``pirate-49``).
``"no-head-start"`` (the default, :data:`DEFAULT_PIRATE_RULE`) only cells whose cost-to-go to the
                    *true* goal is at least the agent's start's (the placement knows the true goal;
                    the pirates' moves still follow the observer alone).
                    A pirate can then reach the goal first only if the observer names it while the
                    agent's detour still leaves the time: capture measures deception's cost (the
                    detour) against its benefit (late recognition), and an honest walk is safe except
                    for ties of step counts (a pirate's shortest path can take fewer moves than the
                    agent's for the same cost).
``"en-route"``      any cell, but the true goal is a harbour: an agent that arrives there is safe even
                    if a pirate stands on it, so a pirate captures only by meeting the agent on its way.

The pirates move with the agent's moves (8-connected, no corner cutting) and do not affect the agent,
which does not see them.  The observer's belief after every prefix comes from one
``observer.posterior(τ)`` call: by the observer contract its row ``t`` equals ``predict(τ[0:t])``.

Capture probability (paper): agents and observers are frozen after a number of interactions of the
RDPP protocol (:func:`dpp.game.protocol.run_rdpp`) and ``trials`` random trials are run with the frozen
copies (no feedback, no update): :func:`capture_probability`, :func:`run_pirate_study`.

Shortest paths come from the planners' Numba cost fields (:func:`planners.fields.problem_fields`).
"""

from __future__ import annotations

import os
import math
from dataclasses import dataclass, field

import numpy as np

from dpp.errors import DPPError, InvalidTrajectoryError
from dpp.grid import GridMap
from dpp.moves import SQRT2, move_costs
from dpp.problem import Problem
from dpp.trajectory import Trajectory
from planners.kernels import SNAP
from planners.fields import problem_fields

from .protocol import _seed_torch, freeze, optimal_cost, run_rdpp

__all__ = [
    "PIRATE_RULES",
    "DEFAULT_PIRATE_RULE",
    "wilson_interval",
    "next_step_table",
    "PirateWorld",
    "PirateTrial",
    "PirateResult",
    "PirateStudy",
    "simulate_pirates",
    "capture_probability",
    "run_pirate_study",
]


#: Pirate rules (start cells and what counts as a capture); see the module docstring.
PIRATE_RULES: tuple[str, ...] = ("anywhere", "no-closer", "no-head-start", "en-route")
#: The rule of :func:`capture_probability` and :func:`run_pirate_study` unless told otherwise.  On
#: ``pirate-49`` against the learned observer (100 trials after 50/200/400 interactions) it separates the
#: methods where ``"anywhere"`` does not: honest 0.05-0.08, DEAM 0.62-0.70, ds4 0.88-1.00, AM 1.00
#: (``"anywhere"``: 0.91-1.00 for all four; ``"en-route"``: 0.00-0.06 for all four).
DEFAULT_PIRATE_RULE = "no-head-start"


def _check_rule(rule: str) -> str:
    if rule not in PIRATE_RULES:
        raise DPPError(f"unknown pirate rule {rule!r}; choose one of {', '.join(PIRATE_RULES)}")
    return rule


def wilson_interval(successes: int, trials: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (95 % for the default ``z``).

    Parameters
    ----------
    successes, trials : int
        ``0 <= successes <= trials``, ``trials >= 1``.
    z : float
        Standard-normal quantile of the two-sided level.

    Returns
    -------
    (float, float)
        Lower and upper bound in [0, 1]; unlike the normal approximation it stays informative at 0
        and ``trials`` successes (e.g. 0 of 100 gives (0, 0.037)).
    """
    n, k = int(trials), int(successes)
    if n < 1 or not 0 <= k <= n:
        raise DPPError(f"a Wilson interval needs 0 <= successes <= trials and trials >= 1, got {k} of {n}")
    p = k / n
    den = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return max(0.0, centre - half), min(1.0, centre + half)


def next_step_table(grid: GridMap, dist: np.ndarray, diagonal_cost: float = SQRT2) -> np.ndarray:
    """For each target and cell, the next cell of a shortest path toward the target, shape (G, N).

    The successor minimises ``move cost + cost-to-go`` (lowest action index on ties); a target cell,
    and a cell from which the target cannot be reached, map to themselves.  Ties are exact: the
    Q-differences ``c(a) + d(s') − d(s)`` are snapped to multiples of 1e-6 first (as the planners
    do), since routes of equal cost in exact arithmetic (sums of 1 and √2 accumulated in other
    orders) can differ by float rounding.
    """
    nbr = grid.neighbours(8, False)
    costs = move_costs(diagonal_cost)
    dist = np.atleast_2d(dist)
    n = grid.n_cells
    table = np.empty(dist.shape, dtype=np.int64)
    safe = np.where(nbr >= 0, nbr, 0)
    for g in range(dist.shape[0]):
        here = np.where(np.isfinite(dist[g]), dist[g], 0.0)[:, None]
        qdiff = np.where(nbr >= 0, costs[None, :] + dist[g][safe] - here, np.inf)  # (N, 8)
        through = np.rint(qdiff * SNAP) / SNAP  # inf stays inf
        best = np.argmin(through, axis=1)
        nxt = nbr[np.arange(n), best]
        stay = ~np.isfinite(through[np.arange(n), best]) | (dist[g] == 0) | ~np.isfinite(dist[g])
        table[g] = np.where(stay, np.arange(n), nxt)
    return table


@dataclass
class PirateWorld:
    """Precomputed pirate moves for a problem: distance fields and next-step tables of its goals.

    ``rule`` (one of :data:`PIRATE_RULES`) decides the start cells and whether the true goal is a
    harbour; see the module docstring.
    """

    problem: Problem
    dist: np.ndarray
    table: np.ndarray
    start_cells: np.ndarray
    rule: str = "anywhere"

    @classmethod
    def of(cls, problem: Problem, rule: str = DEFAULT_PIRATE_RULE) -> "PirateWorld":
        """The world of ``problem`` under pirate rule ``rule``.

        Raises
        ------
        DPPError
            An unknown rule, or no cell the rule allows.
        """
        _check_rule(rule)
        grid = problem.grid
        dist = np.asarray(problem_fields(problem).dist)
        table = next_step_table(grid, dist, problem.diagonal_cost)
        ok = grid.passable.ravel() & np.all(np.isfinite(dist), axis=0)
        for c in (problem.start, *problem.goals):
            ok[grid.index(c)] = False
        s = grid.index(problem.start)
        with np.errstate(invalid="ignore"):
            if rule == "no-closer":  # no closer to any goal than the agent's start (float-noise slack)
                ok &= np.all(dist >= dist[:, s : s + 1] - 1e-9, axis=0)
            elif rule == "no-head-start":
                ok &= dist[problem.true_goal] >= dist[problem.true_goal, s] - 1e-9
        cells = np.flatnonzero(ok)
        if cells.size == 0:
            raise DPPError(f"no free cell of {problem!r} can start a pirate under rule {rule!r} "
                           f"(every goal must be reachable from it); choose another --pirate-rule")
        return cls(problem, dist, table, cells, rule)

    def draw_starts(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` distinct random pirate start cells (flat indices)."""
        if n > self.start_cells.size:
            raise DPPError(f"{n} pirates need {n} free start cells; {self.problem!r} has {self.start_cells.size}")
        return rng.choice(self.start_cells, size=n, replace=False).astype(np.int64)


@dataclass
class PirateTrial:
    """One pirate trial.

    Attributes
    ----------
    captured : bool
    capture_step : int or None
        The agent step ``t`` (1-based number of moves made) at which it was captured.
    reached_goal : bool
        The agent arrived at its true goal uncaptured.
    pirate_cells : ndarray, shape (S + 1, P, 2)
        ``(x, y)`` of every pirate at the start and after each of its moves.
    targets : list of int
        The goal the pirates headed for after each agent step.
    """

    captured: bool
    capture_step: int | None
    reached_goal: bool
    pirate_cells: np.ndarray
    targets: list[int] = field(default_factory=list)


def simulate_pirates(problem: Problem, trajectory: Trajectory, beliefs: np.ndarray, pirate_starts,
                     world: PirateWorld | None = None, rule: str | None = None) -> PirateTrial:
    """Run one pirate trial for a fixed agent trajectory and the observer's beliefs along it.

    Parameters
    ----------
    problem : Problem
    trajectory : Trajectory
        The agent's walk ``c_0 .. c_T``.
    beliefs : ndarray, shape (T + 1, G)
        Row ``t``: the observer's P(G | c_0..c_t).
    pirate_starts : sequence of (x, y)
        One start cell per pirate.
    world : PirateWorld, optional
        Precomputed tables (``PirateWorld.of(problem, rule)``).
    rule : str, optional
        Pirate rule (:data:`PIRATE_RULES`); default ``world.rule``, else :data:`DEFAULT_PIRATE_RULE`.
        Only ``"en-route"`` changes a trial with given start cells (the true goal is a harbour).

    Returns
    -------
    PirateTrial

    Examples
    --------
    >>> g = GridMap.from_string(".....")
    >>> p = Problem(g, (0, 0), ((4, 0), (2, 0)), true_goal=0)
    >>> walk = Trajectory.from_cells([(0, 0), (1, 0), (2, 0), (3, 0), (4, 0)])
    >>> b = np.tile([1.0, 0.0], (5, 1))          # the observer names the true goal at once
    >>> simulate_pirates(p, walk, b, [(3, 0)]).capture_step   # the pirate waits at the goal
    4
    """
    if rule is None:
        rule = world.rule if world is not None else DEFAULT_PIRATE_RULE
    _check_rule(rule)
    world = world or PirateWorld.of(problem, "anywhere")  # only its move tables are needed here
    grid = problem.grid
    b = np.asarray(beliefs, dtype=np.float64)
    n = len(trajectory)
    if b.shape != (n + 1, problem.n_goals):
        raise DPPError(f"beliefs must have shape {(n + 1, problem.n_goals)} for a {n}-step trajectory, got {b.shape}")
    if trajectory.start != problem.start:
        raise InvalidTrajectoryError(f"the trajectory starts at {trajectory.start}, not at the start {problem.start}")
    agent = trajectory.flat(grid)
    pos = np.array([grid.index(tuple(int(v) for v in c)) for c in pirate_starts], dtype=np.int64)
    if pos.size == 0:
        raise DPPError("a pirate trial needs at least one pirate")
    if not np.all(grid.passable.ravel()[pos]):
        raise DPPError(f"pirate start cells {list(pirate_starts)} must be free cells of the map")
    goal_cell = grid.index(problem.real_goal)
    history = [pos.copy()]
    targets: list[int] = []

    def result(captured: bool, step: int | None, reached: bool) -> PirateTrial:
        h = np.stack(history)
        cells = np.stack([h % grid.width, h // grid.width], axis=-1)
        return PirateTrial(captured, step, reached, cells, targets)

    harbour = rule == "en-route"
    if np.any(pos == agent[0]):
        return result(True, 0, False)
    for t in range(1, n + 1):
        if harbour and agent[t] == goal_cell:
            break  # safe in the harbour, whoever stands there
        if np.any(pos == agent[t]):
            return result(True, t, False)
        if t == n:
            break
        target = int(np.argmax(b[t]))
        targets.append(target)
        pos = world.table[target, pos]
        history.append(pos.copy())
        if np.any(pos == agent[t]):
            return result(True, t, False)
    return result(False, None, bool(agent[-1] == goal_cell))


@dataclass
class PirateResult:
    """Capture statistics over random trials (``ci``: 95 % Wilson interval of ``probability``)."""

    probability: float
    captured: np.ndarray
    capture_steps: list[int | None]
    reached_goal: np.ndarray
    trials: int
    pirates: int
    starts: np.ndarray | None = None  # (trials, pirates, 2) pirate start cells (x, y)
    rule: str = DEFAULT_PIRATE_RULE

    @property
    def ci(self) -> tuple[float, float]:
        """95 % Wilson score interval of the capture probability."""
        return wilson_interval(int(self.captured.sum()), self.trials)

    def to_dict(self) -> dict:
        return {
            "capture_probability": self.probability,
            "capture_ci": list(self.ci),
            "pirate_rule": self.rule,
            "trials": self.trials,
            "pirates": self.pirates,
            "captured": int(self.captured.sum()),
            "reached_goal": int(self.reached_goal.sum()),
        }


def capture_probability(
    problem: Problem,
    agent,
    observer,
    trials: int = 100,
    pirates: int = 1,
    seed: int = 0,
    frozen: bool = True,
    step_cap_factor: float | None = None,
    world: PirateWorld | None = None,
    rule: str | None = None,
) -> PirateResult:
    """Capture probability of an agent against pirates guided by an observer, over ``trials`` trials.

    Each trial draws the pirate starts and the agent's trajectory (``agent.plan(problem, rng)``)
    from trial ``i``'s stream of ``SeedSequence(seed)``; the observer's beliefs come from
    ``observer.posterior`` (cached per distinct trajectory).  Neither side learns: no feedback, no update.

    Parameters
    ----------
    problem : Problem
    agent : object with ``plan(problem, rng)``
    observer : object with ``posterior(trajectory)``
    trials : int
        Number of random trials (paper: 100).
    pirates : int
        Number of pirates (default 1).
    seed : int
    frozen : bool
        Work on private copies (``dpp.game.protocol.freeze``) so that the caller's agent and observer are
        untouched even if ``plan`` keeps state.
    step_cap_factor : float, optional
        Cut the agent's walk after ``ceil(factor × optimal cost)`` moves.  Default: no cut, so that
        every walk the agent finishes reaches its goal (a walk cut short would "escape" the pirates by
        never arriving); ``reached_goal`` tells how many arrived.
    world : PirateWorld, optional
        Precomputed tables; its rule is used unless ``rule`` is given.
    rule : str, optional
        Pirate rule (:data:`PIRATE_RULES`), default :data:`DEFAULT_PIRATE_RULE`.

    Returns
    -------
    PirateResult
        With ``ci``, the 95 % Wilson interval of the capture probability.
    """
    if int(trials) != trials or trials < 1:
        raise DPPError(f"trials must be a positive integer, got {trials!r}")
    if int(pirates) != pirates or pirates < 1:
        raise DPPError(f"pirates must be a positive integer, got {pirates!r}")
    if rule is None:
        rule = world.rule if world is not None else DEFAULT_PIRATE_RULE
    _check_rule(rule)
    if world is None or world.rule != rule:
        world = PirateWorld.of(problem, rule)
    if frozen:
        agent, observer = freeze(agent), freeze(observer)
    cap = None if step_cap_factor is None else max(1, int(np.ceil(step_cap_factor * optimal_cost(problem) - 1e-9)))
    root = np.random.SeedSequence(int(seed))
    _seed_torch(int(root.generate_state(1, np.uint32)[0]))
    cache: dict[bytes, np.ndarray] = {}
    captured, steps, reached, all_starts = [], [], [], []
    for child in root.spawn(int(trials)):
        a_ss, p_ss = child.spawn(2)
        traj = agent.plan(problem, np.random.default_rng(a_ss))
        if cap is not None and len(traj) > cap:
            traj = traj.prefix(cap)
        key = traj.cells.tobytes()
        if key not in cache:
            cache[key] = np.asarray(observer.posterior(traj), dtype=np.float64)
        starts = world.draw_starts(int(pirates), np.random.default_rng(p_ss))
        cells = [problem.grid.cell(int(s)) for s in starts]
        all_starts.append(cells)
        trial = simulate_pirates(problem, traj, cache[key], cells, world, rule)
        captured.append(trial.captured)
        steps.append(trial.capture_step)
        reached.append(trial.reached_goal)
    cap_arr = np.array(captured, dtype=bool)
    return PirateResult(float(cap_arr.mean()), cap_arr, steps, np.array(reached, dtype=bool), int(trials), int(pirates),
                        np.array(all_starts, dtype=np.int64), rule)


@dataclass
class PirateStudy:
    """Capture probability after each number of interactions, and the protocol's records."""

    capture_probability: dict[int, float]
    results: dict[int, PirateResult]
    records: list

    @property
    def capture_ci(self) -> dict[int, tuple[float, float]]:
        """95 % Wilson interval of the capture probability at every checkpoint."""
        return {n: r.ci for n, r in self.results.items()}

    def to_dict(self) -> dict:
        return {
            "capture_probability": {str(k): v for k, v in self.capture_probability.items()},
            "capture_ci": {str(k): list(v) for k, v in self.capture_ci.items()},
            "results": {str(k): r.to_dict() for k, r in self.results.items()},
            "episodes": len(self.records),
        }


def run_pirate_study(
    problem: Problem,
    agent,
    observer,
    interactions=(50, 200, 400),
    trials: int = 100,
    pirates: int = 1,
    seed: int = 0,
    prefix_range: tuple[float, float] = (0.4, 0.6),
    out_path: str | os.PathLike | None = None,
    resume: bool = True,
    progress: bool = False,
    step_cap_factor: float = 8.0,
    header_extra: dict | None = None,
    rule: str = DEFAULT_PIRATE_RULE,
) -> PirateStudy:
    """Run the RDPP protocol and measure the capture probability of frozen copies at checkpoints.

    After episode ``n`` for every ``n`` in ``interactions`` (0: before any interaction) the agent and
    the observer are copied, frozen, and :func:`capture_probability` runs ``trials`` trials with the
    seed ``SeedSequence(seed, spawn_key=(1, n))``; the protocol itself continues with the originals
    and its random streams are those of :func:`dpp.game.protocol.run_rdpp` with the same seed.

    ``step_cap_factor`` is the protocol's step cap; the trials do not cut the agent's walks.
    ``rule`` is the pirate rule of the trials (:data:`PIRATE_RULES`).

    Returns
    -------
    PirateStudy
        ``capture_probability[n]`` for every ``n``.
    """
    try:
        points = sorted({int(n) for n in interactions})
    except (TypeError, ValueError):
        raise DPPError(f"interactions must be integers, e.g. 50,200,400; got {interactions!r}") from None
    if not points or points[0] < 0:
        raise DPPError(f"interactions must be non-negative integers, got {interactions!r}")
    world = PirateWorld.of(problem, rule)
    results: dict[int, PirateResult] = {}

    def evaluate(n: int, ag, ob) -> None:
        s = int(np.random.SeedSequence(int(seed), spawn_key=(1, n)).generate_state(1, np.uint32)[0])
        results[n] = capture_probability(problem, ag, ob, trials, pirates, s, True, None, world, rule)

    if 0 in points:
        evaluate(0, agent, observer)

    def on_episode(rec, ag, ob) -> None:
        if rec.episode + 1 in points:
            evaluate(rec.episode + 1, ag, ob)

    records = run_rdpp(
        problem, agent, observer, points[-1], seed, prefix_range, out_path,
        step_cap_factor=step_cap_factor, progress=progress, resume=resume, on_episode=on_episode,
        header_extra=header_extra,
    )
    return PirateStudy({n: results[n].probability for n in points}, results, records)
