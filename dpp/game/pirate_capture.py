"""The capture probability of frozen agents and observers, and the study of it over interactions.

Capture probability (paper, "Results of Pirate Deception Experiment"): agents and observers are frozen
after a number of interactions of the RDPP protocol (:func:`dpp.game.protocol.run_rdpp`) and ``trials``
random trials of the pirate setting (:mod:`dpp.game.pirate`) are run with the frozen copies (no feedback,
no update): :func:`capture_probability` for one pirate rule, :func:`capture_by_rule` for several on the
same trials, and :func:`run_pirate_study` for the checkpoints of one protocol run.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

import numpy as np

from dpp.errors import DPPError
from dpp.metrics import last_deceptive_point, steps_after_ldp
from dpp.problem import Problem

from .pirate import (DEFAULT_PIRATE_RULE, REFERENCE_PIRATES, TOLD_FRACTIONS, PirateResult, PirateWorld, _check_rule,
                     _pursue, pirate_rules_for, pirate_space)
from .protocol import _seed_torch, freeze, optimal_cost, run_rdpp

__all__ = ["capture_by_rule", "capture_probability", "PirateStudy", "run_pirate_study"]


def _check_counts(trials, pirates) -> None:
    if int(trials) != trials or trials < 1:
        raise DPPError(f"trials must be a positive integer, got {trials!r}")
    if int(pirates) != pirates or pirates < 1:
        raise DPPError(f"pirates must be a positive integer, got {pirates!r}")


def _told_targets(n: int, fake: int, true_goal: int, phi: float) -> np.ndarray:
    """Targets (T + 1,) of a pirate told at φ: ``fake`` for the agent's first ⌈φ·T⌉ moves, then G*."""
    k = int(math.ceil(float(phi) * n - 1e-9))
    row = np.full(n + 1, true_goal, dtype=np.int64)
    row[:k] = fake
    return row


