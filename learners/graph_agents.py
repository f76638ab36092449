"""The action space of the learned agents on a weighted graph: :class:`OutEdges`, a masked choice among a
node's out-edges.

The one SAC agent (:class:`learners.agents.SACAgent`, with its update rules: the naive adapter, DeMP, the
frozen control) acts through an action space (:mod:`learners.action_space`).  On a graph problem
(:class:`dpp.graphs.GraphProblem`) an action at node ``s`` is one of its out-edge *slots*: slot ``k`` is
the ``k``-th out-edge of ``s`` by head index, padded to the graph's largest out-degree ``D``
(:attr:`dpp.graphs.RoadGraph.padded`, the encoding of :mod:`planners.kernels`: the grid's 8 moves are a
cell's ``D = 8`` slots).  The policy is the same discrete SAC (a masked
:class:`~learners.action_space.CategoricalHead` of ``D``), the rewards are the grid's (``−c(s, a) / C*``
per step; on arrival ``r(G*) + (1 − P(G*|ζ)) r(G*) − λ KL(O(ζ) ‖ Unif(G))``).

Legal actions
-------------
Slot ``k`` at ``s`` is legal when it holds an edge ``s → s'``, ``s'`` still reaches the true goal, the
budget can still be kept, ``walked + c(s, s') + d_{G*}(s') ≤ budget · C*``, and the protocol's step
cap too, ``steps + 1 + h(s') ≤ ⌈8 h(s_0)⌉`` (``h`` the number of edges of the honest walk to ``G*``;
edges have no unit length, so the protocol caps a graph walk by the honest walk's number of edges,
:meth:`planners.domains.graph.GraphDomain.step_cap`, at its default factor 8).

State features (``3 + 2G + D (G + 1)`` numbers; goals ordered true goal first)
------------------------------------------------------------------------------
The grid's blocks (:mod:`learners.features`) measured on the graph: the node's coordinates
``(x − x_min, y − y_min) / scale`` (:attr:`dpp.graphs.RoadGraph.extent`, ``scale``; zeros on a graph
without coordinates); each goal's cost-to-go over its cost from the walk's start, ``d_g(s) / d_g(s_0)``
(2 where ``g`` is unreachable); the snapped Q-difference ``c(s, a) + d_g(s') − d_g(s)``
(:meth:`planners.graph.fields.GraphFields.q_differences_at`) of every slot for every goal, over the
graph's mean edge weight ``w̄`` (so that a unit-weight graph has the grid's numbers; 0 on a slot without an
edge or whose head cannot reach ``G*``); the legal mask; the cost walked over ``C*``; the accumulated
snapped Q-differences over ``C*`` (the AM observer's sufficient statistic).

Rollouts
--------
The policy samples a legal slot until the walk reaches the true goal or *the budget binds*: every slot
the budget (or the step cap) still allows is an optimal move for ``G*`` and some edge that reaches
``G*`` is excluded.  From there the honest planner (:func:`planners.graph.walks.graph_optimal_walk`)
finishes the walk; its moves are actions of the episode too (as on the grid: ``policy_steps`` counts
the policy's).  The optimal move keeps both invariants (``walked + d_{G*}(s) ≤ budget · C*`` and
``steps + h(s) ≤ cap``), so every walk ends on the true goal within the budget and the step cap.

Imitation: AM on the out-edges
------------------------------
Behaviour cloning of the AM walk (:func:`planners.kernels.am_walk` on the graph's fields, the walk of
:func:`planners.graph.walks.graph_am_path`; or the honest walk with ``init="honest"``) from the problem's
start (``bc_start_copies`` copies) and from ``bc_starts`` random nodes that reach every goal (at cost at
least ``3 w̄`` from each), to every candidate goal as the true goal; each step labelled with its slot.  A
teacher's walk is cut at its first move that the agent's own mask forbids (the budget or the step cap),
so every label is a legal action of its state.  Critic warm start as on the grid: the twin critics
regressed on the soft Monte-Carlo returns of the cloned policy's rollouts from the start to every goal,
the terminal reward from AM's cost-based observer on a 40–60 % prefix.  The imitation figures are the
teacher-forced agreement of the greedy cloned policy (on the training walks and on 20 held-out starts)
and the cost ratio and mean P(G*) of its greedy walk beside AM's.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from dpp.errors import DPPError, TrainingError
from dpp.graphs import GraphProblem, GraphTrajectory
from dpp.graphs.problem import is_graph_problem
from dpp.metrics import prefix_index
from planners import kernels as K
from planners.graph.fields import GraphFields, graph_fields
from planners.graph.walks import graph_optimal_walk

from .action_space import ActionSpace, CategoricalHead
from .config import LearnerConfig
from .imitation import ImitationData, behaviour_cloning, kl_to_uniform, regress_critics, soft_returns
from .networks import NumpyPolicy

__all__ = [
    "STEP_CAP_FACTOR",
    "graph_n_features",
    "honest_hops",
    "GraphFeatures",
    "GraphEpisode",
    "graph_rollout",
    "graph_rewards",
    "graph_random_starts",
    "graph_imitation_data",
    "OutEdges",
]

#: The protocol's default step-cap factor (``dpp.game.records.DEFAULT_STEP_CAP_FACTOR``, a layer above):
#: a graph walk may take at most ``⌈8 h(s_0)⌉`` edges, ``h(s_0)`` those of the honest walk.
STEP_CAP_FACTOR = 8.0
#: Relative slack of the budget comparison (sums of float edge weights).
_REL_EPS = 1e-9


def graph_n_features(n_goals: int, out_degree: int) -> int:
    """Length of a graph state's feature vector: ``3 + 2G + D (G + 1)`` (module docstring)."""
    return 3 + 2 * int(n_goals) + int(out_degree) * (int(n_goals) + 1)


