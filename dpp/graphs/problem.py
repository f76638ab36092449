"""Deceptive path planning problems on a weighted graph: :class:`GraphProblem` and :func:`graph_problem`."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Hashable, Sequence

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import breadth_first_order

from ..errors import InvalidProblemError, UnreachableGoalError
from ..problem import GoalSet, check_candidates, require_two_goals
from .graph import RoadGraph
from .trajectory import GraphTrajectory

__all__ = ["GraphProblem", "graph_problem", "is_graph_problem"]


@dataclass(frozen=True, eq=False)
class GraphProblem(GoalSet):
    """A start node, candidate goal nodes and the true goal's index on a :class:`RoadGraph`.

    Positions are node *indices* (``0 .. N - 1``, the graph's node order); :meth:`node_id` gives a
    node's own id.  Build one from a networkx graph with :func:`graph_problem`.

    Raises
    ------
    InvalidProblemError
        Fewer than two goals, a goal listed twice, the start equal to a goal, an index outside the graph.
    UnreachableGoalError
        A goal that no walk from the start reaches.
    """

    graph: RoadGraph
    start: int
    goals: tuple[int, ...]
    true_goal: int = 0
    name: str = ""

    def __post_init__(self) -> None:
        g = self.graph
        if not isinstance(g, RoadGraph):
            raise InvalidProblemError(f"a graph problem needs a RoadGraph, got {type(g).__name__}; use dpp.graph_problem")
        start = int(self.start)
        goals = tuple(int(x) for x in self.goals)
        for what, v in [("start", start)] + [(f"goal {i}", x) for i, x in enumerate(goals)]:
            if not 0 <= v < g.n_nodes:
                raise InvalidProblemError(f"{what} is node index {v}, outside 0..{g.n_nodes - 1} of graph {g.name!r}")
        object.__setattr__(self, "start", start)
        object.__setattr__(self, "goals", goals)
        require_two_goals(goals)
        object.__setattr__(self, "true_goal", check_candidates(start, goals, self.true_goal))
        reach = self.reachable_from(start)
        for i, x in enumerate(goals):
            if not reach[x]:
                raise UnreachableGoalError(
                    f"goal {i} (node {g.plain_id(x)!r}) cannot be reached from the start (node {g.plain_id(start)!r}) on "
                    f"graph {g.name!r} (a one-way street or a separate component); choose goals in the start's component")

    def reachable_from(self, node: int) -> np.ndarray:
        """Which nodes some walk from ``node`` reaches, bool (N,)."""
        g = self.graph
        m = csr_matrix((np.ones(g.n_edges, dtype=np.int8), g.heads, g.indptr), shape=(g.n_nodes, g.n_nodes))
        mask = np.zeros(g.n_nodes, dtype=bool)
        mask[breadth_first_order(m, int(node), directed=True, return_predecessors=False)] = True
        return mask

    def node_id(self, i: int):
        """Node ``i``'s own id in the graph it came from."""
        return self.graph.node_ids[int(i)]

    def trajectory(self, nodes: Sequence[Hashable], info: dict | None = None) -> GraphTrajectory:
        """The walk through the nodes with these own ids, checked edge by edge."""
        return GraphTrajectory.from_nodes(self.graph, nodes, info)

    def walk(self, indices, info: dict | None = None) -> GraphTrajectory:
        """The walk through the node indices ``indices`` on this problem's graph (not checked)."""
        return GraphTrajectory.from_vertices(indices, info, self.graph)

    def with_true_goal(self, index: int) -> "GraphProblem":
        """The same start and goals with goal ``index`` as the true goal."""
        return GraphProblem(self.graph, self.start, self.goals, index, self.name)

    def with_start(self, start: int) -> "GraphProblem":
        """The same goals from another start node (an index)."""
        return GraphProblem(self.graph, start, self.goals, self.true_goal, self.name)

    def __repr__(self) -> str:
        g = self.graph
        return (f"GraphProblem(graph={g.name!r}, start={g.plain_id(self.start)!r}, "
                f"goals={[g.plain_id(x) for x in self.goals]}, true_goal={self.true_goal}"
                + (f", name={self.name!r})" if self.name else ")"))


def is_graph_problem(problem) -> bool:
    """Whether ``problem`` is a :class:`GraphProblem`."""
    return isinstance(problem, GraphProblem)


def graph_problem(G, start: Hashable, goals: Sequence[Hashable], true_goal: int = 0, weight: str = "length",
                  pos: str | None = "pos", name: str | None = None) -> GraphProblem:
    """A deceptive path planning problem on a networkx graph.

    Parameters
    ----------
    G : networkx.Graph, DiGraph, MultiGraph or MultiDiGraph, or RoadGraph
        The road network.  An undirected edge goes both ways; of parallel edges the cheapest is kept
        (with a :class:`~dpp.graphs.graph.GraphWarning` naming it).
    start : node
        The start, a node of ``G`` (its own id).
    goals : sequence of nodes
        The candidate goals (at least two, distinct, none the start).
    true_goal : int
        Index into ``goals`` of the true goal.
    weight : str
        The edge attribute of the cost (osmnx: ``"length"``, metres); a graph where no edge has it is
        unweighted (every edge costs 1).
    pos : str or None
        The node attribute of ``(x, y)`` coordinates (osmnx's ``"x"``/``"y"`` are used when no node has
        it); coordinates are optional, some features and strategies need them.
    name : str, optional
        The problem's name (default ``"<graph name>-<start>"``).

    Returns
    -------
    GraphProblem

    Raises
    ------
    MapFormatError
        A negative, zero or NaN weight, an edge without the weight attribute among weighted ones.
    InvalidProblemError
        An unknown node, a start that is a goal, a goal listed twice, fewer than two goals.
    UnreachableGoalError
        A goal unreachable from the start.

    Examples
    --------
    >>> import networkx as nx
    >>> G = nx.grid_2d_graph(4, 3)
    >>> p = graph_problem(G, (0, 0), [(3, 0), (3, 2)], weight="length")
    >>> p.n_goals, p.graph.n_nodes, p.graph.n_edges
    (2, 12, 34)
    """
    graph = G if isinstance(G, RoadGraph) else RoadGraph.from_networkx(G, weight=weight, pos=pos)
    s = graph.index(start, "the start")
    gs = tuple(graph.index(x, f"goal {i}") for i, x in enumerate(goals))
    return GraphProblem(graph, s, gs, true_goal, name if name is not None else f"{graph.name}-{graph.plain_id(s)}")
