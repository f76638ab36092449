"""Cost-based goal recognisers over exact Q-differences: AM's Boltzmann observer and DEAM's variant.

Both accumulate, per goal, the Q-difference divergence of the observed moves,

    Δ_g(σ) = Σ_{(s, a) ∈ σ} Q_g(s, a) − V_g(s)   (≤ 0, 0 when σ is optimal for g),

with V_g(s) = −d_g(s) the negated cost-to-go (``planners.fields``).

* AM (Liu et al.; paper, Preliminaries): P(g | σ) ∝ exp(β Δ_g(σ)) P(g), β = 1, uniform prior.
* DEAM (Lewis & Miller): d̃_g = −(|Δ_g| − min_j |Δ_j|), then P(g | σ) = softmax(d̃ / T), T = 1.
  (Subtracting the minimum does not change a softmax; it matters for numerical range and for the
  prior-free, temperature form DEAM's entropy scores use.)
"""

from __future__ import annotations

import numpy as np

from dpp.domain import domain_of
from dpp.problem import Problem
from dpp.trajectory import Trajectory

from .base import StaticObserverMixin, check_prior, entropy_bits, softmax_rows

__all__ = ["AMObserver", "DEAMObserver", "divergence"]


def divergence(problem: Problem, trajectory: Trajectory) -> np.ndarray:
    """Accumulated Q-difference divergence Δ_g after every prefix, shape (T + 1, G), values ≤ 0.

    Row 0 (start only) is 0; ``-inf`` where a move leaves the region from which g is reachable.

    The Q-differences are the domain's (:meth:`dpp.domain.Domain.q_differences`): on a continuous problem
    (a :class:`~dpp.continuous.PointTrajectory`) those of the geodesic cost-to-go
    (:func:`planners.continuous.q_differences`), whose sum telescopes to ``d_g(p_0) - d_g(p_t) - L_t``
    (``L_t`` the length walked), so only point queries are needed.
    """
    qd = domain_of(problem).q_differences(problem, trajectory)
    out = np.zeros((len(trajectory) + 1, problem.n_goals))
    np.cumsum(-qd, axis=0, out=out[1:])
    return out


class AMObserver(StaticObserverMixin):
    """AM's Q-difference Boltzmann observer.

    Parameters
    ----------
    problem : Problem
        Gives the map and the candidate goals (the true goal index is not used).
    beta : float
        Rationality per typical step (1 / the cost of a step, :meth:`dpp.domain.Domain.step_scale`): per cost
        unit on the grid and in the plane, where a step costs 1 (1 in the reference); on a graph per median
        edge weight, so that ``beta = 1`` means the same on a metre-weighted road network (where 1 per metre
        would make one block's detour certain) and on any rescaling of its weights.
    prior : array-like of shape (G,), optional
        Prior over the goals; uniform by default.

    Examples
    --------
    >>> from dpp.builtin_problems import builtin_problem
    >>> from planners import honest_path
    >>> p = builtin_problem("standard-49")
    >>> post = AMObserver(p).posterior(honest_path(p))
    >>> int(post[-1].argmax()) == p.true_goal
    True
    """

    name = "am"

    def __init__(self, problem: Problem, beta: float = 1.0, prior=None) -> None:
        self.problem = problem
        self.beta = float(beta)
        self.prior = check_prior(prior, problem.n_goals)
        unit = domain_of(problem).step_scale(problem)
        self._beta_per_cost = self.beta if unit == 1.0 else self.beta / unit  # the grid's arithmetic as it was

    def posterior(self, trajectory: Trajectory) -> np.ndarray:
        """P(g | cells 0..i) for every prefix i, shape (T + 1, G)."""
        with np.errstate(invalid="ignore"):
            logits = self._beta_per_cost * divergence(self.problem, trajectory) + np.log(self.prior)
        return softmax_rows(logits)

    def entropy(self, trajectory: Trajectory) -> np.ndarray:
        """Entropy (bits) of the posterior after every prefix, shape (T + 1,)."""
        return entropy_bits(self.posterior(trajectory))


class DEAMObserver(StaticObserverMixin):
    """DEAM's normalised divergence observer (temperature ``temperature``, uniform prior).

    Because every divergence is ≤ 0, ``−(|Δ_g| − min_h |Δ_h|) = Δ_g − max_h Δ_h``, and the softmax of
    that over ``T`` is the softmax of ``Δ / T``: this observer is :class:`AMObserver` with ``β = 1 / T``
    and a uniform prior (equal to rounding, ~1e-16).  At the defaults (T = 1, β = 1) the two are one
    observer, so a "second fixed observer" must be another one.
    """

    name = "deam"

    def __init__(self, problem: Problem, temperature: float = 1.0) -> None:
        self.problem = problem
        self.temperature = float(temperature)
        unit = domain_of(problem).step_scale(problem)
        # per typical step, as AMObserver's beta (the grid's arithmetic as it was)
        self._temperature_cost = self.temperature if unit == 1.0 else self.temperature * unit

    @staticmethod
    def from_divergence(delta: np.ndarray, temperature: float = 1.0) -> np.ndarray:
        """Posterior from divergences Δ (..., G): softmax(−(|Δ| − min |Δ|) / T)."""
        mag = np.abs(delta)
        with np.errstate(invalid="ignore"):
            normalised = -(mag - np.min(mag, axis=-1, keepdims=True))
        return softmax_rows(normalised / temperature)

    def posterior(self, trajectory: Trajectory) -> np.ndarray:
        """P(g | cells 0..i) for every prefix i, shape (T + 1, G)."""
        return self.from_divergence(divergence(self.problem, trajectory), self._temperature_cost)

    def entropy(self, trajectory: Trajectory) -> np.ndarray:
        return entropy_bits(self.posterior(trajectory))
