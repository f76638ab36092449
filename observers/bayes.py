"""The online Bayesian cost-based observer (family ``bayes``): AM's Boltzmann recogniser whose rationality
and goal prior are fitted to the routes it has seen, and refitted after every walk fed back.

The cost-based recognisers of the literature (Ramírez & Geffner's, Masters & Sardina's, AM's) model the
agent as Boltzmann-rational with a fixed rationality ``β`` and a fixed (uniform) prior over the goals.
An adversary who watches the same truck for weeks learns two things a fixed recogniser cannot: how
rational the truck's walks really are, and which goal it keeps going to.  This observer is that
adversary with nothing but the cost model: after prefix ``σ_0..i`` of a walk,

    P(g | σ_0..i) = softmax_g( (β / u) · Δ_g(σ_0..i) + log π_g )

with ``Δ_g`` the accumulated Q-difference divergence (:func:`observers.cost_based.divergence`, ≤ 0,
``-inf`` where a move leaves the region from which ``g`` is reachable), ``u`` the domain's step cost
(:meth:`dpp.domain.Domain.step_scale`: 1 on the grid and in the plane, the median edge on a graph, as in
:class:`~observers.cost_based.AMObserver`), ``β > 0`` the rationality and ``π`` the goal prior.  With
``β = 1`` and a uniform ``π`` it *is* AM's observer (the tests check it to rounding).

**Fitting** (maximum a posteriori: projected Newton steps with the exact Hessian, :meth:`BayesObserver.fit`;
scipy's L-BFGS-B reaches the same optimum, 2.5–2.9x slower).  It remembers routes
``r = 1..R`` with goals ``y_r`` and weights ``w_r`` (the pretraining walks weigh 1, every walk fed back
by :meth:`BayesObserver.update` ``feedback_weight``) and minimises, over ``b = log β`` and the logits ``v``
of ``π = softmax(v)``,

    J(b, v) = Σ_r (w_r / n_r) Σ_i −log P(y_r | σ^r_0..i)  −  κ Σ_g log π_g  +  (b − log β_0)² / (2 s²)

(``n_r`` the prefixes of route ``r`` that keep ``y_r`` reachable: each route counts as one observation
whatever its length, as in the loss the network observers are trained on).  The middle term is a
symmetric Dirichlet prior on ``π`` with ``κ = pseudo_count`` extra routes per goal (as ``β → 0``,
``π_g = (W_g + κ) / (W + G κ)``, ``W_g`` the weight of the routes to ``g``: the tests check it); the last a
log-normal prior on ``β`` around ``β_0 = beta_init`` with standard deviation ``s = beta_prior_sd`` in
``log β``, so a handful of routes cannot send ``β`` to a bound.  ``β`` is kept in
``[beta_min, beta_max]``.  Every update refits, warm-started from the current fit (2–4 Newton steps, a
few ms: the objective and its derivatives are one Numba pass over the remembered prefixes' ``Δ`` rows,
which are stored, not recomputed).

In the repeated game the walks fed back all go to the true goal, so ``π_{G*}`` grows with every episode
(the "base-rate" adversary), and deceptive walks (``Δ_{G*}`` far below the other goals') pull ``β`` down,
flattening the likelihood the deception plays on.  Its pretraining recipe (:func:`pretrain_bayes`) fits
``β`` and ``π`` on the training split of the map's non-deceptive walks
(:func:`observers.pretrain.generate_pretraining_data`) and reports held-out accuracy beside AM's.
Works on every domain that has Q-differences (grid, plane, road graph).  Deterministic (nothing random).
"""

from __future__ import annotations

import copy
import math
import os
import time
from dataclasses import asdict, dataclass, fields
from typing import Sequence

import numpy as np
from numba import njit

from dpp.domain import domain_of
from dpp.errors import InvalidProblemError, ObserverFileError, TrainingError
from dpp.fileio import arrays_sha256
from dpp.problem import Problem
from dpp.trajectory import Trajectory

from .base import entropy_bits, softmax_rows
from .cost_based import divergence

__all__ = ["BayesObserverConfig", "BayesObserver", "BayesPretrainReport", "pretrain_bayes", "fit_objective"]

#: Probabilities are floored here before the log of a reported loss.
_FLOOR = 1e-12


