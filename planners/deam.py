"""DEAM: the deceptive exploration ambiguity model of Lewis and Miller (model-free AM), tabular form.

One sub-agent per candidate goal; one step at cell ``s`` reached by the move ``(s_prev, a_prev)``
(A. Lewis and T. Miller, "Deceptive reinforcement learning in model-free domains", ICAPS 2023; the
rule follows their published code):

1. **Proposals.**  Every goal's sub-agent proposes its greedy action: the argmax over the legal
   moves of its ``Q_g(s, ·)`` (ties: uniformly at random when a generator is given, else the lowest
   action index; while training, a learned sub-agent explores ε-greedily).
2. **Pruning.**  Keep a proposal ``a`` when ``Q_rg(s, a) − Q_rg(s_prev, a_prev) > c`` (``c`` the
   pruning constant).  The reference ``Q_rg(s_prev, a_prev)`` starts at −∞, so the first step is
   never pruned.  If none survives, use the real goal's proposal.
3. **Scores.**  Every surviving proposal is scored by the entropy (natural log, nats, as the
   original's ``scipy.stats.entropy``) of DEAM's observer *after* the move: with ``Δ_g`` the
   accumulated divergence ``Σ Q_g(s_t, a_t) − V_g(s_t)`` (≤ 0), ``d̃_g = −(|Δ_g| − min_j |Δ_j|)``
   and ``P = softmax(d̃ / T_obs)`` (``T_obs = 1``).  Duplicate proposals are kept, one entry per
   sub-agent, as in the original: an action proposed by two sub-agents weighs twice in the softmax
   and in a random tie-break.
4. **Selection.**  ``mode="argmax"``: the highest entropy (ties within 1e-9: uniformly at random
   over the tied entries with a generator, else the real goal's proposal when it is among them,
   then the lowest goal index); ``mode="softmax"``: sample an entry ``∝ exp(H / τ)``.
5. **Schedules**, per episode (:meth:`DEAMPlanner.end_episode`): ``τ ← τ·τ_decay``, ``c ← c·c_decay``.
   The original starts ``c`` at −20 (its default; its experiments also use −100 and 0) with decay
   0.975, τ at 1 with decay 0.99, and uses ``c = 0`` at test time.

Domains: the walk and the learning are one set of kernels over ``nbr`` (N, D) and per-position action
costs (N, D) (:mod:`planners.kernels`' encoding, gathered in a :class:`DEAMWorld`): grid cells with their
8 moves (:attr:`planners.fields.CostFields.edge_costs`, a broadcast view) and graph nodes with their
out-edges padded to the largest out-degree (:attr:`dpp.graphs.RoadGraph.padded`), so
:func:`deam_path` and :meth:`DEAMPlanner.train` run unchanged on a :class:`dpp.graphs.GraphProblem`.
On a graph an action is an out-edge slot (the ``k``-th out-edge by head index), costs are edge weights.

The walk stops at the true goal.  DEAM may revisit cells, so it is capped at
``4 × (steps of an optimal path) + 50`` steps; at the cap it is finished with an optimal path to the
true goal and ``info["truncated"]`` is True.

Q sources
---------
* ``q_source="exact"`` (default): ``Q_g(s, a) = −c(s, a) − d_g(s')``, ``V_g(s) = −d_g(s)`` from the
  Dijkstra fields of :mod:`planners.fields`; the divergence uses the same snapped Q-differences as
  :func:`observers.cost_based.divergence`, so the scores are exactly DEAM's observer entropies.
* ``q_source="learned"``: one tabular Q-learning sub-agent per goal, an ``(N, D)`` table each (``D = 8`` moves per
  cell on a grid, the largest out-degree on a graph),
  reward ``−c(s, a)`` per move plus ``goal_reward`` (100) on entering its goal, where its episode
  ends (γ = 1 by default: every episode is capped).  All sub-agents learn **off-policy from the same
  transitions**, those of DEAM's own training trajectories (:meth:`DEAMPlanner.train`), each with its
  own reward.  After an episode its transitions are replayed backwards (``sweeps`` times), so one
  episode propagates the goal reward along its whole length, and then ``replay_sweeps`` sweeps over
  every distinct transition seen so far (an experience replay buffer, newest first) connect the
  episodes.  Exploration: the sub-agents propose ε-greedily while training, ε decaying per episode
  from 1 (random proposals).  Only the walk's own moves are learned from, never the optimal
  remainder of a capped episode (which uses the exact field).

  Initialisation: illegal moves hold ``−inf``; the legal entries start at 0 (``q_init="zero"``, the
  default: below the true values ``goal_reward − cost-to-go`` within 100 cost units of the goal, so
  a known route beats an untried move, and an untried move beats a known dead end) or at
  ``goal_reward`` (``"optimistic"``: an upper bound on every Q, which makes each sub-agent try every
  move once; but a training episode ends at the true goal, so the moves *out of* the true goal are
  never observed and it stays a phantom goal worth ``goal_reward`` to every fake sub-agent: not
  recommended).  With γ = 1 the optimal table is ``goal_reward + Q_exact``, so the learned
  Q-differences converge to the exact ones where the moves have been explored.  The divergence uses
  ``V_g(s) = max_a Q_g(s, a)`` (``goal_reward`` at ``g``'s own goal).

  The real goal's sub-agent learns its field along the path; fake goals far from the routes the walk
  explores are rarely entered, so their sub-agents stay poor (tabular Q-learning has no generalisation
  across cells).  How close the learned paths come to exact DEAM's was measured once:
  ``results/measured/README.md``.

Layering: planners cannot import observers, so the observer's normalised softmax is re-implemented
here (``_deam_entropy``); the tests check it against :class:`observers.cost_based.DEAMObserver`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
from numba import njit

from dpp.domain import domain_of
from dpp.errors import InvalidProblemError, PlanningError, TrainingError
from dpp.problem import Problem
from dpp.trajectory import Trajectory

from . import kernels as K
from .deam_learned import q_learning_replay, remember, replay_buffer
from .fields import problem_fields

__all__ = ["DEAMPlanner", "deam_path", "deam_entropy", "DEAMWorld", "deam_world", "grid_deam_world", "graph_deam_world",
           "MODES", "Q_SOURCES"]

MODES = ("argmax", "softmax")
Q_SOURCES = ("exact", "learned")
Q_INITS = ("zero", "optimistic")
#: Tolerance for equal entropies.
EPS = 1e-9

# Walk status codes.
_REACHED = 0
_CAPPED = 1
_STUCK = 2


# --------------------------------------------------------------------------------------------------
# Numba kernels (no bounds checks: the Python wrappers validate every input)
# --------------------------------------------------------------------------------------------------


@njit(cache=True)
def _deam_entropy(delta, temperature):
    """Entropy (nats) of softmax(−(|Δ| − min |Δ|) / T) over the goals: DEAMObserver's belief."""
    g_count = delta.shape[0]
    m = np.inf
    for g in range(g_count):
        v = abs(delta[g])
        if v < m:
            m = v
    z = np.empty(g_count)
    zmax = -np.inf
    for g in range(g_count):
        z[g] = -(abs(delta[g]) - m) / temperature
        if z[g] > zmax:
            zmax = z[g]
    if not np.isfinite(zmax):  # every goal unreachable: the observer's uniform row
        return math.log(g_count)
    total = 0.0
    for g in range(g_count):
        z[g] = np.exp(z[g] - zmax)
        total += z[g]
    h = 0.0
    for g in range(g_count):
        p = z[g] / total
        if p > 0.0:
            h -= p * math.log(p)
    return h