def _snap(x: np.ndarray) -> np.ndarray:
    return np.rint(x * K.SNAP) / K.SNAP


def honest_hops(fields: GraphFields, goal: int) -> tuple[np.ndarray, np.ndarray]:
    """The honest planner's next slot and its number of edges to goal ``goal`` from every node.

    The slot is the one :func:`planners.kernels.greedy_path` takes (the smallest snapped Q-difference, ties
    to the lowest slot), so ``hops[s]`` is the length of :func:`planners.graph.walks.graph_optimal_walk`
    from ``s``.

    Returns
    -------
    slot : ndarray of int64, shape (N,)
        -1 at the goal and where the goal is unreachable.
    hops : ndarray of int64, shape (N,)
        Edges of the honest walk; -1 where the goal is unreachable.
    """
    d = fields.dist[goal]
    nbr, cost = fields.nbr, fields.edge_costs
    n = nbr.shape[0]
    has = nbr >= 0
    with np.errstate(invalid="ignore"):
        q = np.where(has, _snap(cost + d[np.where(has, nbr, 0)] - d[:, None]), np.inf)
    q = np.where(np.isnan(q), np.inf, q)
    slot = np.argmin(q, axis=1).astype(np.int64)  # first minimum: the kernel's strict "<"
    target = int(fields.goal_cells[goal])
    ok = np.isfinite(d)
    slot[~ok] = -1
    slot[target] = -1
    hops = np.full(n, -1, dtype=np.int64)
    hops[target] = 0
    for s in np.flatnonzero(ok).tolist():  # follow the successor chain once per node, memoised
        chain = []
        v = s
        while hops[v] < 0 and len(chain) <= n:
            chain.append(v)
            v = int(nbr[v, slot[v]])
        if hops[v] < 0:  # pragma: no cover - a cycle of zero snapped Q-differences (edges below 1e-6)
            raise DPPError(f"the honest walk to goal {goal} cycles on graph {fields.graph.name!r}; edge weights "
                           f"below 1e-6 of the cost unit are not supported (rescale the weights)")
        for k, u in enumerate(reversed(chain)):
            hops[u] = hops[v] + k + 1
    return slot, hops


