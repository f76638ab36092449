"""The test of the domain interface's design: a new domain (a toy weighted graph, written before the
shipped graph domain :mod:`planners.domains.graph` existed) is one :class:`~dpp.domain.Domain`
implementation registered beside the shipped ones, and the code above the domains (protocol, cost-based
and learned observers, the repeated game) then runs on it unchanged."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

import planners  # noqa: F401  (registers the shipped domains)
from dpp import GridMap
from dpp.domain import Domain, domain_of, register_domain, unregister_domain
from dpp.errors import InvalidProblemError, InvalidTrajectoryError, PlanningError, TrainingError
from dpp.problem import GoalSet

#: Six nodes on a 6 x 4 raster (their coordinates), and weighted directed edges both ways.
COORDS = np.array([[0, 0], [2, 0], [4, 0], [2, 2], [5, 3], [0, 3]], dtype=np.float64)
EDGES = [(0, 1, 2.0), (1, 2, 2.0), (1, 3, 2.0), (2, 4, 3.2), (3, 4, 3.2), (3, 5, 2.3), (0, 5, 3.0)]


@dataclass(frozen=True, eq=False)
class RoadProblem(GoalSet):
    """Nodes with coordinates, CSR edge weights, a start node and candidate goal nodes."""

    start: int
    goals: tuple[int, ...]
    true_goal: int = 0
    name: str = "toy-roads"
    grid: GridMap = field(default_factory=lambda: GridMap.from_string("\n".join(["......"] * 4), "roads"))

    @property
    def weights(self) -> csr_matrix:
        rows, cols, w = zip(*[(a, b, c) for a, b, c in EDGES] + [(b, a, c) for a, b, c in EDGES])
        return csr_matrix((w, (rows, cols)), shape=(len(COORDS),) * 2)

    @property
    def dist(self) -> np.ndarray:  # (G, N): d_g(n), the weights are symmetric
        return dijkstra(self.weights, indices=list(self.goals))

    def with_true_goal(self, index: int) -> "RoadProblem":
        return RoadProblem(self.start, self.goals, index, self.name, self.grid)


@dataclass(frozen=True, eq=False)
class NodeTrajectory:
    nodes: np.ndarray
    info: dict = field(default_factory=dict)
    RECORD_KEY = "toy_nodes"  # not the shipped graph domain's "nodes": records of the two stay apart
    STORE_DTYPE = np.int32
    MAP_UNITS = False

    @classmethod
    def from_vertices(cls, vertices, info=None) -> "NodeTrajectory":
        return cls(np.asarray(vertices, dtype=np.int64), dict(info or {}))

    vertices = property(lambda self: self.nodes)
    start = property(lambda self: int(self.nodes[0]))
    end = property(lambda self: int(self.nodes[-1]))

    def __len__(self) -> int:
        return len(self.nodes) - 1

    def prefix(self, steps: int) -> "NodeTrajectory":
        return NodeTrajectory(self.nodes[: max(0, steps) + 1], dict(self.info))

    def step_costs(self) -> np.ndarray:
        w = RoadProblem(0, (1, 2)).weights
        return np.array([w[a, b] for a, b in zip(self.nodes[:-1], self.nodes[1:])], dtype=np.float64)

    def cost(self, diagonal_cost=None) -> float:
        return float(self.step_costs().sum())

    def to_list(self) -> list[int]:
        return self.nodes.tolist()

    def positions(self) -> np.ndarray:
        return COORDS[self.nodes]

    def visited_cells(self, width: int, height: int) -> np.ndarray:
        return COORDS[self.nodes].astype(np.int64)

    def arc_length(self) -> np.ndarray:
        return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(self.positions(), axis=0).T))])


class RoadDomain(Domain):
    name = "road"
    trajectory_type = NodeTrajectory
    ds_strategies = ()

    def plain_position(self, position):
        return int(position)

    def parameters(self, problem):
        return {}

    def parameter_mismatch(self, problem, recorded):
        return None

    def validate(self, problem, trajectory):
        w = problem.weights
        if any(w[a, b] == 0 for a, b in zip(trajectory.nodes[:-1], trajectory.nodes[1:])):
            raise InvalidTrajectoryError("a step does not follow an edge")

    def path_cost(self, problem, trajectory):
        return trajectory.cost()

    def moves(self, problem, position, n_actions=None):
        row = problem.weights[int(position)]
        return row.indices[:, None], np.ones(row.nnz, bool), row.data.astype(np.float64)

    def optimal_cost(self, problem, goal):
        return float(problem.dist[goal, problem.start])

    def cost_to_go_along(self, problem, trajectory):
        return problem.dist[:, trajectory.nodes].T

    def q_differences(self, problem, trajectory):
        d = self.cost_to_go_along(problem, trajectory)
        return trajectory.step_costs()[:, None] + d[1:] - d[:-1]

    def cost_differences(self, problem, trajectory, form):
        if form == "complex":
            raise InvalidProblemError("the complex form is not offered on road graphs")
        if trajectory is None:
            return np.zeros((0, problem.n_goals))
        d = self.cost_to_go_along(problem, trajectory)
        walked = np.concatenate([[0.0], np.cumsum(trajectory.step_costs())])
        return d - d[:1] + (walked[:, None] if form == "simple" else 0.0)

    def honest_path(self, problem, goal=None, start=None, tie_break="first", beta=None, rng=None, max_steps=None):
        g = problem.true_goal if goal is None else int(goal)
        node, nodes, d, w = problem.start if start is None else int(start), [], problem.dist[g], problem.weights
        nodes.append(node)
        while d[node] > 0:
            row = w[node]
            node = int(row.indices[np.argmin(row.data + d[row.indices])])
            nodes.append(node)
        return NodeTrajectory.from_vertices(nodes)

    def am_path(self, problem, max_steps=None):
        raise PlanningError("AM is not implemented on road graphs in this toy")

    deam_plan = ds_path = lambda self, *args, **kwargs: self.am_path(None)

    def observer_tables(self, problem, need_costs):
        return {"goals": COORDS[list(problem.goals)], "scale": 6.0}

    def observer_step_width(self, features, n_goals):
        return sum({"cell": 2, "move": 2, "offsets": 2 * n_goals, "distance": n_goals}[f] for f in features)

    def observer_features(self, problem, trajectory, features, tables):
        if any(f not in ("cell", "move", "offsets", "distance") for f in features):
            raise TrainingError("this toy offers the cell, move, offsets and distance features")
        xy = trajectory.positions() / tables["scale"]
        off = tables["goals"][None] / tables["scale"] - xy[:, None]
        dist = np.hypot(off[..., 0], off[..., 1])
        parts = {"cell": xy, "move": np.vstack([np.zeros((1, 2)), np.diff(xy, axis=0)]),
                 "offsets": off.reshape(len(xy), -1), "distance": dist}
        step = np.concatenate([parts[f] for f in features], axis=1).astype(np.float32)
        gpos = np.broadcast_to(tables["goals"][None] / tables["scale"], off.shape)
        return step, np.concatenate([gpos, off, dist[..., None]], axis=2).astype(np.float32)

    def pretraining_walks(self, problem, config, rng, min_cost):
        walks, labels = [], []
        for g in range(problem.n_goals):
            for s in range(len(COORDS)):
                if s != problem.goals[g]:
                    walks.append(self.honest_path(problem, g, start=s))
                    labels.append(g)
        return walks, labels, ["honest"] * len(walks)


PROBLEM = RoadProblem(start=0, goals=(4, 5, 2))


@pytest.fixture(autouse=True)
def road_domain():
    register_domain(RoadProblem, RoadDomain())  # all it takes
    yield
    unregister_domain(RoadProblem)
FEATURES = ("cell", "move", "offsets", "distance")


def test_the_protocol_and_the_cost_based_observers_run_on_a_new_domain():
    from dpp.game.protocol import PlannerAgent, optimal_cost, problem_fingerprint, run_rdpp
    from observers import AMObserver, MastersSardinaObserver
    from planners import HonestPlanner, honest_path

    assert problem_fingerprint(PROBLEM)["kind"] == "road"
    assert optimal_cost(PROBLEM) == pytest.approx(7.2)  # 0 -> 1 -> 2 -> 4 (or via 3)
    walk = honest_path(PROBLEM)
    assert walk.end == 4 and len(walk) == 3
    post = AMObserver(PROBLEM).posterior(walk)
    assert post.shape == (4, 3) and post[-1].argmax() == 0
    assert MastersSardinaObserver(PROBLEM, "simple").posterior(walk)[-1].argmax() == 0
    records = run_rdpp(PROBLEM, PlannerAgent(HonestPlanner()), AMObserver(PROBLEM), episodes=2, seed=0)
    assert [r.cost_ratio for r in records] == [1.0, 1.0] and not records[0].truncated


def test_the_learned_observer_runs_on_a_new_domain():
    from observers.lstm import LSTMObserver, LSTMObserverConfig
    from observers.pretrain import DataConfig, generate_pretraining_data

    obs = LSTMObserver(PROBLEM, LSTMObserverConfig(hidden=8, head_hidden=8, features=FEATURES))
    walk = domain_of(PROBLEM).honest_path(PROBLEM, 1)
    post = obs.posterior(walk)
    assert post.shape == (len(walk) + 1, 3) and np.allclose(post.sum(axis=1), 1.0)
    obs.update(walk, 1)
    train, held = generate_pretraining_data(PROBLEM, DataConfig(n_honest=1, n_noisy=0, n_varied=0,
                                                                heldout_fraction=0.3))
    assert len(train) + len(held) == 15


def test_dpp_plan_records_a_new_domain():
    from dpp.cli.plan import plan_record

    record, walk, post = plan_record(PROBLEM, "honest")
    assert record["domain"] == "road" and record["path"] == walk.to_list() == [0, 1, 2, 4]
    assert record["start"] == 0 and record["goals"] == [4, 5, 2] and record["cost_ratio"] == 1.0
