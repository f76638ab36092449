"""Shared fixtures and helpers: the benchmark shipped with the package (``dpp/data/drl``), small hand-made
problems, stand-in agents and observers, and the oracles several test files use (``from conftest import
...``; the killed-process test imports them in its child process too)."""

from __future__ import annotations

import json
import time
import warnings
from pathlib import Path

import networkx as nx
import numpy as np
import pytest

# MPLBACKEND and the observer cache of the tests (never the user's): the root conftest.py.
from dpp import GridMap, Problem, Trajectory
from dpp.drl import benchmark_dir

DRL = benchmark_dir()


@pytest.fixture(scope="session")
def drl_dir() -> Path:
    assert (DRL / "drl.GR").exists(), f"the packaged benchmark is missing from {DRL}"
    return DRL


@pytest.fixture(scope="session")
def drl_records(drl_dir):
    from dpp import read_problems

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return read_problems(drl_dir / "drl.GR", diagonal_cost=1.414)


@pytest.fixture(scope="session")
def reference_sample(drl_dir) -> list[dict]:
    return json.loads((drl_dir / "reference_sample.json").read_text())["problems"]


@pytest.fixture(scope="module")
def one_torch_thread():
    """Tiny LSTMs run fastest on one thread (and very slowly on two busy cores)."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


# -- stand-ins of the repeated game ------------------------------------------------------------------
class CountObserver:
    """A learning stand-in: P(g | cells) ∝ Π_i (n_g(s_i) + a) / (N_g + a·cells), counts from updates."""

    name = "count"

    def __init__(self, problem: Problem, smoothing: float = 1.0) -> None:
        self.problem = problem
        self.counts = np.zeros((problem.n_goals, problem.grid.n_cells))
        self.totals = np.zeros(problem.n_goals)
        self.a = smoothing

    def posterior(self, trajectory: Trajectory) -> np.ndarray:
        flat = trajectory.flat(self.problem.grid)
        lik = np.log((self.counts[:, flat] + self.a) / (self.totals[:, None] + self.a * self.problem.grid.n_cells))
        logp = np.cumsum(lik.T, axis=0)
        logp -= logp.max(axis=1, keepdims=True)
        e = np.exp(logp)
        return e / e.sum(axis=1, keepdims=True)

    def predict(self, prefix: Trajectory) -> np.ndarray:
        return self.posterior(prefix)[-1]

    def update(self, trajectory: Trajectory, true_goal: int) -> None:
        flat = trajectory.flat(self.problem.grid)
        np.add.at(self.counts[true_goal], flat, 1.0)
        self.totals[true_goal] += flat.size


class RandomOptimalPlanner:
    """An optimal path with random tie-breaking (a stochastic agent)."""

    name = "random-optimal"

    def plan(self, problem, rng):
        from planners.honest import honest_path

        return honest_path(problem, tie_break="random", rng=rng)


class SlowPlanner(RandomOptimalPlanner):
    name = "slow"

    def plan(self, problem, rng):
        time.sleep(0.05)
        return super().plan(problem, rng)


#: A 14 x 10 map with walls (:func:`small_problem`: start (0, 9), goals (13, 0), (6, 0), (13, 9)).
SMALL = """\
..............
..............
...TTTTTT.....
........T.....
........T.....
..TT....T.....
..T...........
..T.....TTTT..
..............
..............
"""


def small_problem() -> Problem:
    """The problem on :data:`SMALL`: three goals, the true goal 0."""
    return Problem(GridMap.from_string(SMALL, "small"), (0, 9), ((13, 0), (6, 0), (13, 9)), true_goal=0)


@pytest.fixture(scope="module")
def small() -> Problem:
    return small_problem()


def without_timings(records):
    out = []
    for r in records:
        d = r.to_dict()
        d.pop("timings")
        out.append(d)
    return out


def nx_move_graph(grid: GridMap, diag: float) -> nx.DiGraph:
    """The move graph built here from the passable cells (8-connected, no corner cutting): an oracle
    independent of ``GridMap.neighbours`` and of scipy."""
    pas = grid.passable
    g = nx.DiGraph()
    for y in range(grid.height):
        for x in range(grid.width):
            if not pas[y, x]:
                continue
            g.add_node((x, y))
            for dx in (-1, 0, 1):
                for dy in (-1, 0, 1):
                    u, v = x + dx, y + dy
                    if (dx, dy) == (0, 0) or not (0 <= u < grid.width and 0 <= v < grid.height) or not pas[v, u]:
                        continue
                    if dx and dy and not (pas[y, u] and pas[v, x]):
                        continue
                    g.add_edge((x, y), (u, v), weight=diag if dx and dy else 1.0)
    return g


# -- the move-graph oracle of the cost fields (independent of dpp.moves and GridMap.neighbours) -------
BLOCKED, WATER = 1, 2
# (dx, dy, is_diagonal): written out independently of dpp.moves.MOVES.
_STEPS = [(dx, dy, dx != 0 and dy != 0) for dy in (-1, 0, 1) for dx in (-1, 0, 1) if (dx, dy) != (0, 0)]


def oracle_edges(terrain: np.ndarray, diagonal_cost: float, connectivity: int, corner_cutting: bool):
    """Forward edges (src, dst, cost) of the move graph, flat indices ``y * W + x``."""
    h, w = terrain.shape
    edges = []
    for y in range(h):
        for x in range(w):
            if terrain[y, x] == BLOCKED:
                continue
            for dx, dy, diag in _STEPS:
                if diag and connectivity == 4:
                    continue
                nx_, ny_ = x + dx, y + dy
                if not (0 <= nx_ < w and 0 <= ny_ < h) or terrain[ny_, nx_] == BLOCKED:
                    continue
                if terrain[ny_, nx_] == WATER and terrain[y, x] != WATER:
                    continue  # water only from water
                if diag and not corner_cutting and (terrain[y, nx_] == BLOCKED or terrain[ny_, x] == BLOCKED):
                    continue
                edges.append((y * w + x, ny_ * w + nx_, diagonal_cost if diag else 1.0))
    return edges


def random_terrain(rng: np.random.Generator, h: int, w: int, density: float, water: float) -> np.ndarray:
    u = rng.random((h, w))
    t = np.zeros((h, w), dtype=np.uint8)
    t[u < density] = BLOCKED
    t[(u >= density) & (u < density + water)] = WATER
    return t