@njit(cache=True)
def _q(dist, qtab, learned, g, s, a, nbr, costs):
    """Q_g(s, a): exact ``−c(s, a) − d_g(s')`` or the learned table entry; −inf for an illegal move."""
    j = nbr[s, a]
    if j < 0:
        return -np.inf
    if learned:
        return qtab[g, s, a]
    return -(costs[s, a] + dist[g, j])


@njit(cache=True)
def _q_difference(dist, qtab, learned, goal_reward, goal_cells, g, s, a, nbr, costs):
    """Snapped V_g(s) − Q_g(s, a) ≥ 0 (+inf where g cannot be reached / the move is unknown)."""
    j = nbr[s, a]
    if learned:
        if s == goal_cells[g]:
            v = goal_reward
        else:
            v = -np.inf
            for b in range(nbr.shape[1]):
                if nbr[s, b] >= 0 and qtab[g, s, b] > v:
                    v = qtab[g, s, b]
        q = qtab[g, s, a]
        if not (np.isfinite(v) and np.isfinite(q)):
            return np.inf
        return K.snap(v - q)
    ds = dist[g, s]
    dsp = dist[g, j]
    if np.isinf(ds) or np.isinf(dsp):
        return np.inf
    return K.snap(costs[s, a] + dsp - ds)


@njit(cache=True, inline="always")
def _proposal_value(dist, qtab, learned, g, s, a, nbr, costs):
    """How much sub-agent g likes action a at s: its Q value (learned) or minus the snapped
    Q-difference (exact, so that equal-cost optimal moves tie exactly); −inf if illegal."""
    j = nbr[s, a]
    if j < 0:
        return -np.inf
    if learned:
        return qtab[g, s, a]
    if np.isinf(dist[g, j]) or np.isinf(dist[g, s]):
        return -np.inf
    return -K.snap(costs[s, a] + dist[g, j] - dist[g, s])