class _GoalTables:
    """The start-independent tables of one true goal (shared by every start)."""

    def __init__(self, problem: GraphProblem, true_goal: int) -> None:
        f = graph_fields(problem)
        g = problem.graph
        self.fields = f
        self.nbr, self.costs = f.nbr, f.edge_costs
        n, d = self.nbr.shape
        self.order = np.array([true_goal] + [k for k in range(problem.n_goals) if k != true_goal], dtype=np.int64)
        self.dist = f.dist[self.order]  # (G, N) in feature order
        self.d_true = f.dist[true_goal]
        has = self.nbr >= 0
        self.nxt = np.where(has, self.nbr, 0)
        self.reach = has & np.isfinite(self.d_true[self.nxt])  # an edge whose head still reaches G*
        qd = np.stack([f.q_differences_at(i) for i in range(n)])[:, :, self.order]  # (N, D, G)
        self.qd = np.where(self.reach[:, :, None] & np.isfinite(qd), qd, 0.0)
        self.optimal = self.reach & (self.qd[:, :, 0] == 0.0)  # optimal moves for G*
        self.slot, self.hops = honest_hops(f, true_goal)
        self.weight = float(g.weights.mean()) if g.n_edges else 1.0
        if g.coords is not None:
            x0, y0, _, _ = g.extent
            self.xy = (g.coords - [x0, y0]) / g.scale
        else:
            self.xy = np.zeros((n, 2))
        self.qd_scaled = self.qd.reshape(n, d * problem.n_goals) / self.weight


