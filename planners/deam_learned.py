"""The learning of DEAM's model-free sub-agents (``DEAMPlanner(q_source="learned")``): Numba kernels of
off-policy tabular Q-learning from DEAM's own walks.

Every goal's sub-agent has an ``(N, D)`` table (``D`` actions per position: 8 grid moves, or a graph node's
out-edge slots; ``costs`` is (N, D)) and learns from the same transitions, each with its own
reward (``−c(s, a)`` per move, ``goal_reward`` on entering its goal, where its episode ends):
:func:`q_learning_replay` replays one walk backwards, :func:`remember` keeps the distinct transitions
seen so far and :func:`replay_buffer` sweeps over them (newest first).  :meth:`planners.deam.DEAMPlanner.train`
runs them after every training episode; the module docstring of :mod:`planners.deam` says why.
No bounds checks: the planner validates every input.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["q_learning_replay", "remember", "replay_buffer"]


@njit(cache=True, inline="always")
def _q_learning_step(qtab, s, a, sp, nbr, costs, goal_cells, goal_reward, gamma, alpha):
    """One off-policy Q-learning update of every sub-agent g on the transition (s, a, s'):
    Q_g(s, a) += α (r_g + γ max_b Q_g(s', b) − Q_g(s, a)), r_g = −c(s, a) (+ goal_reward, and no
    bootstrap, when s' is g's goal: its episode ends there)."""
    for g in range(goal_cells.shape[0]):
        r = -costs[s, a]
        if sp == goal_cells[g]:
            target = r + goal_reward
        else:
            v = -np.inf
            for b in range(nbr.shape[1]):
                if nbr[sp, b] >= 0 and qtab[g, sp, b] > v:
                    v = qtab[g, sp, b]
            target = r + gamma * v
        qtab[g, s, a] += alpha * (target - qtab[g, s, a])


@njit(cache=True)
def q_learning_replay(qtab, cells, actions, nbr, costs, goal_cells, goal_reward, gamma, alpha, sweeps):
    """Off-policy Q-learning of every goal's table from one trajectory, replayed backwards.

    For goal g, the transition ``(s, a, s')`` has reward ``−c(s, a)`` plus ``goal_reward`` when ``s'`` is
    g's goal, where g's episode ends (no bootstrap); otherwise the target bootstraps with
    ``γ · max_b Q_g(s', b)``.
    """
    t_count = actions.shape[0]
    for _ in range(sweeps):
        for t in range(t_count - 1, -1, -1):
            s = cells[t]
            a = actions[t]
            sp = cells[t + 1]
            _q_learning_step(qtab, s, a, sp, nbr, costs, goal_cells, goal_reward, gamma, alpha)


@njit(cache=True)
def remember(seen, buf_s, buf_a, n_buf, cells, actions):
    """Append the trajectory's new distinct (s, a) pairs to the replay buffer; returns its new size."""
    for t in range(actions.shape[0]):
        s = cells[t]
        a = actions[t]
        if not seen[s, a]:
            seen[s, a] = True
            buf_s[n_buf] = s
            buf_a[n_buf] = a
            n_buf += 1
    return n_buf


@njit(cache=True)
def replay_buffer(qtab, buf_s, buf_a, n_buf, nbr, costs, goal_cells, goal_reward, gamma, alpha, sweeps):
    """Q-learning sweeps over every remembered transition, newest first (the moves are deterministic,
    so a transition is its ``(s, a)`` pair and ``s' = nbr[s, a]``)."""
    for _ in range(sweeps):
        for i in range(n_buf - 1, -1, -1):
            s = buf_s[i]
            a = buf_a[i]
            sp = nbr[s, a]
            _q_learning_step(qtab, s, a, sp, nbr, costs, goal_cells, goal_reward, gamma, alpha)