def capture_by_rule(
    problem: Problem,
    agent,
    observer,
    rules=None,
    trials: int = 100,
    pirates: int = 1,
    seed: int = 0,
    frozen: bool = True,
    step_cap_factor: float | None = None,
    worlds: dict | None = None,
    told=(),
) -> dict[str, PirateResult]:
    """Capture probabilities under several pirate rules on the same trials (same walks and beliefs).

    Trial ``i`` draws the agent's walk (``agent.plan(problem, rng)``), the pirate start cells and the
    blind reference's goal from the three children of trial ``i``'s stream of ``SeedSequence(seed)``
    (the first two as before the references existed, so earlier results reproduce); every rule draws
    its own start cells from the same stream.  The observer's beliefs come from
    ``observer.posterior`` (cached per distinct walk).  Neither side learns: no feedback, no update.
    Every trial also runs the reference pirates (:data:`REFERENCE_PIRATES`) and the pirates told at
    each φ of ``told`` from the same start cells.

    Parameters
    ----------
    problem : Problem or GraphProblem
        A grid or a graph problem (:class:`~dpp.game.pirate.PirateSpace`; on a graph pirates stand on
        nodes and move one edge per move).
    agent : object with ``plan(problem, rng)``
    observer : object with ``posterior(trajectory)``
    rules : sequence of str, optional
        Pirate rules (:data:`~dpp.game.pirate.PIRATE_RULES`); default every rule that runs on the problem
        (:func:`~dpp.game.pirate.pirate_rules_for`: all on a grid).
    trials : int
        Number of random trials (paper: 100).
    pirates : int
        Pirates per trial (default 1; ``guards`` places its own).
    seed : int
    frozen : bool
        Work on private copies (``dpp.game.protocol.freeze``) so that the caller's agent and observer are
        untouched even if ``plan`` keeps state.
    step_cap_factor : float, optional
        Cut the agent's walk after ``ceil(factor × optimal cost)`` moves.  Default: no cut, so that
        every walk the agent finishes reaches its goal (a walk cut short would "escape" the pirates by
        never arriving); ``reached_goal`` tells how many arrived.
    worlds : dict, optional
        ``{rule: PirateWorld}`` precomputed.
    told : sequence of float
        φ in [0, 1] of the pirates told at φ (see the module docstring).

    Returns
    -------
    dict
        ``{rule: PirateResult}``.
    """
    _check_counts(trials, pirates)
    rules = [_check_rule(r) for r in (pirate_rules_for(problem) if rules is None else rules)]
    told = tuple(float(phi) for phi in told)
    if any(not 0.0 <= phi <= 1.0 for phi in told):
        raise DPPError(f"told fractions must lie in [0, 1], got {told}")
    worlds = dict(worlds or {})
    for r in rules:
        if r not in worlds or worlds[r].rule != r:
            worlds[r] = PirateWorld.of(problem, r)
    if frozen:
        agent, observer = freeze(agent), freeze(observer)
    cap = None if step_cap_factor is None else max(1, int(np.ceil(step_cap_factor * optimal_cost(problem) - 1e-9)))
    root = np.random.SeedSequence(int(seed))
    _seed_torch(int(root.generate_state(1, np.uint32)[0]))
    space = worlds[rules[0]].space if rules else pirate_space(problem)
    g_true, n_goals = problem.true_goal, problem.n_goals
    goal_cell = space.index(problem.real_goal)
    cache: dict[bytes, np.ndarray] = {}
    rows = {r: {"captured": [], "steps": [], "reached": [], "starts": [], "ref": [], "told": []} for r in rules}
    moves, ldp, after = [], [], []
    for child in root.spawn(int(trials)):
        a_ss, p_ss, r_ss = child.spawn(3)
        traj = agent.plan(problem, np.random.default_rng(a_ss))
        if cap is not None and len(traj) > cap:
            traj = traj.prefix(cap)
        walk = space.walk(traj)
        key = walk.tobytes()
        if key not in cache:
            cache[key] = np.asarray(observer.posterior(traj), dtype=np.float64)
        beliefs = cache[key]
        if beliefs.shape != (len(traj) + 1, n_goals):
            raise DPPError(f"the observer's posterior has shape {beliefs.shape}, not {(len(traj) + 1, n_goals)}")
        n = walk.size - 1
        moves.append(n)
        ldp.append(last_deceptive_point(beliefs, g_true))
        after.append(steps_after_ldp(beliefs, g_true))
        blind_goal = int(np.random.default_rng(r_ss).integers(n_goals))
        variants = [np.argmax(beliefs, axis=1), np.full(n + 1, g_true), np.full(n + 1, blind_goal)]
        variants += [_told_targets(n, blind_goal, g_true, phi) for phi in told]
        targets = np.stack(variants).astype(np.int64)
        for r in rules:
            world, spec = worlds[r], worlds[r].spec
            starts = world.draw_starts(world.n_pirates(pirates), np.random.default_rng(p_ss))
            step = _pursue(space, world.table, walk, targets, np.tile(starts, (targets.shape[0], 1)),
                           spec.radius, goal_cell if spec.harbour else None)
            row = rows[r]
            row["captured"].append(step[0] >= 0)
            row["steps"].append(int(step[0]) if step[0] >= 0 else None)
            row["reached"].append(step[0] < 0 and walk[-1] == goal_cell)
            row["starts"].append(space.positions(starts))
            row["ref"].append(step[1:3] >= 0)
            row["told"].append(step[3:] >= 0)
    out = {}
    for r in rules:
        row = rows[r]
        cap_arr = np.array(row["captured"], dtype=bool)
        ref = np.array(row["ref"], dtype=bool).reshape(-1, 2)
        tld = np.array(row["told"], dtype=bool).reshape(int(trials), len(told))
        out[r] = PirateResult(
            float(cap_arr.mean()), cap_arr, row["steps"], np.array(row["reached"], dtype=bool), int(trials),
            int(worlds[r].n_pirates(pirates)), np.array(row["starts"], dtype=np.int64), r,
            {name: ref[:, i] for i, name in enumerate(REFERENCE_PIRATES)},
            {phi: tld[:, i] for i, phi in enumerate(told)},
            np.array(moves, dtype=np.int64), np.array(ldp, dtype=np.int64), np.array(after, dtype=np.int64))
    return out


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
    told=(),
) -> PirateResult:
    """Capture probability of an agent against pirates guided by an observer, over ``trials`` trials.

    :func:`capture_by_rule` for one rule: see there for the random streams, the reference pirates
    (``reference_capture`` of the result) and the parameters.

    Parameters
    ----------
    world : PirateWorld, optional
        Precomputed tables; its rule is used unless ``rule`` is given.
    rule : str, optional
        Pirate rule (:data:`PIRATE_RULES`), default :data:`DEFAULT_PIRATE_RULE`.

    Returns
    -------
    PirateResult
        With ``ci``, the 95 % Wilson interval of the capture probability.
    """
    _check_counts(trials, pirates)
    if rule is None:
        rule = world.rule if world is not None else DEFAULT_PIRATE_RULE
    rule = _check_rule(rule)
    worlds = {rule: world} if world is not None and world.rule == rule else None
    return capture_by_rule(problem, agent, observer, (rule,), trials, pirates, seed, frozen, step_cap_factor,
                           worlds, told)[rule]