class GraphFeatures:
    """State features and legal slots of one (start, true goal) of a graph problem (module docstring).

    Parameters
    ----------
    problem : GraphProblem
        Graph and candidate goals.
    start : int
        The walk's start node (index).
    true_goal : int
    budget : float
        In multiples of ``C* = d_{G*}(start)``.
    tables : optional
        The start-independent tables of this true goal to share.

    Raises
    ------
    DPPError
        The true goal cannot be reached from ``start``, or is ``start``.
    """

    def __init__(self, problem: GraphProblem, start: int, true_goal: int, budget: float,
                 tables: _GoalTables | None = None) -> None:
        t = tables if tables is not None else _GoalTables(problem, true_goal)
        self.problem = problem
        self.tables = t
        self.start = int(start)
        self.true_goal = int(true_goal)
        self.goal_node = int(problem.goals[self.true_goal])
        self.n_goals = problem.n_goals
        self.out_degree = t.nbr.shape[1]
        self.n_features = graph_n_features(self.n_goals, self.out_degree)
        self.optimal_cost = float(t.d_true[self.start])
        if not (np.isfinite(self.optimal_cost) and self.optimal_cost > 0):
            raise DPPError(f"the true goal {true_goal} cannot be reached from node "
                           f"{problem.graph.plain_id(self.start)!r} (or is that node)")
        lim = float(budget) * self.optimal_cost
        self.limit = lim + _REL_EPS * max(1.0, lim)
        self.cap = max(1, int(math.ceil(STEP_CAP_FACTOR * int(t.hops[self.start]) - 1e-9)))
        d0 = t.dist[:, self.start]
        self._ctg_scale = 1.0 / np.where(np.isfinite(d0) & (d0 > 0), d0, 1.0)

    def legal(self, s: int, walked: float, steps: int) -> np.ndarray:
        """The legal slots at node ``s`` after ``steps`` edges of cost ``walked``: bool (D,)."""
        t = self.tables
        nxt = t.nxt[s]
        with np.errstate(invalid="ignore"):
            ok = t.reach[s] & (walked + t.costs[s] + t.d_true[nxt] <= self.limit) & (steps + 1 + t.hops[nxt] <= self.cap)
        return ok

    def binds(self, s: int, legal: np.ndarray) -> bool:
        """Whether the budget binds at ``s`` (module docstring): only optimal moves are left and the
        budget or the step cap excluded some edge that reaches ``G*``."""
        t = self.tables
        return bool(not legal.any() or (not (legal & ~t.optimal[s]).any() and (t.reach[s] & ~legal).any()))

    def state(self, s: int, walked: float, div: np.ndarray, legal: np.ndarray) -> np.ndarray:
        """Feature vector at node ``s`` (module docstring); ``div`` the accumulated snapped
        Q-differences (G,) in feature order.  Shape (F,), float32."""
        t = self.tables
        ctg = t.dist[:, s] * self._ctg_scale
        parts = [t.xy[s], np.where(np.isfinite(ctg), ctg, 2.0), t.qd_scaled[s], legal.astype(np.float64),
                 [walked / self.optimal_cost], div / self.optimal_cost]
        return np.concatenate(parts).astype(np.float32)

    def along(self, nodes: np.ndarray, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Features and legal masks of every state of a walk from this table's start: float32 (T + 1, F)
        and bool (T + 1, D)."""
        t = self.tables
        walked, steps = 0.0, 0
        div = np.zeros(self.n_goals)
        xs, ms = [], []
        for i, s in enumerate(nodes.tolist()):
            legal = self.legal(s, walked, steps)
            xs.append(self.state(s, walked, div, legal))
            ms.append(legal)
            if i < actions.size:
                a = int(actions[i])
                walked += float(t.costs[s, a])
                div = div + t.qd[s, a]
                steps += 1
        return np.array(xs), np.array(ms)


@dataclass
class GraphEpisode:
    """One walk of a graph agent.

    Attributes
    ----------
    table : GraphFeatures
    nodes : ndarray of int64, shape (T + 1,)
        Node indices, start to true goal.
    actions : ndarray of int64, shape (T,)
        The slot of every step (the policy's, then the honest finish's).
    states : ndarray of float32, shape (T + 1, F)
    masks : ndarray of bool, shape (T + 1, D)
    policy_steps : int
        The first ``policy_steps`` actions were the policy's.
    """

    table: GraphFeatures
    nodes: np.ndarray
    actions: np.ndarray
    states: np.ndarray
    masks: np.ndarray
    policy_steps: int

    @property
    def n_steps(self) -> int:
        return int(self.actions.shape[0])

    @property
    def planner_steps(self) -> int:
        return self.n_steps - self.policy_steps

    def step_costs(self) -> np.ndarray:
        """The weight of every step, float64 (T,)."""
        return self.table.tables.costs[self.nodes[:-1], self.actions]

    def cost(self) -> float:
        return float(self.step_costs().sum())


def _sample(probs: np.ndarray, rng: np.random.Generator) -> int:
    cum = np.cumsum(probs)
    a = int(min(np.searchsorted(cum, rng.random() * cum[-1], side="right"), probs.size - 1))
    while probs[a] <= 0.0:  # float round-off at the top of the cumulative sum
        a -= 1
    return a


def graph_rollout(table: GraphFeatures, policy: NumpyPolicy, rng: np.random.Generator | None,
                  greedy: bool = False) -> GraphEpisode:
    """Walk from ``table.start`` to its true goal with ``policy``, finished by the honest planner when the
    budget binds (module docstring).

    Parameters
    ----------
    table : GraphFeatures
    policy : NumpyPolicy
    rng : numpy.random.Generator
        One uniform number per policy step (unused when ``greedy``).
    greedy : bool
        Take the most probable slot (lowest on ties) instead of sampling.
    """
    t = table.tables
    s = table.start
    walked, steps = 0.0, 0
    div = np.zeros(table.n_goals)
    nodes, acts, states, masks = [s], [], [], []
    finish: list[int] | None = None
    policy_steps = None
    while True:
        legal = table.legal(s, walked, steps)
        x = table.state(s, walked, div, legal)
        states.append(x)
        masks.append(legal)
        if s == table.goal_node:
            break
        if finish is None and table.binds(s, legal):
            policy_steps = len(acts)
            finish = graph_optimal_walk(table.problem, table.true_goal, s)[1:].tolist()
        if finish is not None:
            a = int(np.flatnonzero(t.nbr[s] == finish.pop(0))[0])
        else:
            p = policy.probs(x.astype(np.float64), legal)
            a = int(np.argmax(p)) if greedy else _sample(p, rng)
        acts.append(a)
        walked += float(t.costs[s, a])
        div = div + t.qd[s, a]
        steps += 1
        s = int(t.nbr[s, a])
        nodes.append(s)
    return GraphEpisode(table, np.asarray(nodes, dtype=np.int64), np.asarray(acts, dtype=np.int64),
                        np.array(states), np.array(masks), len(acts) if policy_steps is None else policy_steps)


def graph_rewards(ep: GraphEpisode, prediction: np.ndarray, true_goal: int, lam: float, arrival: float = 1.0) -> np.ndarray:
    """Rewards of every step (:func:`learners.imitation.episode_rewards` on a graph): ``−c(s, a) / C*``
    each; the last also gets ``arrival + (1 − P(G*|ζ)) arrival − λ KL(O(ζ) ‖ Unif(G))``.  float64 (T,)."""
    r = -ep.step_costs() / ep.table.optimal_cost
    if r.size:
        p_true = float(prediction[true_goal])
        r[-1] += arrival + (1.0 - p_true) * arrival - lam * kl_to_uniform(prediction)
    return r


def graph_random_starts(problem: GraphProblem, n: int, rng: np.random.Generator, exclude=()) -> list[int]:
    """``n`` distinct nodes (without replacement) that reach every goal, are no goal and not in ``exclude``,
    at cost at least 3 mean edge weights from every goal."""
    f = graph_fields(problem)
    w = float(problem.graph.weights.mean()) if problem.graph.n_edges else 1.0
    ok = np.all(np.isfinite(f.dist), axis=0) & np.all(f.dist >= 3.0 * w, axis=0)
    ok[list(problem.goals)] = False
    for c in exclude:
        ok[int(c)] = False
    cand = np.flatnonzero(ok)
    return [int(i) for i in rng.choice(cand, size=min(int(n), cand.size), replace=False)]


def _teacher_nodes(problem: GraphProblem, start: int, goal: int, teacher: str) -> np.ndarray | None:
    f = graph_fields(problem)
    if teacher == "am":
        walk, status = K.am_walk(f.dist, f.goal_cells, int(goal), f.nbr, f.edge_costs, int(start), problem.graph.n_nodes)
        return walk if status == 0 else None
    if teacher == "honest":
        walk = graph_optimal_walk(problem, int(goal), int(start))
        return walk if walk.size else None
    raise DPPError(f"unknown teacher {teacher!r}; use init='am' or 'honest'")


class _Cache:
    """:class:`GraphFeatures` per (start, true goal), the goal tables once per true goal."""

    def __init__(self, problem: GraphProblem, budget: float) -> None:
        self.problem = problem
        self.budget = float(budget)
        self._goal: dict[int, _GoalTables] = {}
        self._tables: dict[tuple[int, int], GraphFeatures] = {}

    def get(self, start: int, true_goal: int) -> GraphFeatures:
        key = (int(start), int(true_goal))
        t = self._tables.get(key)
        if t is None:
            if len(self._tables) > 4096:
                self._tables.clear()
            g = self._goal.get(key[1])
            if g is None:
                g = self._goal[key[1]] = _GoalTables(self.problem, key[1])
            t = self._tables[key] = GraphFeatures(self.problem, key[0], key[1], self.budget, g)
        return t


def _labelled(table: GraphFeatures, walk: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
    """The states, masks and slots of a teacher's walk, cut at its first move the mask forbids."""
    nbr = table.tables.nbr
    acts = np.array([int(np.flatnonzero(nbr[a] == b)[0]) for a, b in zip(walk[:-1].tolist(), walk[1:].tolist())],
                    dtype=np.int64)
    states, masks = table.along(walk, acts)
    ok = masks[np.arange(acts.size), acts]
    k = int(np.argmin(ok)) if not ok.all() else acts.size
    return states[:k], masks[:k], acts[:k], k < acts.size


def graph_imitation_data(problem: GraphProblem, cache: _Cache, starts, teacher: str = "am",
                         copies: dict | None = None) -> tuple[ImitationData, int]:
    """The teacher's walks from every start to every candidate goal, each step labelled with its slot
    (module docstring); also the number of walks cut by the agent's mask."""
    xs, ms, acts = [], [], []
    n = cut = 0
    for start in starts:
        reps = int((copies or {}).get(int(start), 1))
        for g in range(problem.n_goals):
            if int(start) == problem.goals[g]:
                continue
            walk = _teacher_nodes(problem, start, g, teacher)
            if walk is None or walk.size < 2:
                continue
            s, m, a, was_cut = _labelled(cache.get(start, g), walk)
            cut += int(was_cut)
            if not a.size:
                continue
            for _ in range(reps):
                xs.append(s)
                ms.append(m)
                acts.append(a)
                n += 1
    if not xs:
        raise TrainingError(f"no imitation walks on {problem!r}: the teacher reaches no goal within the budget")
    return ImitationData(np.concatenate(xs), np.concatenate(ms), np.concatenate(acts), n), cut


def _agreement(policy: NumpyPolicy, data: ImitationData) -> float:
    pick = np.argmax(np.where(data.masks, policy.logits(data.states.astype(np.float64)), -np.inf), axis=1)
    return float(np.mean(pick == data.actions))


class OutEdges(ActionSpace):
    """A node's out-edge slots on a graph problem, a masked categorical policy over them (discrete SAC
    with ``D``-way actor and critics), finished by the honest planner when the budget binds, cloned from
    AM (module docstring).

    Parameters
    ----------
    problem : GraphProblem
    config : LearnerConfig

    Raises
    ------
    DPPError
        ``problem`` is not a graph problem, or ``config.policy`` is not ``"headings"`` (the default, which on
        a graph means its out-edges).
    """

    policy = "headings"
    class_prefix = "Graph"

    def __init__(self, problem: GraphProblem, config: LearnerConfig) -> None:
        if not is_graph_problem(problem):
            raise DPPError(f"the OutEdges action space plans on graph problems; {problem!r} is not one "
                           f"(build agents with learners.factories.make_naive/make_demp/make_frozen)")
        if config.policy != self.policy:
            raise DPPError(f"learner setting policy={config.policy!r} is for continuous problems; {problem!r} is a graph "
                           f"problem, whose policy is over its out-edges: leave policy out")
        self.problem = problem
        self.budget = float(config.budget)
        self.cache = _Cache(problem, self.budget)
        self.out_degree = int(problem.graph.padded[0].shape[1])
        self.n_features = graph_n_features(problem.n_goals, self.out_degree)
        self.mask_width = self.out_degree
        self.head = CategoricalHead(self.out_degree)

    def table(self, problem: GraphProblem) -> GraphFeatures:
        """The features of ``problem``'s (start, true goal) on this agent's graph."""
        return self.cache.get(problem.start, problem.true_goal)

    def pretrain(self, learner, config: LearnerConfig, data_rng, warm_rng, held_rng) -> dict:
        """Behaviour cloning of ``config.init`` (AM by default), its agreement figures (20 held-out starts
        from ``held_rng``), then the critics' warm start (module docstring)."""
        from observers.cost_based import AMObserver

        c, p = config, self.problem
        t0 = time.perf_counter()
        starts = graph_random_starts(p, c.bc_starts, data_rng, exclude=[p.start])
        data, cut = graph_imitation_data(p, self.cache, [p.start] + starts, c.init, {p.start: c.bc_start_copies})
        bc_loss = behaviour_cloning(learner, data, c.bc_steps, c.bc_batch, c.bc_lr, data_rng)
        policy = NumpyPolicy(learner.theta)
        t1 = time.perf_counter()
        report = {"bc_loss": bc_loss, "bc_samples": int(data.actions.size), "bc_walks": data.n_walks, "bc_cut_walks": cut,
                  "bc_agreement": _agreement(policy, data)}
        held = graph_random_starts(p, 20, held_rng, exclude=[p.start] + starts)
        if held:
            try:
                hd, _ = graph_imitation_data(p, self.cache, held, c.init)
                report["bc_agreement_held_out"] = _agreement(policy, hd)
            except TrainingError:
                pass
        observer = AMObserver(p)
        g = p.true_goal
        own = graph_rollout(self.table(p), policy, None, greedy=True)
        teach = _teacher_nodes(p, p.start, g, c.init)
        for name, nodes in (("policy", own.nodes), ("teacher", teach)):
            if nodes is None:
                continue
            traj = p.walk(nodes)
            report[f"bc_{name}_cost_ratio"] = traj.cost() / own.table.optimal_cost
            report[f"bc_{name}_p_true_mean"] = float(observer.posterior(traj)[:, g].mean())
        report["bc_policy_planner_steps"] = own.planner_steps
        t2 = time.perf_counter()
        warm = float("nan")
        if c.warm_steps > 0 and c.warm_episodes > 0:
            temp = learner.alpha
            xs, acts, targets = [], [], []
            lo, hi = c.warm_prefix
            for goal in range(p.n_goals):
                table = self.cache.get(p.start, goal)
                for _ in range(c.warm_episodes):
                    ep = graph_rollout(table, policy, warm_rng)
                    traj = p.walk(ep.nodes)
                    pred = observer.posterior(traj)[prefix_index(len(traj), float(warm_rng.uniform(lo, hi)))]
                    r = graph_rewards(ep, pred, goal, c.lam, c.arrival_reward)
                    taken = self.head.log_prob_taken(learner, ep)
                    xs.append(ep.states[:-1])
                    acts.append(ep.actions)
                    targets.append(soft_returns(r, taken, ep.policy_steps, c.gamma, temp))
            warm = regress_critics(learner, lambda x, a: self.head.q_pair(learner, x, a), np.concatenate(xs),
                                   np.concatenate(acts), np.concatenate(targets), c.warm_steps, c.batch_size, warm_rng)
        learner.update_targets(1.0)
        return {**report, "bc_s": t1 - t0, "warm_loss": warm, "warm_s": time.perf_counter() - t2}

    def first_record_info(self, report: dict) -> dict:
        return {k if k.startswith("bc_") else f"bc_{k}": v for k, v in report.items()
                if isinstance(v, (bool, int, float)) and not k.endswith("_s")}

    def describe(self) -> dict:
        return {"out_degree": self.out_degree}

    def check_problem(self, problem) -> None:
        own = self.problem
        same = (is_graph_problem(problem) and (problem.graph is own.graph or problem.graph.sha1 == own.graph.sha1)
                and problem.goals == own.goals)
        if not same:
            raise DPPError(f"this agent was built for {own!r}; it cannot plan on {problem!r} (other graph or goals)")

    def problem_key(self, problem) -> dict:
        g = problem.graph
        return {"kind": "graph", "graph_sha1": g.sha1, "nodes": g.n_nodes, "edges": g.n_edges,
                "goals": [int(x) for x in problem.goals], "start": int(problem.start), "true_goal": int(problem.true_goal)}

    def rollout(self, problem, policy: NumpyPolicy, rng: np.random.Generator, budget: float) -> GraphEpisode:
        return graph_rollout(self.table(problem), policy, rng)

    def trajectory(self, problem, ep: GraphEpisode, info: dict) -> GraphTrajectory:
        return problem.walk(ep.nodes, info)

    def same_walk(self, trajectory, ep: GraphEpisode) -> bool:
        return np.array_equal(np.asarray(trajectory.vertices), ep.nodes)

    def rewards(self, ep: GraphEpisode, prediction: np.ndarray, true_goal: int, config: LearnerConfig) -> np.ndarray:
        return graph_rewards(ep, prediction, true_goal, config.lam, config.arrival_reward)

    def __repr__(self) -> str:
        return f"OutEdges(out_degree={self.out_degree})"
