"""The three shipped domains, registered here (:func:`dpp.domain.register_domain`) when :mod:`planners`
is imported: :class:`GridDomain` for :class:`dpp.Problem` and :class:`ContinuousDomain` for
:class:`dpp.continuous.ContinuousProblem`, :class:`GraphDomain` for :class:`dpp.graphs.GraphProblem`.

A new domain is one more module beside these two and one more ``register_domain`` line below
(:mod:`dpp.domain` says what it implements).
"""

from dpp.continuous import ContinuousProblem
from dpp.domain import register_domain
from dpp.graphs import GraphProblem
from dpp.problem import Problem

from .continuous import ContinuousDomain
from .graph import GraphDomain
from .grid import GridDomain

__all__ = ["GridDomain", "ContinuousDomain", "GraphDomain"]

register_domain(Problem, GridDomain())
register_domain(ContinuousProblem, ContinuousDomain())
register_domain(GraphProblem, GraphDomain())
