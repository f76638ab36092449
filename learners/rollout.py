"""Rollouts of a learned policy: sampled moves, finished by the honest planner within a cost budget.

The policy samples each move from π(·|s) over the legal moves (or takes the most probable one when
``greedy``).  A walk must reach the true goal: the rollout keeps the invariant

    cost walked + d_{G*}(s) ≤ budget · C*

(true at the start, since ``budget ≥ 1``).  When the sampled move would break it — the cost walked
plus the move plus the remaining optimal cost would pass the budget — that move is not taken and the
honest planner (an optimal path, ties to the lowest action index, ``planners.kernels.greedy_path``)
finishes the walk from the current cell.  So every walk ends at the true goal with cost at most
``budget · C*``, hence at most ``budget · C*`` moves (every move costs at least 1), never more than
the protocol's step cap of ``8 · C*`` moves for ``budget ≤ 8``.  :class:`Episode` records how many
moves the policy chose (``policy_steps``) and how many the planner made (``planner_steps``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planners import kernels as K

from .features import StateFeatures
from .networks import NumpyPolicy

__all__ = ["Episode", "rollout"]

#: Slack of the budget comparison (costs are sums of 1 and the diagonal cost).
_EPS = 1e-9


@dataclass
class Episode:
    """One walk of the agent.

    Attributes
    ----------
    table : StateFeatures
        The feature tables of the walk's (start, true goal).
    flat : ndarray of int64, shape (T + 1,)
        Flat cells.
    actions : ndarray of int64, shape (T,)
    states : ndarray of float32, shape (T + 1, F)
        Features of every state (``learners.features``).
    masks : ndarray of bool, shape (T + 1, 8)
        Legal moves of every state.
    policy_steps : int
        The first ``policy_steps`` moves were the policy's; the rest the honest planner's.
    """

    table: StateFeatures
    flat: np.ndarray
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

    def cost(self) -> float:
        return float(self.table.fields.costs[self.actions].sum())


def rollout(table: StateFeatures, policy: NumpyPolicy, rng: np.random.Generator | None, budget: float,
            greedy: bool = False) -> Episode:
    """Walk from ``table.start`` to its true goal with ``policy`` (module docstring).

    Parameters
    ----------
    table : StateFeatures
    policy : NumpyPolicy
    rng : numpy.random.Generator
        One uniform number per policy move (unused when ``greedy``).
    budget : float
        Cost budget in multiples of the optimal cost, ``>= 1``.
    greedy : bool
        Take the most probable move (lowest index on ties) instead of sampling.
    """
    f = table.fields
    nbr, costs = f.nbr, f.costs
    d_true = table.dist_true
    goal = table.goal_flat
    limit = float(budget) * table.optimal_cost + _EPS
    g_count = table.n_goals
    s = table.start_flat
    walked = 0.0
    div = np.zeros(g_count)
    cells = [s]
    acts: list[int] = []
    policy_steps = None
    while s != goal:
        x = table.state(s, walked, div)
        p = policy.probs(x, table.legal[s])
        if greedy:
            a = int(np.argmax(p))
        else:
            cum = np.cumsum(p)
            a = int(np.searchsorted(cum, rng.random() * cum[-1], side="right"))
            a = min(a, 7)
            while p[a] <= 0.0:  # float round-off at the top of the cumulative sum
                a -= 1
        sp = int(nbr[s, a])
        if walked + costs[a] + d_true[sp] > limit:
            policy_steps = len(acts)
            rest = K.greedy_path(d_true, nbr, f.edge_costs, s, goal, f.grid.n_cells)
            for nxt in rest[1:]:
                acts.append(int(np.flatnonzero(nbr[cells[-1]] == nxt)[0]))
                cells.append(int(nxt))
            break
        acts.append(a)
        walked += costs[a]
        div += table.qdiff[s, a]
        s = sp
        cells.append(s)
    flat = np.asarray(cells, dtype=np.int64)
    actions = np.asarray(acts, dtype=np.int64)
    states, masks = table.along(flat, actions)
    return Episode(table, flat, actions, states, masks, len(acts) if policy_steps is None else policy_steps)