@dataclass(frozen=True)
class BayesObserverConfig:
    """The settings of a :class:`BayesObserver` (module docstring for the model and the fit).

    Parameters
    ----------
    pseudo_count : float
        ``κ >= 0``, in routes: the symmetric Dirichlet prior's extra routes per goal (``0``: the maximum
        likelihood prior, which a goal no route went to sends to 0).
    beta_init : float
        ``β_0 > 0`` per step cost: the rationality before any route, and the centre of its prior (1:
        AM's observer).
    beta_prior_sd : float
        ``s > 0``: standard deviation of the normal prior of ``log β`` (``inf``: no prior).
    beta_min, beta_max : float
        The bounds of ``β`` (``0 < beta_min < beta_init < beta_max``).
    feedback_weight : float
        ``w_r > 0`` of every walk fed back by :meth:`BayesObserver.update` (a pretraining walk weighs 1).
    seed : int
        Recorded for the run header and the cache key (the observer draws nothing at random).
    """

    pseudo_count: float = 1.0
    beta_init: float = 1.0
    beta_prior_sd: float = 1.0
    beta_min: float = 1e-3
    beta_max: float = 100.0
    feedback_weight: float = 1.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("pseudo_count", "beta_init", "beta_prior_sd", "beta_min", "beta_max", "feedback_weight"):
            v = getattr(self, name)
            try:
                v = float(v)
            except (TypeError, ValueError):
                raise TrainingError(f"BayesObserverConfig.{name} must be a number, got {getattr(self, name)!r}") from None
            ok = v >= 0 if name == "pseudo_count" else v > 0
            if math.isnan(v) or not ok or (math.isinf(v) and name != "beta_prior_sd"):
                raise TrainingError(f"BayesObserverConfig.{name} must be a {'non-negative' if name == 'pseudo_count' else 'positive'} "
                                    f"finite number{' (or inf)' if name == 'beta_prior_sd' else ''}, got {getattr(self, name)!r}")
            object.__setattr__(self, name, v)
        if not self.beta_min < self.beta_init < self.beta_max:
            raise TrainingError(f"BayesObserverConfig needs beta_min < beta_init < beta_max, got {self.beta_min:g}, "
                                f"{self.beta_init:g}, {self.beta_max:g}")
        object.__setattr__(self, "seed", int(self.seed))

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "BayesObserverConfig":
        unknown = set(d) - {f.name for f in fields(cls)}
        if unknown:
            raise TrainingError(f"unknown BayesObserverConfig fields {sorted(unknown)}")
        return cls(**d)


def fit_objective(theta: np.ndarray, delta: np.ndarray, labels: np.ndarray, row_weights: np.ndarray,
                  config: BayesObserverConfig, scale: float = 1.0, hessian: bool = False):
    """``J(b, v) / scale`` of the module docstring, its gradient, and (``hessian=True``) its Hessian.

    Parameters
    ----------
    theta : ndarray, shape (1 + G,)
        ``[log β, v_1..v_G]`` (``π = softmax(v)``).
    delta : ndarray, shape (P, G)
        ``Δ / u`` of every remembered prefix, stacked (``-inf``: unreachable goal); each row's label is
        finite.
    labels : ndarray of int, shape (P,)
    row_weights : ndarray, shape (P,)
        ``w_r / n_r`` of each prefix's route.
    config : BayesObserverConfig
    scale : float
        Divides the objective and gradient (the optimiser's numerical range; the minimiser is the same).

    hessian : bool
        Also return the Hessian (the fit's Newton steps).

    Returns
    -------
    (float, ndarray of shape (1 + G,)), or with ``hessian`` (float, (1 + G,), (1 + G, 1 + G))
    """
    b, v = float(theta[0]), np.asarray(theta[1:], np.float64)
    beta = math.exp(b)
    log_pi = v - (v.max() + math.log(np.exp(v - v.max()).sum()))
    nll, gz_dz, a, h_x, cq, m = _row_sums(beta, log_pi, delta, labels, row_weights, hessian)
    kappa = config.pseudo_count
    value = nll - kappa * float(log_pi.sum())
    s = config.beta_prior_sd
    b0 = math.log(config.beta_init)
    if math.isfinite(s):
        value += (b - b0) ** 2 / (2.0 * s * s)
    grad_b = beta * gz_dz + ((b - b0) / (s * s) if math.isfinite(s) else 0.0)
    a = a - kappa  # dJ / d log π
    pi = np.exp(log_pi)
    grad_v = a - pi * a.sum()  # d log π / d v = I - 1 π^T
    grad = np.concatenate([[grad_b], grad_v]) / scale
    if not hessian:
        return value / scale, grad
    # d z_i / d b = β Δ_i (so d²z_i / db² = β Δ_i, the second term), d z_i / d v = I - 1 π^T (every row)
    h_bb = h_x + beta * gz_dz + (1.0 / (s * s) if math.isfinite(s) else 0.0)
    jac = np.eye(pi.size) - pi[None, :]  # row g: d log π_g / d v = e_g - π
    h_bv = cq @ jac
    h_vv = jac.T @ m @ jac - a.sum() * (np.diag(pi) - np.outer(pi, pi))  # the last: Σ_g a_g d² log π_g / dv²
    hess = np.zeros((1 + pi.size, 1 + pi.size))
    hess[0, 0], hess[0, 1:], hess[1:, 0], hess[1:, 1:] = h_bb, h_bv, h_bv, h_vv
    return value / scale, grad, hess / scale


