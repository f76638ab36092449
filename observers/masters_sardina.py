"""Masters & Sardina's cost-difference goal recogniser, in its three forms.

For observations ``O`` = cells ``0..i`` of a trajectory (``s0`` the start, ``n`` = cell ``i``) and a goal
``g`` (P. Masters and S. Sardina, "Deceptive Path-Planning", IJCAI 2017, and "Cost-Based Goal
Recognition in Navigational Domains", JAIR 2019; M. Ramírez and H. Geffner, "Probabilistic Plan
Recognition Using Off-the-Shelf Classical Planners", AAAI 2010):

* ``"minimal"`` (Masters & Sardina): ``Δ_g = optc(n, g) − optc(s0, g)``, only the last observed cell;
* ``"simple"``: ``Δ_g = optc(s0, O, g) − optc(s0, g)``, the cheapest cost through the observations;
* ``"complex"`` (Ramírez & Geffner): ``Δ_g = optc(s0, O, g) − optc(s0, ¬O, g)``.

The likelihood is ``e^{−βΔ} / (1 + e^{−βΔ})`` (β = 0.1), times the prior, normalised over the goals.

Choices made here (the papers leave them open):

* The observations are a contiguous walk, so ``optc(s0, O, g)`` is the cost of the observed prefix plus
  ``optc(n, g)`` (the cheapest path between two adjacent cells is the direct step while the diagonal
  cost is at most 2).
* ``optc(s0, ¬O, g)`` is the cheapest ``s0 → g`` path that never enters the last observed cell ``n``
  (one Dijkstra from ``s0`` per prefix, on the move graph with ``n``'s edges removed; diagonal moves
  beside ``n`` stay legal, as ``n`` is not blocked terrain).  It is ``inf`` when ``n`` is ``g`` itself,
  when ``n`` is the start again, or when ``n`` separates ``s0`` from ``g``; then ``Δ = −∞`` and the
  likelihood is 1.  Row 0 (the start only, nothing observed) has ``Δ = 0`` in every form.
* Δ is rounded to 3 decimals (halves away from zero), as the strategies' ``costdif``: it removes the
  1e-12 float noise of summing 1 and ``diagonal_cost`` in different orders.
* A goal unreachable from the observed cell has ``Δ = +∞`` and likelihood 0; a row where every goal
  has likelihood 0 falls back to the prior.
"""

from __future__ import annotations

import numpy as np

from dpp.domain import domain_of
from dpp.errors import InvalidProblemError
from dpp.problem import Problem
from dpp.trajectory import Trajectory
from planners.masters_sardina import round_half_away, truthful_mask

from .base import StaticObserverMixin, check_prior, entropy_bits

__all__ = ["MastersSardinaObserver", "FORMS", "costdif_rows", "truthful_mask"]

#: The three forms of the cost difference.
FORMS = ("simple", "minimal", "complex")


def costdif_rows(problem: Problem, trajectory: Trajectory, form: str = "simple") -> np.ndarray:
    """The cost difference Δ_g after every prefix, shape (T + 1, G), rounded to 3 decimals.

    Parameters
    ----------
    problem : Problem
    trajectory : Trajectory
        Must start at ``problem.start`` and be legal on its map.
    form : {"simple", "minimal", "complex"}

    Raises
    ------
    InvalidProblemError
        Unknown ``form``.
    InvalidTrajectoryError
        The trajectory is illegal or does not start at the problem's start.
    """
    if form not in FORMS:
        raise InvalidProblemError(f"Masters & Sardina observer form must be one of {FORMS}, got {form!r}")
    return round_half_away(domain_of(problem).cost_differences(problem, trajectory, form), 3)


class MastersSardinaObserver(StaticObserverMixin):
    """Masters & Sardina's cost-difference observer (see the module docstring).

    Parameters
    ----------
    problem : Problem
        The map, start and candidate goals (the true goal index is not used).
    form : {"simple", "minimal", "complex"}
    beta : float
        Rationality per typical step (:meth:`dpp.domain.Domain.step_scale`: per cost unit on the grid and
        in the plane, per median edge weight on a graph), >= 0; 0.1 in the reference.
    prior : array-like of shape (G,), optional
        Prior over the goals; uniform by default.

    Examples
    --------
    >>> from dpp import GridMap, Problem, Trajectory
    >>> p = Problem(GridMap.from_string("....."), (2, 0), [(0, 0), (4, 0)], 0, 1.414)
    >>> post = MastersSardinaObserver(p, "minimal").posterior(Trajectory.from_cells([(2, 0), (3, 0)]))
    >>> post.shape, bool(post[1, 1] > post[1, 0])
    ((2, 2), True)
    """

    def __init__(self, problem: Problem, form: str = "simple", beta: float = 0.1, prior=None) -> None:
        if form not in FORMS:
            raise InvalidProblemError(f"Masters & Sardina observer form must be one of {FORMS}, got {form!r}")
        domain_of(problem).cost_differences(problem, None, form)  # raises where the form does not carry over
        b = float(beta)
        if not np.isfinite(b) or b < 0:
            raise InvalidProblemError(f"beta must be a finite number >= 0, got {beta!r}")
        self.problem = problem
        self.form = form
        self.beta = b
        unit = domain_of(problem).step_scale(problem)
        self._beta_per_cost = b if unit == 1.0 else b / unit  # the grid's arithmetic as it was
        self.prior = check_prior(prior, problem.n_goals)
        self.name = f"ms-{form}"

    def costdif(self, trajectory: Trajectory) -> np.ndarray:
        """Δ_g after every prefix, shape (T + 1, G) (:func:`costdif_rows`)."""
        return costdif_rows(self.problem, trajectory, self.form)

    def posterior(self, trajectory: Trajectory) -> np.ndarray:
        """P(g | cells 0..i) for every prefix i, shape (T + 1, G); rows sum to 1.

        Raises
        ------
        InvalidTrajectoryError
            The trajectory is illegal or does not start at the problem's start.
        """
        delta = self.costdif(trajectory)
        with np.errstate(invalid="ignore", divide="ignore"):
            # log(e^{-βΔ} / (1 + e^{-βΔ})) = -log(1 + e^{βΔ}); Δ = -inf gives 0, Δ = +inf gives -inf.
            scaled = self._beta_per_cost * delta if self.beta > 0 else np.zeros_like(delta)
            z = -np.logaddexp(0.0, scaled) + np.log(self.prior)[None, :]
        m = z.max(axis=1, keepdims=True)
        dead = ~np.isfinite(m[:, 0])
        e = np.exp(z - np.where(np.isfinite(m), m, 0.0))
        e[dead] = self.prior
        return e / e.sum(axis=1, keepdims=True)

    def entropy(self, trajectory: Trajectory) -> np.ndarray:
        """Entropy (bits) of the posterior after every prefix, shape (T + 1,)."""
        return entropy_bits(self.posterior(trajectory))

    def __repr__(self) -> str:
        return f"MastersSardinaObserver(form={self.form!r}, beta={self.beta})"