@dataclass
class PirateStudy:
    """Capture probability after each number of interactions, and the protocol's records.

    ``by_rule`` holds, when the study calibrated the rules, ``{rule: {interactions: PirateResult}}``
    for every rule of :data:`PIRATE_RULES` (``results`` is ``by_rule[rule]`` then).
    """

    capture_probability: dict[int, float]
    results: dict[int, PirateResult]
    records: list
    rule: str = DEFAULT_PIRATE_RULE
    by_rule: dict = field(default_factory=dict)

    @property
    def capture_ci(self) -> dict[int, tuple[float, float]]:
        """95 % Wilson interval of the capture probability at every checkpoint."""
        return {n: r.ci for n, r in self.results.items()}

    @property
    def reference_capture(self) -> dict[str, dict[int, float]]:
        """``{reference pirate: {interactions: capture probability}}``."""
        return {name: {n: r.reference_capture[name] for n, r in self.results.items()} for name in REFERENCE_PIRATES}

    def to_dict(self) -> dict:
        d = {
            "capture_probability": {str(k): v for k, v in self.capture_probability.items()},
            "capture_ci": {str(k): list(v) for k, v in self.capture_ci.items()},
            "reference_capture": {name: {str(n): p for n, p in by.items()} for name, by in self.reference_capture.items()},
            "pirate_rule": self.rule,
            "results": {str(k): r.to_dict(per_trial=True) for k, r in self.results.items()},
            "episodes": len(self.records),
        }
        if self.by_rule:  # per trial only the captures: the walks are those of ``results``
            d["by_rule"] = {rule: {str(k): r.to_dict(per_trial="captures") for k, r in by.items()}
                            for rule, by in self.by_rule.items()}
        return d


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
    calibrate: bool = False,
) -> PirateStudy:
    """Run the RDPP protocol and measure the capture probability of frozen copies at checkpoints.

    After episode ``n`` for every ``n`` in ``interactions`` (0: before any interaction) the agent and
    the observer are copied, frozen, and :func:`capture_by_rule` runs ``trials`` trials with the
    seed ``SeedSequence(seed, spawn_key=(1, n))``; the protocol itself continues with the originals
    and its random streams are those of :func:`dpp.game.protocol.run_rdpp` with the same seed.

    ``step_cap_factor`` is the protocol's step cap; the trials do not cut the agent's walks.
    ``rule`` is the pirate rule of the trials (:data:`~dpp.game.pirate.PIRATE_RULES`).  With ``calibrate``
    every rule that runs on the problem (:func:`~dpp.game.pirate.pirate_rules_for`: on a graph those
    without a capture radius) runs on the same trials, each with the pirates told at every φ of
    :data:`TOLD_FRACTIONS` (``by_rule``; the calibration of ``results/pirates/CRITERION.md``).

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
    _check_counts(trials, pirates)
    rule = _check_rule(rule)
    rules = list(pirate_rules_for(problem)) if calibrate else [rule]
    worlds = {r: PirateWorld.of(problem, r) for r in rules}
    by_rule: dict[str, dict[int, PirateResult]] = {r: {} for r in rules}
    told = TOLD_FRACTIONS if calibrate else ()

    def evaluate(n: int, ag, ob) -> None:
        s = int(np.random.SeedSequence(int(seed), spawn_key=(1, n)).generate_state(1, np.uint32)[0])
        for r, res in capture_by_rule(problem, ag, ob, rules, trials, pirates, s, True, None, worlds, told).items():
            by_rule[r][n] = res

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
    results = by_rule[rule]
    return PirateStudy({n: results[n].probability for n in points}, results, records, rule,
                       by_rule if calibrate else {})