@njit(cache=True)
def _row_sums(beta, log_pi, delta, labels, row_weights, hessian):  # pragma: no cover - compiled
    """The sums over remembered prefixes ``i`` (weights ``c_i``) that :func:`fit_objective` is made of, in
    one pass without temporaries: with ``z_i = β Δ_i + log π`` (``-inf`` where ``Δ`` is), ``p_i = softmax(z_i)``,
    ``g_i = c_i (p_i - e_{y_i})`` (``dJ/dz_i``), ``x_i = β Δ_i`` and ``q_i = (diag p_i - p_i p_i^T) x_i``:

    ``Σ -c_i log p_i[y_i]``, ``Σ g_i · Δ_i``, ``Σ g_i`` (G,), and with ``hessian`` ``Σ c_i x_i · q_i``,
    ``Σ c_i q_i`` (G,) and ``Σ c_i (diag p_i - p_i p_i^T)`` (G, G)."""
    n, g = delta.shape
    nll = 0.0
    gz_dz = 0.0
    h_x = 0.0
    a = np.zeros(g)
    cq = np.zeros(g)
    m = np.zeros((g, g))
    p = np.empty(g)
    x = np.empty(g)
    for i in range(n):
        c = row_weights[i]
        y = labels[i]
        zmax = -np.inf
        for k in range(g):
            d = delta[i, k]
            if np.isfinite(d):
                x[k] = beta * d
                p[k] = x[k] + log_pi[k]
                if p[k] > zmax:
                    zmax = p[k]
            else:
                x[k] = 0.0
                p[k] = -np.inf
        tot = 0.0
        for k in range(g):
            p[k] = math.exp(p[k] - zmax)  # exp(-inf) = 0: an unreachable goal
            tot += p[k]
        nll -= c * (beta * delta[i, y] + log_pi[y] - zmax - math.log(tot))
        px = 0.0
        for k in range(g):
            p[k] /= tot
            px += p[k] * x[k]
        for k in range(g):
            gk = c * (p[k] - (1.0 if k == y else 0.0))
            a[k] += gk
            if x[k] != 0.0:
                gz_dz += gk * x[k] / beta
        if hessian:
            for k in range(g):
                qk = p[k] * x[k] - p[k] * px
                h_x += c * x[k] * qk
                cq[k] += c * qk
                cp = c * p[k]
                m[k, k] += cp
                for j in range(g):
                    m[k, j] -= cp * p[j]
    return nll, gz_dz, a, h_x, cq, m