@njit(cache=True)
def _propose(dist, qtab, learned, g, s, nbr, costs, epsilon, u_eps, u_pick, random_ties):
    """Sub-agent g's action at s: greedy (ties random or lowest index), ε-random; −1 if it has none."""
    if learned and epsilon > 0.0 and u_eps < epsilon:
        n_legal = 0
        for a in range(nbr.shape[1]):
            if nbr[s, a] >= 0:
                n_legal += 1
        if n_legal == 0:
            return -1
        k = min(int(u_pick * n_legal), n_legal - 1)
        for a in range(nbr.shape[1]):
            if nbr[s, a] >= 0:
                if k == 0:
                    return a
                k -= 1
    best = -np.inf
    n_best = 0
    for a in range(nbr.shape[1]):
        v = _proposal_value(dist, qtab, learned, g, s, a, nbr, costs)
        if v > best:
            best = v
            n_best = 1
        elif v == best:
            n_best += 1
    if n_best == 0 or not best > -np.inf:
        return -1
    k = 0
    if random_ties and n_best > 1:
        k = min(int(u_pick * n_best), n_best - 1)
    for a in range(nbr.shape[1]):
        if _proposal_value(dist, qtab, learned, g, s, a, nbr, costs) == best:
            if k == 0:
                return a
            k -= 1
    return -1


@njit(cache=True)
def _deam_walk(
    dist,
    qtab,
    learned,
    goal_reward,
    nbr,
    costs,
    goal_cells,
    real,
    start,
    max_steps,
    softmax,
    tau,
    prune,
    obs_temp,
    epsilon,
    random_ties,
    uniforms,
):
    """One DEAM episode from ``start``.  See the module docstring for the rule.

    ``uniforms`` is (max_steps, 2G + 1): per step, per goal the ε draw and the pick draw of its
    proposal, then one draw for the selection.

    Returns ``(cells, actions, entropies, n_candidates, status)``; status 0 reached the real goal,
    1 hit ``max_steps``, 2 no sub-agent had a legal move.
    """
    g_count = goal_cells.shape[0]
    cells = np.empty(max_steps + 1, dtype=np.int64)
    actions = np.empty(max_steps, dtype=np.int64)
    entropies = np.empty(max_steps)
    n_cand = np.empty(max_steps, dtype=np.int64)
    delta = np.zeros(g_count)
    trial = np.empty(g_count)
    step_div = np.empty((nbr.shape[1], g_count))
    prop = np.empty(g_count, dtype=np.int64)
    cand = np.empty(g_count, dtype=np.int64)
    cand_h = np.empty(g_count)
    keep = np.empty(g_count, dtype=np.bool_)
    cells[0] = start
    s = start
    s_prev = -1
    a_prev = -1
    q_prev = 0.0  # Q_rg(s_prev, a_prev)
    t = 0
    target = goal_cells[real]
    while s != target:
        if t >= max_steps:
            return cells[: t + 1], actions[:t], entropies[:t], n_cand[:t], _CAPPED
        # 1. proposals
        for g in range(g_count):
            prop[g] = _propose(
                dist, qtab, learned, g, s, nbr, costs, epsilon, uniforms[t, g], uniforms[t, g_count + g], random_ties
            )
        # 2. pruning on the real goal's Q
        n_keep = 0
        for g in range(g_count):
            a = prop[g]
            keep[g] = False
            if a < 0:
                continue
            if learned:
                q_new = qtab[real, s, a]
                if not np.isfinite(q_new):
                    continue
                ok = a_prev < 0 or (q_new - q_prev > prune)
            else:
                dsp = dist[real, nbr[s, a]]
                if np.isinf(dsp):
                    continue  # never leave the region from which the real goal is reachable
                # Q_rg(s, a) − Q_rg(s_prev, a_prev) = c(s_prev, a_prev) − (c(s, a) + d(s') − d(s)), snapped
                ok = a_prev < 0 or (costs[s_prev, a_prev] - K.snap(costs[s, a] + dsp - dist[real, s]) > prune)
            if ok:
                keep[g] = True
                n_keep += 1
        if n_keep == 0:
            if prop[real] < 0:
                return cells[: t + 1], actions[:t], entropies[:t], n_cand[:t], _STUCK
            keep[real] = True
        # candidates, one per surviving sub-agent (duplicates kept, as in the original): the real
        # goal's proposal first, then ascending goal index
        k = 0
        for i in range(g_count):
            g = real if i == 0 else (i - 1 if i - 1 < real else i)
            if keep[g]:
                cand[k] = prop[g]
                k += 1
        # 3. entropy of DEAM's observer after each candidate move
        h_max = -np.inf
        for j in range(k):
            a = cand[j]
            for g in range(g_count):
                step_div[a, g] = -_q_difference(dist, qtab, learned, goal_reward, goal_cells, g, s, a, nbr, costs)
                trial[g] = delta[g] + step_div[a, g]
            cand_h[j] = _deam_entropy(trial, obs_temp)
            if cand_h[j] > h_max:
                h_max = cand_h[j]
        # 4. selection
        u = uniforms[t, 2 * g_count]
        pick = 0
        if softmax:
            total = 0.0
            for j in range(k):
                total += np.exp((cand_h[j] - h_max) / tau)
            x = u * total
            acc = 0.0
            pick = k - 1
            for j in range(k):
                acc += np.exp((cand_h[j] - h_max) / tau)
                if x < acc:
                    pick = j
                    break
        else:
            n_ties = 0
            for j in range(k):
                if cand_h[j] >= h_max - EPS:
                    n_ties += 1
            r = 0
            if random_ties and n_ties > 1:
                r = min(int(u * n_ties), n_ties - 1)
            for j in range(k):
                if cand_h[j] >= h_max - EPS:
                    if r == 0:
                        pick = j
                        break
                    r -= 1
        a = cand[pick]
        sp = nbr[s, a]
        for g in range(g_count):
            delta[g] += step_div[a, g]
        q_prev = _q(dist, qtab, learned, real, s, a, nbr, costs)
        s_prev = s
        a_prev = a
        actions[t] = a
        entropies[t] = cand_h[pick]
        n_cand[t] = k
        t += 1
        cells[t] = sp
        s = sp
    return cells[: t + 1], actions[:t], entropies[:t], n_cand[:t], _REACHED


