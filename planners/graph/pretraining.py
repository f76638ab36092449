"""The learned observer's pretraining walks on a graph problem (the graph domain's part of
:meth:`dpp.domain.Domain.pretraining_walks`; see :mod:`observers.pretrain`).

Per goal, as on the grid: ``n_honest`` optimal walks from the start (ties among optimal out-edges broken
at random; with real-valued weights the optimal walk is almost always unique, and its copies form one
group of the train/held-out split), ``n_noisy`` Boltzmann-rational walks from the start, and ``n_varied``
from random nodes at least ``min_cost`` from the goal, alternately optimal and noisy.

The rationalities: ``DataConfig.betas`` are per *typical step*, the median edge weight ``w``
(:func:`graph_step_scale`), so the walks use ``β / w`` per cost unit.  On the grid a step costs 1 and a
wrong step about 2 (out and back), so ``β = 1`` makes a wrong step ``e^-2`` times as likely as a right
one; on a road graph weighted in metres ``β = 1`` per metre would make every walk optimal (a 100 m detour
``e^-200`` as likely), and ``β / w`` keeps the grid's meaning: a detour of one typical edge out and back
costs a factor ``e^-2β``.
"""

from __future__ import annotations

import numpy as np

from dpp.errors import InvalidProblemError
from dpp.graphs import GraphProblem, GraphTrajectory

from .fields import graph_fields
from .walks import graph_honest_path

__all__ = ["graph_pretraining_walks", "graph_step_scale"]


def graph_step_scale(problem: GraphProblem) -> float:
    """The median edge weight of the problem's graph (cost units): the cost of a typical step, which the
    pretraining and check walks' rationalities are counted in (1 on a unit-weight graph)."""
    w = problem.graph.weights
    return float(np.median(w)) if w.size else 1.0


def _varied_starts(problem: GraphProblem, goal: int, n: int, rng: np.random.Generator, min_cost: float) -> np.ndarray:
    d = graph_fields(problem).dist[goal]
    ok = np.isfinite(d) & (d >= min_cost)
    ok[list(problem.goals)] = False
    pool = np.flatnonzero(ok)
    if pool.size == 0:
        g = problem.graph
        raise InvalidProblemError(
            f"no node of graph {g.name!r} lies {min_cost:.1f} or more (cost units) from goal {goal} "
            f"(node {g.plain_id(problem.goals[goal])!r}) and reaches it; lower DataConfig.min_start_cost")
    return pool[rng.integers(0, pool.size, size=n)]


def graph_pretraining_walks(problem: GraphProblem, c, rng: np.random.Generator,
                            min_cost: float) -> tuple[list[GraphTrajectory], list[int], list[str]]:
    """The graph problem's pretraining walks (see the module docstring): ``(trajectories, labels, kinds)``;
    ``c`` an :class:`observers.pretrain.DataConfig`, every random choice from ``rng``.

    Raises
    ------
    InvalidProblemError
        No node lies ``min_cost`` from a goal (lower ``DataConfig.min_start_cost``).
    """
    trajs: list[GraphTrajectory] = []
    labels: list[int] = []
    kinds: list[str] = []
    unit = graph_step_scale(problem)

    def beta() -> float:
        return float(c.betas[int(rng.integers(len(c.betas)))]) / unit

    for g in range(problem.n_goals):
        for _ in range(c.n_honest):
            trajs.append(graph_honest_path(problem, g, tie_break="random", rng=rng))
            kinds.append("honest")
        for _ in range(c.n_noisy):
            trajs.append(graph_honest_path(problem, g, beta=beta(), rng=rng))
            kinds.append("noisy")
        starts = _varied_starts(problem, g, c.n_varied, rng, min_cost)
        for k, s in enumerate(starts.tolist()):
            if k % 2 == 0:
                trajs.append(graph_honest_path(problem, g, start=s, tie_break="random", rng=rng))
                kinds.append("varied-honest")
            else:
                trajs.append(graph_honest_path(problem, g, start=s, beta=beta(), rng=rng))
                kinds.append("varied-noisy")
        labels.extend([g] * (c.n_honest + c.n_noisy + c.n_varied))
    return trajs, labels, kinds