class BayesObserver:
    """The online Bayesian cost-based observer (module docstring): ``posterior(trajectory) -> (T + 1, G)``,
    ``update(trajectory, true_goal)`` remembers the walk and refits ``β`` and ``π``.

    Parameters
    ----------
    problem : Problem
        Any domain with Q-differences (grid, plane, road graph).
    config : BayesObserverConfig, optional

    Attributes
    ----------
    beta : float
        The fitted rationality per step cost (``config.beta_init`` before any fit).
    goal_prior : ndarray, shape (G,)
        The fitted goal prior ``π`` (uniform before any fit).
    n_routes, n_updates : int
        Routes remembered (pretraining and fed back); walks fed back so far.
    info : dict
        Pretraining summary and held-out split (:func:`pretrain_bayes`), saved with the observer.

    Examples
    --------
    >>> from dpp.builtin_problems import builtin_problem
    >>> from planners import honest_path
    >>> p = builtin_problem("standard-49")
    >>> obs = BayesObserver(p)                      # before any route: AM's observer
    >>> route = honest_path(p.with_true_goal(2))
    >>> obs.remember([route] * 5, [2] * 5)          # five routes to goal 2: refit β and π
    >>> int(obs.goal_prior.argmax()), int(obs.predict(route.prefix(3)).argmax())
    (2, 2)
    """

    family = "bayes"
    FAMILIES = ("bayes",)

    def __init__(self, problem: Problem, config: BayesObserverConfig | None = None) -> None:
        self.problem = problem
        self.config = config or BayesObserverConfig()
        if not isinstance(self.config, BayesObserverConfig):
            raise TrainingError(f"BayesObserver takes a BayesObserverConfig, got {type(self.config).__name__}")
        self.name = "bayes"
        self._domain = domain_of(problem)
        self._unit = float(self._domain.step_scale(problem))
        g = problem.n_goals
        self._log_beta = math.log(self.config.beta_init)
        self._logits = np.zeros(g)  # v, π = softmax(v)
        self._rows: list[np.ndarray] = []  # Δ / u of each remembered route, (n_prefixes, G)
        self._labels: list[int] = []
        self._weights: list[float] = []
        self._stack = None  # (routes stacked, (Δ / u, labels, w_r / n_r)): see _stacked
        self._n_pretraining = 0
        self.n_updates = 0
        self.n_fits = 0
        self.info: dict = {}

    # -- the fit -------------------------------------------------------------------------------------
    @property
    def beta(self) -> float:
        return math.exp(self._log_beta)

    @property
    def goal_prior(self) -> np.ndarray:
        v = self._logits - self._logits.max()
        e = np.exp(v)
        return e / e.sum()

    @property
    def n_routes(self) -> int:
        return len(self._rows)

    def _stacked(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every remembered prefix whose route's goal stays reachable: Δ / u (P, G), labels (P,), ``w_r / n_r`` (P,).

        Kept between fits and extended by the routes remembered since (an update stacks one walk, not all)."""
        cache = self._stack
        done = cache[0] if cache else 0
        if cache and done == len(self._rows):
            return cache[1]
        parts = self._stack_routes(done)
        if cache and done:
            parts = tuple(np.concatenate([old, new]) for old, new in zip(cache[1], parts))
        self._stack = (len(self._rows), parts)
        return parts

    def _stack_routes(self, start: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        deltas, labels, weights = [], [], []
        for rows, y, w in zip(self._rows[start:], self._labels[start:], self._weights[start:]):
            keep = np.isfinite(rows[:, y])
            n = int(keep.sum())
            if n:
                deltas.append(rows[keep])
                labels.append(np.full(n, y, np.int64))
                weights.append(np.full(n, w / n))
        if not deltas:
            g = self.problem.n_goals
            return np.zeros((0, g)), np.zeros(0, np.int64), np.zeros(0)
        return np.concatenate(deltas), np.concatenate(labels), np.concatenate(weights)

    def objective(self, theta: np.ndarray | None = None) -> tuple[float, np.ndarray]:
        """``J`` (module docstring) and its gradient at ``theta = [log β, v]`` (default: the current fit)."""
        if theta is None:
            theta = np.concatenate([[self._log_beta], self._logits])
        return fit_objective(np.asarray(theta, np.float64), *self._stacked(), self.config)

    def fit(self) -> dict:
        """Refit ``β`` and ``π`` to the remembered routes: projected Newton steps with a backtracking line
        search (the exact Hessian of :func:`fit_objective`; ``v_1 = 0`` fixes the softmax's free shift;
        ``log β`` kept in its bounds), warm-started from the current fit.  Converged when the gradient
        over the free parameters is below ``1e-10`` per route, or what a Newton step could gain is below
        rounding (or no step lowers ``J`` any more).

        Returns
        -------
        dict
            ``beta``, ``goal_prior``, ``objective`` (``J`` at the optimum), ``iterations``, ``converged``.

        Raises
        ------
        TrainingError
            A non-finite objective (it names the routes' count; report it).
        """
        c = self.config
        delta, labels, weights = self._stacked()
        scale = float(sum(self._weights)) + 1.0
        lo, hi = math.log(c.beta_min), math.log(c.beta_max)
        x = np.concatenate([[min(max(self._log_beta, lo), hi)], self._logits - self._logits[0]])
        free = np.ones(x.size, bool)
        free[1] = False  # v_1 = 0: softmax(v) does not change when a constant is added to v

        def evaluate(point):
            out = fit_objective(point, delta, labels, weights, c, scale, hessian=True)
            if not math.isfinite(out[0]):
                raise TrainingError(f"the Bayesian observer's fit over {self.n_routes} routes gave a non-finite "
                                    f"objective; check the routes (every one must reach its goal)")
            return out

        f, g, h = evaluate(x)
        converged, it = False, 0
        for it in range(1, 101):
            act = free.copy()
            if (x[0] <= lo and g[0] > 0) or (x[0] >= hi and g[0] < 0):
                act[0] = False  # at a bound of β, pushing outwards
            if np.abs(g[act]).max() <= 1e-10:
                converged = True
                break
            ha, ga = h[np.ix_(act, act)], g[act]
            damp = 0.0
            while True:  # Levenberg damping where the Hessian is not positive definite
                try:
                    chol = np.linalg.cholesky(ha + damp * np.eye(ha.shape[0]))
                    break
                except np.linalg.LinAlgError:
                    damp = max(1e-8, 10.0 * damp)
            step = np.zeros_like(x)
            step[act] = -np.linalg.solve(chol.T, np.linalg.solve(chol, ga))
            if -float(ga @ step[act]) <= 1e-15 * max(1.0, abs(f)):
                converged = True  # the Newton decrement: what a step could still gain is below rounding
                break
            t = 1.0
            while True:
                new = x + t * step
                new[0] = min(max(new[0], lo), hi)
                fn, gn, hn = evaluate(new)
                if fn <= f + 1e-4 * float(g @ (new - x)):
                    break
                t *= 0.5
                if t < 1e-6:
                    break
            if t < 1e-6 or f - fn <= 1e-16 * max(1.0, abs(f)):
                converged = fn <= f  # no step lowers J: the optimum to rounding
                if fn < f:
                    x, f, g, h = new, fn, gn, hn
                break
            x, f, g, h = new, fn, gn, hn
        self._log_beta = float(x[0])
        self._logits = x[1:] - float(np.mean(x[1:]))
        self.n_fits += 1
        return {"beta": self.beta, "goal_prior": self.goal_prior.tolist(), "objective": float(f) * scale,
                "iterations": it, "converged": bool(converged)}

    def remember(self, trajectories: Sequence[Trajectory], labels: Sequence[int],
                 weight: float | Sequence[float] = 1.0, refit: bool = True) -> None:
        """Remember routes with their goals (weight ``weight``: one number or one per route), then refit.

        Raises
        ------
        InvalidProblemError
            A label outside ``[0, G - 1]``, a non-positive weight, or a route from which its own goal is
            unreachable.
        InvalidTrajectoryError
            A walk that leaves the map or crosses an obstacle.
        """
        labels = [int(x) for x in labels]
        if len(labels) != len(trajectories):
            raise TrainingError(f"{len(trajectories)} routes but {len(labels)} goal labels")
        bad = sorted({x for x in labels if not 0 <= x < self.problem.n_goals})
        if bad:
            raise InvalidProblemError(f"goal labels must be indices in [0, {self.problem.n_goals - 1}], got {bad}")
        weights = np.broadcast_to(np.asarray(weight, np.float64), (len(labels),))
        if not np.all(np.isfinite(weights) & (weights > 0)):
            raise InvalidProblemError(f"a remembered route's weight must be a positive number, got {weight!r}")
        rows = []
        for t, y in zip(trajectories, labels):
            self._domain.validate(self.problem, t)
            r = divergence(self.problem, t) / self._unit
            if not np.isfinite(r[0, y]):
                raise InvalidProblemError(f"goal {y} is unreachable from the start of a remembered route; the "
                                          f"observer learns from walks that can reach their goal")
            rows.append(r)
        if not rows:
            return
        self._rows.extend(rows)
        self._labels.extend(labels)
        self._weights.extend(float(w) for w in weights)
        if refit:
            self.fit()

    # -- beliefs ---------------------------------------------------------------------------------------
    def posterior(self, trajectory: Trajectory) -> np.ndarray:
        """P(g | σ_0..i) after every prefix ``i``, shape (T + 1, G), float64.

        Raises
        ------
        InvalidTrajectoryError
            A position outside the map or blocked.
        """
        self._domain.validate(self.problem, trajectory)
        with np.errstate(invalid="ignore"):
            logits = (self.beta / self._unit) * divergence(self.problem, trajectory) + np.log(self.goal_prior)
        return softmax_rows(logits)

    def posteriors(self, trajectories: Sequence[Trajectory], **_ignored) -> list[np.ndarray]:
        """:meth:`posterior` of many trajectories."""
        return [self.posterior(t) for t in trajectories]

    def predict(self, prefix: Trajectory) -> np.ndarray:
        """P(G | prefix) after the whole prefix, shape (G,)."""
        return self.posterior(prefix)[-1]

    def entropy(self, trajectory: Trajectory) -> np.ndarray:
        """Entropy (bits) of the posterior after every prefix, shape (T + 1,)."""
        return entropy_bits(self.posterior(trajectory))

    # -- online learning -------------------------------------------------------------------------------
    def update(self, trajectory: Trajectory, true_goal: int) -> float:
        """Remember the walk with its true goal (weight ``config.feedback_weight``) and refit.

        Returns
        -------
        float
            The walk's mean per-prefix negative log-likelihood of ``true_goal`` before the update (nats;
            the LSTM's update returns the same loss).

        Raises
        ------
        InvalidProblemError
            ``true_goal`` out of range.
        """
        g = int(true_goal)
        if not 0 <= g < self.problem.n_goals:
            raise InvalidProblemError(f"true_goal must be an index in [0, {self.problem.n_goals - 1}], got {true_goal!r}")
        loss = float(-np.log(np.maximum(self.posterior(trajectory)[:, g], _FLOOR)).mean())
        self.remember([trajectory], [g], self.config.feedback_weight)
        self.n_updates += 1
        return loss

    def with_config(self, **changes) -> "BayesObserver":
        """A copy (same routes and fit) with other settings (:class:`BayesObserverConfig` fields).

        ``rehearsal_ratio`` is accepted and ignored: it refits on every route it remembers, so it has
        nothing to rehearse (the repeated game passes it to every learned observer).  The fit is kept
        until the next update refits it under the new settings.

        Raises
        ------
        TrainingError
            ``update_lr`` or ``update_steps`` (it takes no gradient steps: it refits to optimality), or
            an unknown field.
        """
        changes = dict(changes)
        changes.pop("rehearsal_ratio", None)
        grads = sorted({"update_lr", "update_steps", "update_optimizer"} & set(changes))
        if grads:
            raise TrainingError(f"the Bayesian observer takes no gradient steps ({', '.join(grads)}); it refits its "
                                f"rationality and goal prior to every walk fed back, with weight feedback_weight")
        new = self.clone()
        new.config = BayesObserverConfig.from_dict({**self.config.to_dict(), **changes})
        return new

    def clone(self) -> "BayesObserver":
        """An independent copy (the problem is shared)."""
        return copy.deepcopy(self, {id(self.problem): self.problem})

    # -- identity by content --------------------------------------------------------------------------
    def _store_arrays(self, start: int = 0, stop: int | None = None) -> dict[str, np.ndarray]:
        rows = self._rows[start:stop]
        g = self.problem.n_goals
        return {
            "rows": np.concatenate(rows).astype(np.float64) if rows else np.zeros((0, g)),
            "lengths": np.asarray([r.shape[0] for r in rows], np.int64),
            "labels": np.asarray(self._labels[start:stop], np.int64),
            "weights": np.asarray(self._weights[start:stop], np.float64),
        }

    def _parameters(self) -> np.ndarray:
        c = self.config
        return np.asarray([c.pseudo_count, c.beta_init, c.beta_prior_sd, c.beta_min, c.beta_max, c.feedback_weight],
                          np.float64)

    def weights_sha256(self) -> str:
        """SHA-256 of what the observer's beliefs and updates are made of now: the fit (``log β``, ``v``),
        the remembered routes' divergence rows, goals and weights, and its settings
        (:func:`dpp.fileio.arrays_sha256`).  Equal hashes, equal posteriors and equal updates."""
        return arrays_sha256({**self._store_arrays(), "parameters": self._parameters(),
                              "fit": np.concatenate([[self._log_beta], self._logits])})

    def pretraining_data_sha256(self) -> str | None:
        """SHA-256 of the pretraining routes' rows and the recorded held-out split; None when it has neither."""
        arrays = {f"train.{k}": v for k, v in self._store_arrays(0, self._n_pretraining).items()} if self._n_pretraining else {}
        held = self.info.get("heldout") if isinstance(self.info, dict) else None
        if held:
            key = next((k for k in held if k not in ("labels", "kinds")), None)
            walks = held.get(key, []) if key else []
            arrays["heldout.points"] = np.concatenate([np.asarray(w, np.float64).reshape(-1) for w in walks]) if walks else np.zeros(0)
            arrays["heldout.lengths"] = np.asarray([len(w) for w in walks], np.int64)
            arrays["heldout.labels"] = np.asarray(held.get("labels", []), np.int64)
        return arrays_sha256(arrays) if arrays else None

    # -- persistence -------------------------------------------------------------------------------------
    def save(self, path: str | os.PathLike) -> None:
        """Write the routes' rows, the fit, the settings and the problem identity to one observer file (the
        network observers' format, family ``bayes``; loads with ``torch.load(weights_only=True)``)."""
        import torch

        from dpp.fileio import torch_save_atomic

        from .lstm_files import fitted_observer_payload

        routes = {k: torch.from_numpy(np.ascontiguousarray(v)) for k, v in self._store_arrays().items()}
        fit = torch.from_numpy(np.concatenate([[self._log_beta], self._logits]))
        torch_save_atomic(fitted_observer_payload(self, routes=routes, fit=fit, n_fits=int(self.n_fits)), path)

    @classmethod
    def load(cls, path: str | os.PathLike, problem: Problem) -> "BayesObserver":
        """Load an observer saved by :meth:`save` for ``problem`` (same map and goals).

        Raises
        ------
        ObserverFileError
            Missing, unreadable or corrupt file, another family, or an observer of another map or goals.
        """
        from .lstm_files import load_fitted_observer

        def restore(obs: "BayesObserver", payload: dict) -> None:
            store = {k: v.numpy() for k, v in payload["routes"].items()}
            lengths = store["lengths"].tolist()
            g = problem.n_goals
            if (sum(lengths) != store["rows"].shape[0] or store["rows"].shape[1:] != (g,)
                    or not len(lengths) == len(store["labels"]) == len(store["weights"])):
                raise ObserverFileError(f"{path}: the remembered routes are inconsistent (corrupt file)")
            cuts = np.cumsum([0] + lengths)
            obs._rows = [store["rows"][a:b].copy() for a, b in zip(cuts[:-1], cuts[1:])]
            obs._labels = [int(x) for x in store["labels"]]
            obs._weights = [float(x) for x in store["weights"]]
            fit = payload["fit"].numpy().astype(np.float64)
            if fit.shape != (1 + g,):
                raise ObserverFileError(f"{path}: the fit has shape {fit.shape}, not ({1 + g},) (corrupt file)")
            obs._log_beta, obs._logits = float(fit[0]), fit[1:].copy()
            obs.n_fits = int(payload.get("n_fits", 0))

        return load_fitted_observer(cls, BayesObserverConfig, path, problem, restore, "Bayesian observer")

    def __repr__(self) -> str:
        prior = ", ".join(f"{x:.3f}" for x in self.goal_prior)
        return (f"BayesObserver(problem={self.problem.name!r}, routes={self.n_routes}, beta={self.beta:.4g}, "
                f"goal_prior=[{prior}], updates={self.n_updates})")


# -- pretraining ---------------------------------------------------------------------------------------
@dataclass
class BayesPretrainReport:
    """What :func:`pretrain_bayes` did.

    Attributes
    ----------
    accuracy : dict
        ``{fraction: {"learned": acc, "cost_based": acc}}`` on the held-out split (cost-based: AM's
        observer, ``β = 1``, uniform prior: where the fit starts).
    fitted : dict
        The fitted ``beta`` and ``goal_prior``.
    heldout_loss, cost_based_heldout_loss : float
        Mean per-prefix NLL (nats) of the held-out goals, fitted and AM's.
    seconds : dict
        ``{"data": s, "training": s}`` (training: the divergences and the fit).
    n_train, n_heldout : int
    """

    accuracy: dict
    fitted: dict
    heldout_loss: float
    cost_based_heldout_loss: float
    seconds: dict
    n_train: int
    n_heldout: int
    cost_observer: str = "am"

    def table(self, title: str = "") -> str:
        from .pretrain import format_accuracy_table

        return format_accuracy_table(self.accuracy, title)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["accuracy"] = {str(f): v for f, v in self.accuracy.items()}
        return d


def _mean_nll(posteriors: Sequence[np.ndarray], labels: np.ndarray) -> float:
    """Mean over walks of the mean per-prefix NLL of the labels (nats)."""
    return float(np.mean([-np.log(np.maximum(p[:, int(y)], _FLOOR)).mean() for p, y in zip(posteriors, labels)]))


def pretrain_bayes(problem: Problem, config: BayesObserverConfig | None = None, data_config=None,
                   data=None) -> tuple[BayesObserver, BayesPretrainReport]:
    """The Bayesian observer's recipe: fit ``β`` and ``π`` (module docstring) on the training split of the
    map's non-deceptive walks; report held-out accuracy and loss beside AM's observer.

    Parameters
    ----------
    problem : Problem
    config : BayesObserverConfig, optional
    data_config : observers.pretrain.DataConfig, optional
        The walks (:func:`observers.pretrain.generate_pretraining_data`; ignored when ``data`` is given).
    data : (TrajectorySet, TrajectorySet), optional
        Ready-made (train, held-out) sets.

    Returns
    -------
    (BayesObserver, BayesPretrainReport)

    Examples
    --------
    >>> from dpp.builtin_problems import builtin_problem
    >>> from observers.pretrain import DataConfig
    >>> obs, report = pretrain_bayes(builtin_problem("standard-49"), data_config=DataConfig(n_honest=2, n_noisy=2, n_varied=2))
    >>> sorted(report.fitted), obs.n_routes == report.n_train
    (['beta', 'goal_prior'], True)
    """
    from .cost_based import AMObserver
    from .pretrain import ACCURACY_FRACTIONS, DataConfig, _cells_record, accuracy_at_fractions, generate_pretraining_data

    t0 = time.perf_counter()
    config = config or BayesObserverConfig()
    given = data is not None
    if data is None:
        data = generate_pretraining_data(problem, data_config)
    train, held = data
    if len(train) == 0 or len(held) == 0:
        raise TrainingError("pretraining needs a non-empty training and held-out split")
    am = AMObserver(problem)
    priors = [am.posterior(t) for t in held.trajectories]
    t_data = time.perf_counter() - t0
    t1 = time.perf_counter()
    obs = BayesObserver(problem, config)
    obs.remember(train.trajectories, train.labels, refit=False)
    obs._n_pretraining = obs.n_routes
    fit = obs.fit()
    t_fit = time.perf_counter() - t1
    labels = np.asarray(held.labels)
    posts = obs.posteriors(held.trajectories)
    acc = accuracy_at_fractions(posts, labels)
    cost = accuracy_at_fractions(priors, labels)
    report = BayesPretrainReport(
        accuracy={f: {"learned": acc[f], "cost_based": cost[f]} for f in ACCURACY_FRACTIONS},
        fitted={"beta": fit["beta"], "goal_prior": fit["goal_prior"]},
        heldout_loss=_mean_nll(posts, labels), cost_based_heldout_loss=_mean_nll(priors, labels),
        seconds={"data": t_data, "training": t_fit}, n_train=len(train), n_heldout=len(held))
    obs.info = {
        "pretrain": report.to_dict(),
        "data_config": None if given else asdict(data_config or DataConfig()),
        "heldout": _cells_record(held),
    }
    return obs, report