# --------------------------------------------------------------------------------------------------
# Python API
# --------------------------------------------------------------------------------------------------


def deam_entropy(delta, temperature: float = 1.0) -> float:
    """Entropy (nats) of DEAM's observer for accumulated divergences ``delta`` (G,), each ≤ 0.

    ``P = softmax(−(|Δ| − min_j |Δ_j|) / temperature)``, ``H = −Σ P ln P``: the planner's per-move
    score (natural log, as the original; :meth:`observers.cost_based.DEAMObserver.entropy` reports
    the same belief's entropy in bits).

    Examples
    --------
    >>> round(deam_entropy([0.0, 0.0]), 6)  # ln 2
    0.693147
    """
    d = np.ascontiguousarray(delta, dtype=np.float64)
    if d.ndim != 1 or d.size < 1:
        raise InvalidProblemError(f"delta must be a 1-D array of per-goal divergences, got shape {d.shape}")
    if not temperature > 0:
        raise InvalidProblemError(f"temperature must be positive, got {temperature!r}")
    return float(_deam_entropy(d, float(temperature)))


@dataclass(frozen=True, eq=False)
class DEAMWorld:
    """What a DEAM episode needs from a problem, in the kernels' encoding (:mod:`planners.kernels`): the same
    walk runs on grid cells (``D = 8`` moves) and on graph nodes (``D`` out-edge slots).

    Attributes
    ----------
    dist : ndarray of float64, shape (G, N)
        Cost-to-go of every cell / node to every goal (``inf`` where unreachable).
    nbr : ndarray of int64, shape (N, D)
        The position each action reaches, -1 where illegal.
    edge_costs : ndarray of float64, shape (N, D)
        The cost of each action at each position (cost units; a broadcast view on the grid).
    goal_cells : ndarray of int64, shape (G,)
        The goals' flat indices.
    start : int
        The start's flat index.
    optimal_steps : int
        Steps of the optimal walk from the start to the true goal (the default step cap is
        ``4 × optimal_steps + 50``).
    key : tuple
        ``(map object, ...)``: the learned tables fit a problem whose key has the same map object (identity)
        and equal other entries.
    where : callable
        ``where(i)``: position ``i`` as a message shows it (a cell ``(x, y)``, a node's own id).
    make : callable
        ``make(flat, info)``: the domain's trajectory through the flat indices ``flat``.
    cost_unit : float
        The cost of a typical step (:meth:`dpp.domain.Domain.step_scale`; 1 on the grid): DEAM's observer
        temperature is per typical step, as the cost-based observers' rationality.
    """

    dist: np.ndarray
    nbr: np.ndarray
    edge_costs: np.ndarray
    goal_cells: np.ndarray
    start: int
    optimal_steps: int
    key: tuple
    where: Callable[[int], Any]
    make: Callable[[np.ndarray, dict], Any]
    cost_unit: float = 1.0


def grid_deam_world(problem: Problem) -> DEAMWorld:
    """The :class:`DEAMWorld` of a grid problem (its Dijkstra fields, 8 moves per cell)."""
    f = problem_fields(problem)
    grid = problem.grid
    steps = len(f.optimal_path(problem.start, problem.true_goal))
    return DEAMWorld(f.dist, f.nbr, f.edge_costs, f.goal_cells, grid.index(problem.start), steps,
                     (grid, problem.goals, problem.diagonal_cost), grid.cell,
                     lambda flat, info: Trajectory.from_flat(grid, flat, info))


def graph_deam_world(problem) -> DEAMWorld:
    """The :class:`DEAMWorld` of a graph problem (:class:`dpp.graphs.GraphProblem`): its CSR Dijkstra fields
    (:func:`planners.graph.graph_fields`) and its out-edges padded to the largest out-degree ``D``
    (:attr:`dpp.graphs.RoadGraph.padded`), so a sub-agent's table is (N, D)."""
    from .graph import graph_fields, graph_optimal_walk

    f = graph_fields(problem)
    steps = len(graph_optimal_walk(problem, problem.true_goal, problem.start)) - 1
    return DEAMWorld(f.dist, f.nbr, f.edge_costs, f.goal_cells, int(problem.start), steps,
                     (problem.graph, problem.goals), problem.graph.plain_id, problem.walk,
                     domain_of(problem).step_scale(problem))


#: The domains whose positions are discrete (a cell, a node), so that DEAM's tabular sub-agents have rows.
_WORLDS: dict[str, Callable[[Any], DEAMWorld]] = {"grid": grid_deam_world, "graph": graph_deam_world}


def deam_world(problem) -> DEAMWorld:
    """The :class:`DEAMWorld` of a grid or graph problem.

    Raises
    ------
    InvalidProblemError
        A problem of another domain (the plane has no cells for DEAM's tables).
    """
    d = domain_of(problem)
    make = _WORLDS.get(d.name)
    if make is None:
        raise InvalidProblemError(f"the tabular DEAM walk needs discrete positions (grid cells or graph nodes); the "
                                  f"{d.name} domain has none: plan with DEAMPlanner(q_source='exact').plan(problem)")
    return make(problem)


class DEAMPlanner:
    """DEAM as a planner object: ``plan(problem, rng) -> Trajectory`` (one episode, start to true goal).

    Parameters
    ----------
    mode : {"argmax", "softmax"}
        Selection among the proposals: the highest observer entropy (test time) or a sample
        ``∝ exp(H / τ)`` (training; needs ``rng``).
    tau : float
        Softmax temperature τ (in nats, the unit of the entropy scores), > 0.
    tau_decay : float
        τ ← τ·τ_decay after each episode (:meth:`end_episode`), in (0, 1].
    prune : float
        Pruning constant c (cost units).  The default 0 is the original's test-time value (where
        its training schedule ``c·0.975^k`` ends).  The original trains from ``-20`` (its default;
        ``-100`` and ``0`` in its experiments).  ``-inf`` keeps every proposal (no pruning; the
        original's ``-inf`` is the start value of the reference ``Q_rg(s_prev, a_prev)``, which only
        makes the first step unprunable), and then the argmax walk rarely reaches the goal before
        the cap (see Notes).
    prune_decay : float
        c ← c·c_decay after each episode, in (0, 1].
    q_source : {"exact", "learned"}
        Exact Q from the Dijkstra fields, or tabular Q-learning sub-agents (call :meth:`train` first).
    observer_temperature : float
        Temperature of DEAM's observer in the entropy scores, per typical step (1 in the reference; on a
        graph per median edge weight, as :class:`observers.AMObserver`'s rationality).
    max_steps : int, optional
        Step cap; default ``4 × (optimal steps) + 50``.
    goal_reward : float
        Learned sub-agents: reward for entering their goal (100).
    gamma : float
        Learned sub-agents: discount in (0, 1]; 1 (episodes are capped).
    alpha : float
        Learned sub-agents: learning rate in (0, 1]; 1 is exact for these deterministic moves.
    epsilon : float
        Learned sub-agents: ε of their ε-greedy proposals while training, in [0, 1]; 1 (random
        proposals) at the start.
    epsilon_decay : float
        ε ← ε·ε_decay after each episode, in (0, 1] (0.998: ε ≈ 0.14 after 1000 episodes).
    sweeps : int
        Learned sub-agents: backward replays of each training episode (≥ 1).
    replay_sweeps : int
        Learned sub-agents: after each episode, Q-learning sweeps (newest first) over every distinct
        transition seen so far (an experience replay buffer; 0 turns it off).
    q_init : {"zero", "optimistic"}
        Learned sub-agents: initial value of the legal table entries, 0 or ``goal_reward``.

    Attributes
    ----------
    tau, prune : float
        The current schedule values (they decay with :meth:`end_episode`).
    q_tables : ndarray of float64, shape (G, N, D) or None
        The learned tables (``q_source="learned"`` after :meth:`train`); ``-inf`` on illegal moves.

    Examples
    --------
    >>> from dpp.builtin_problems import builtin_problem
    >>> p = builtin_problem("standard-49")
    >>> path = DEAMPlanner(prune=0.0).plan(p)
    >>> path.start == p.start and path.end == p.real_goal and not path.info["truncated"]
    True

    The model-free variant, trained with the reference schedules (c from −20):

    >>> import numpy as np
    >>> learned = DEAMPlanner(q_source="learned", prune=-20.0)
    >>> log = learned.train(p, 300, np.random.default_rng(0))
    >>> learned.plan(p, np.random.default_rng(1)).end == p.real_goal
    True

    Notes
    -----
    Without pruning (``prune=-inf``) the argmax walk keeps every proposal and balances the goals
    forever: on the 40 ``drl.GR`` problems it never reaches the true goal within the cap (all 40
    truncated, mean cost ratio 6.1).  With ``prune=0`` (test time) and no truncation, the mean cost
    ratio is 1.14 (min 1.01, max 1.47) with deterministic ties (``rng=None``) and 1.165 with random
    ties (``rng`` given; sd 0.006 over 20 seeds, 1.171 with ``default_rng(0)``, what
    ``python -m dpp plan --method deam`` uses).
    """

    name = "deam"

    def __init__(
        self,
        mode: str = "argmax",
        tau: float = 1.0,
        tau_decay: float = 0.99,
        prune: float = 0.0,
        prune_decay: float = 0.975,
        q_source: str = "exact",
        observer_temperature: float = 1.0,
        max_steps: int | None = None,
        goal_reward: float = 100.0,
        gamma: float = 1.0,
        alpha: float = 1.0,
        epsilon: float = 1.0,
        epsilon_decay: float = 0.998,
        sweeps: int = 1,
        replay_sweeps: int = 3,
        q_init: str = "zero",
    ) -> None:
        if mode not in MODES:
            raise InvalidProblemError(f"DEAM mode must be one of {MODES}, got {mode!r}")
        if q_source not in Q_SOURCES:
            raise InvalidProblemError(f"q_source must be one of {Q_SOURCES}, got {q_source!r}")
        if q_init not in Q_INITS:
            raise InvalidProblemError(f"q_init must be one of {Q_INITS}, got {q_init!r}")
        if not (np.isfinite(tau) and tau > 0):
            raise InvalidProblemError(f"tau must be a positive number, got {tau!r}")
        for what, v in (
            ("tau_decay", tau_decay), ("prune_decay", prune_decay), ("epsilon_decay", epsilon_decay),
            ("alpha", alpha), ("gamma", gamma),
        ):
            if not 0 < v <= 1:
                raise InvalidProblemError(f"{what} must be in (0, 1], got {v!r}")
        if np.isnan(prune) or prune == np.inf:
            raise InvalidProblemError(f"prune must be a number or -inf, got {prune!r}")
        if not observer_temperature > 0:
            raise InvalidProblemError(f"observer_temperature must be positive, got {observer_temperature!r}")
        if max_steps is not None and int(max_steps) < 1:
            raise InvalidProblemError(f"max_steps must be >= 1, got {max_steps!r}")
        if not 0 <= epsilon <= 1:
            raise InvalidProblemError(f"epsilon must be in [0, 1], got {epsilon!r}")
        if int(sweeps) < 1:
            raise InvalidProblemError(f"sweeps must be >= 1, got {sweeps!r}")
        if int(replay_sweeps) < 0:
            raise InvalidProblemError(f"replay_sweeps must be >= 0, got {replay_sweeps!r}")
        if not (np.isfinite(goal_reward) and goal_reward > 0):
            raise InvalidProblemError(f"goal_reward must be a positive number, got {goal_reward!r}")
        self.mode = mode
        self.tau0 = self.tau = float(tau)
        self.tau_decay = float(tau_decay)
        self.prune0 = self.prune = float(prune)
        self.prune_decay = float(prune_decay)
        self.q_source = q_source
        self.observer_temperature = float(observer_temperature)
        self.max_steps = None if max_steps is None else int(max_steps)
        self.goal_reward = float(goal_reward)
        self.gamma = float(gamma)
        self.alpha = float(alpha)
        self.epsilon0 = self.epsilon = float(epsilon)
        self.epsilon_decay = float(epsilon_decay)
        self.sweeps = int(sweeps)
        self.replay_sweeps = int(replay_sweeps)
        self.q_init = q_init
        self.q_tables: np.ndarray | None = None
        self._q_key = None
        self.episodes = 0

    # schedules -------------------------------------------------------------------------------

    def end_episode(self) -> None:
        """Apply the schedules once: ``τ ← τ·τ_decay``, ``c ← c·c_decay`` (``-inf`` stays ``-inf``), ``ε ← ε·ε_decay``."""
        self.tau *= self.tau_decay
        self.prune *= self.prune_decay
        self.epsilon *= self.epsilon_decay
        self.episodes += 1

    end_epoch = end_episode

    def reset_schedules(self) -> None:
        """Restore τ, c and ε to their initial values."""
        self.tau = self.tau0
        self.prune = self.prune0
        self.epsilon = self.epsilon0
        self.episodes = 0

    # learned tables --------------------------------------------------------------------------

    def _tables_match(self, problem: Problem, world: DEAMWorld | None = None) -> bool:
        k = self._q_key
        if k is None:
            return False
        key = (world or deam_world(problem)).key
        return k[0] is key[0] and k[1:] == key[1:]

    def reset_tables(self, problem: Problem, world: DEAMWorld | None = None) -> np.ndarray:
        """Fresh learned tables for ``problem``'s map and goals, shape (G, N, D) (see ``q_init``; ``D`` = 8 on a
        grid, the largest out-degree on a graph)."""
        f = world or deam_world(problem)
        init = 0.0 if self.q_init == "zero" else self.goal_reward
        q = np.where(f.nbr >= 0, init, -np.inf)[None].repeat(problem.n_goals, axis=0)
        self.q_tables = np.ascontiguousarray(q, dtype=np.float64)
        self._q_key = f.key
        self._seen = np.zeros(f.nbr.shape, dtype=np.bool_)
        self._buf_s = np.empty(f.nbr.size, dtype=np.int64)
        self._buf_a = np.empty(f.nbr.size, dtype=np.int64)
        self._n_buf = 0
        return self.q_tables

    # episodes --------------------------------------------------------------------------------

    def _walk(self, problem: Problem, f: DEAMWorld, rng, softmax: bool, epsilon: float):
        learned = self.q_source == "learned"
        if learned:
            if not self._tables_match(problem, f):
                raise TrainingError(
                    f"the learned DEAM sub-agents have no tables for {problem!r}; call train(problem, epochs, rng) first"
                )
            qtab = self.q_tables
        else:
            qtab = np.zeros((1, 1, 8))
        if softmax and rng is None:
            raise InvalidProblemError("softmax selection samples: pass rng=np.random.default_rng(seed)")
        if softmax and not (np.isfinite(self.tau) and self.tau > 0):
            raise InvalidProblemError(f"tau has decayed to {self.tau!r}; softmax selection needs tau > 0")
        cap = 4 * f.optimal_steps + 50 if self.max_steps is None else self.max_steps
        g_count = problem.n_goals
        if rng is None:
            uniforms = np.zeros((cap, 2 * g_count + 1))
        else:
            uniforms = rng.random((cap, 2 * g_count + 1))
        out = _deam_walk(
            f.dist,
            qtab,
            learned,
            self.goal_reward,
            f.nbr,
            f.edge_costs,
            f.goal_cells,
            problem.true_goal,
            f.start,
            cap,
            softmax,
            self.tau,
            self.prune,
            self.observer_temperature if f.cost_unit == 1.0 else self.observer_temperature * f.cost_unit,
            epsilon,
            rng is not None,
            uniforms,
        )
        return out, cap

    def plan(self, problem: Problem, rng: np.random.Generator | None = None) -> Trajectory:
        """One DEAM episode from the start to the true goal (the schedules are not advanced).

        Parameters
        ----------
        problem : Problem
        rng : numpy.random.Generator, optional
            Random tie-breaks (proposals and argmax) and softmax sampling; ``None``: deterministic
            ties (lowest action index; the real goal's proposal, then the lowest goal index).

        Returns
        -------
        Trajectory
            ``info``: ``truncated`` (the cap was hit and the path finished optimally), ``steps_capped``
            (the cap), ``deam_steps`` (steps chosen by DEAM), ``tau``, ``prune``, ``mode``,
            ``q_source``, ``entropies`` (observer entropy in nats after each DEAM step, (deam_steps,)),
            ``n_candidates`` (surviving proposals per DEAM step, one per sub-agent, duplicates counted).

        Raises
        ------
        InvalidProblemError
            Softmax mode without ``rng``.
        TrainingError
            ``q_source="learned"`` before :meth:`train` on this problem's map and goals.
        PlanningError
            No sub-agent has a legal move (an isolated start).
        """
        return domain_of(problem).deam_plan(self, problem, rng)

    def plan_grid(self, problem: Problem, rng: np.random.Generator | None = None) -> Trajectory:
        """:meth:`plan` on a grid problem (the grid domain's :meth:`~dpp.domain.Domain.deam_plan`)."""
        return self.plan_world(problem, grid_deam_world(problem), rng)

    def plan_graph(self, problem, rng: np.random.Generator | None = None):
        """:meth:`plan` on a graph problem (the graph domain's :meth:`~dpp.domain.Domain.deam_plan`): the same
        walk over the nodes' out-edges; returns a :class:`dpp.graphs.GraphTrajectory`."""
        return self.plan_world(problem, graph_deam_world(problem), rng)

    def plan_world(self, problem, world: DEAMWorld, rng: np.random.Generator | None = None):
        """:meth:`plan` on ``problem`` seen as ``world`` (its :func:`deam_world`)."""
        (cells, actions, ent, ncand, status), cap = self._walk(problem, world, rng, self.mode == "softmax", 0.0)
        return self._finish(problem, world, cells, ent, ncand, status, cap)

    def _finish(self, problem, f: DEAMWorld, cells, ent, ncand, status, cap):
        if status == _STUCK:
            raise PlanningError(f"DEAM has no legal move at {f.where(int(cells[-1]))} on {problem!r}")
        flat = cells
        truncated = status == _CAPPED
        if truncated:
            last = int(cells[-1])
            if not np.isfinite(f.dist[problem.true_goal, last]):
                raise PlanningError(
                    f"DEAM stopped at {f.where(last)}, from which the true goal of {problem!r} cannot be reached"
                )
            rest = K.greedy_path(
                f.dist[problem.true_goal], f.nbr, f.edge_costs, last, int(f.goal_cells[problem.true_goal]), f.nbr.shape[0]
            )
            flat = np.concatenate([cells, rest[1:]])
        info = {
            "truncated": bool(truncated),
            "steps_capped": int(cap),
            "deam_steps": int(len(cells) - 1),
            "tau": float(self.tau),
            "prune": float(self.prune),
            "mode": self.mode,
            "q_source": self.q_source,
            "entropies": np.asarray(ent, dtype=np.float64),
            "n_candidates": np.asarray(ncand, dtype=np.int64),
        }
        return f.make(flat, info)

    def train(self, problem: Problem, epochs: int, rng: np.random.Generator, reset: bool = False) -> dict:
        """Train the learned sub-agents on ``epochs`` softmax-mode DEAM episodes of ``problem``.

        Each episode: a DEAM walk with softmax selection at the current τ and c and ε-greedy
        proposals; then every sub-agent's table is updated off-policy from the walk's transitions
        (backward replay, ``sweeps`` times); then :meth:`end_episode` advances the schedules.

        Parameters
        ----------
        problem : Problem
        epochs : int
            Number of training episodes (≥ 0).
        rng : numpy.random.Generator
            Every random choice.
        reset : bool
            Start from fresh tables even if tables for this map and goals exist.

        Returns
        -------
        dict of ndarray, each shape (epochs,)
            ``steps`` (DEAM steps), ``reached`` (the walk reached the true goal before the cap),
            ``cost`` (cost of the walk's own moves), ``tau`` and ``prune`` (values used).

        Raises
        ------
        TrainingError
            ``q_source`` is not ``"learned"``, or a table became NaN.
        InvalidProblemError
            ``rng`` missing or ``epochs`` negative.
        """
        if self.q_source != "learned":
            raise TrainingError("train() needs DEAMPlanner(q_source='learned'); the exact variant has nothing to learn")
        if rng is None:
            raise InvalidProblemError("train() samples episodes: pass rng=np.random.default_rng(seed)")
        epochs = int(epochs)
        if epochs < 0:
            raise InvalidProblemError(f"epochs must be >= 0, got {epochs}")
        f = deam_world(problem)
        if reset or not self._tables_match(problem, f):
            self.reset_tables(problem, f)
        log = {
            "steps": np.zeros(epochs, dtype=np.int64),
            "reached": np.zeros(epochs, dtype=bool),
            "cost": np.zeros(epochs),
            "tau": np.zeros(epochs),
            "prune": np.zeros(epochs),
        }
        for ep in range(epochs):
            log["tau"][ep], log["prune"][ep] = self.tau, self.prune
            (cells, actions, _ent, _nc, status), _cap = self._walk(problem, f, rng, True, self.epsilon)
            if status == _STUCK:
                raise PlanningError(f"DEAM has no legal move at {f.where(int(cells[-1]))} on {problem!r}")
            q_learning_replay(
                self.q_tables, cells, actions, f.nbr, f.edge_costs, f.goal_cells,
                self.goal_reward, self.gamma, self.alpha, self.sweeps,
            )
            self._n_buf = remember(self._seen, self._buf_s, self._buf_a, self._n_buf, cells, actions)
            if self.replay_sweeps:
                replay_buffer(
                    self.q_tables, self._buf_s, self._buf_a, self._n_buf, f.nbr, f.edge_costs, f.goal_cells,
                    self.goal_reward, self.gamma, self.alpha, self.replay_sweeps,
                )
            log["steps"][ep] = len(actions)
            log["reached"][ep] = status == _REACHED
            log["cost"][ep] = float(f.edge_costs[cells[:-1], actions].sum())
            self.end_episode()
        if np.isnan(self.q_tables).any():
            raise TrainingError(f"the learned DEAM tables of {problem!r} contain NaN; lower alpha or gamma")
        return log


def deam_path(problem: Problem, rng: np.random.Generator | None = None, **kw) -> Trajectory:
    """One DEAM path from the start to the true goal: ``DEAMPlanner(**kw).plan(problem, rng)``.

    Parameters
    ----------
    problem : Problem
    rng : numpy.random.Generator, optional
        Random tie-breaks and softmax sampling (required for ``mode="softmax"``).
    **kw
        :class:`DEAMPlanner` parameters (``mode``, ``tau``, ``prune``, ...).  ``q_source="learned"``
        needs a trained planner: use :class:`DEAMPlanner` and :meth:`DEAMPlanner.train`.

    Returns
    -------
    Trajectory

    Examples
    --------
    >>> from dpp.builtin_problems import builtin_problem
    >>> p = builtin_problem("standard-49")
    >>> deam_path(p).end == p.real_goal
    True

    On a graph (nodes 0..4; the fake goal 4 lies beyond node 2, so DEAM goes that way to the real goal 3):

    >>> from dpp.graphs import GraphProblem, RoadGraph
    >>> g = RoadGraph.from_edges(5, [(0, 1, 1.0), (1, 3, 1.0), (0, 2, 1.0), (2, 4, 1.0), (2, 3, 1.2)], directed=False)
    >>> deam_path(GraphProblem(g, 0, (3, 4))).to_list()
    [0, 2, 3]
    """
    return DEAMPlanner(**kw).plan(problem, rng)
