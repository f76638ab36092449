"""Shared helpers of the observers: normalisation, entropy, and the observer interface."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from dpp.errors import InvalidProblemError
from dpp.interfaces import Observer
from dpp.problem import Problem
from dpp.trajectory import Trajectory

__all__ = ["GoalObserver", "FixedObserver", "TIE_RTOL", "softmax_rows", "entropy_bits", "check_prior", "tied_maxima"]

#: Relative tolerance under which two posterior values count as tied.  The planners snap every
#: Q-difference to a multiple of 1e-6 (``planners.kernels.SNAP``), so two goals whose divergences
#: are equal in exact arithmetic (one diagonal detour for one, a straight move plus a 45-degree turn for
#: the other) can differ by a few 1e-6 after a path's worth of sums: posteriors of 0.333145 and
#: 0.333145 + 3e-7.  1e-4 covers up to 200 such snaps; a real difference is larger (the smallest
#: non-zero combination of moves within 400 steps differs by ~1e-3 of a move).
TIE_RTOL = 1e-4


@runtime_checkable
class GoalObserver(Observer, Protocol):
    """What every observer offers (cost-based or learned): the protocol's :class:`dpp.interfaces.Observer`
    on a fixed ``problem``.

    ``posterior(trajectory)`` returns P(G | prefix) after every prefix in one call, shape (T + 1, G):
    row ``i`` is the belief after observing cells ``0..i`` (row 0: the start only).
    ``predict(prefix)`` is the last row.  ``update(trajectory, true_goal)`` learns from a full
    trajectory (a no-op for the static cost-based observers).
    """

    problem: Problem


def softmax_rows(logits: np.ndarray) -> np.ndarray:
    """Row-wise softmax; rows that are all ``-inf`` become uniform."""
    z = np.asarray(logits, dtype=np.float64)
    m = np.max(z, axis=-1, keepdims=True)
    bad = ~np.isfinite(m)
    m = np.where(bad, 0.0, m)
    e = np.exp(z - m)
    e = np.where(np.broadcast_to(bad, e.shape), 1.0, e)
    return e / e.sum(axis=-1, keepdims=True)


def entropy_bits(p: np.ndarray) -> np.ndarray:
    """Shannon entropy in bits along the last axis."""
    p = np.asarray(p, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        terms = np.where(p > 0, p * np.log2(np.where(p > 0, p, 1.0)), 0.0)
    return -terms.sum(axis=-1)


def tied_maxima(rows: np.ndarray, rtol: float = TIE_RTOL) -> np.ndarray:
    """Boolean mask of the entries within ``rtol`` (relative) of their row's maximum.

    Parameters
    ----------
    rows : ndarray, shape (..., G)
        Posteriors (non-negative).
    rtol : float

    Returns
    -------
    ndarray of bool, shape (..., G)
        At least one True per row (the maximum itself).
    """
    rows = np.asarray(rows, dtype=np.float64)
    top = rows.max(axis=-1, keepdims=True)
    return rows >= top - rtol * np.abs(top)


def check_prior(prior, n_goals: int) -> np.ndarray:
    """A validated prior over the goals (uniform when None), shape (G,)."""
    if prior is None:
        return np.full(n_goals, 1.0 / n_goals)
    p = np.asarray(prior, dtype=np.float64)
    if p.shape != (n_goals,) or not np.all(np.isfinite(p)) or np.any(p < 0) or p.sum() <= 0:
        raise InvalidProblemError(f"prior must be {n_goals} non-negative numbers with a positive sum, got {prior!r}")
    return p / p.sum()


class StaticObserverMixin:
    """``predict`` and a no-op ``update`` for observers defined by ``posterior``."""

    def predict(self, prefix: Trajectory) -> np.ndarray:
        return self.posterior(prefix)[-1]

    def update(self, trajectory: Trajectory, true_goal: int) -> None:
        """Cost-based observers do not learn."""
        return None


class FixedObserver:
    """A learned observer held fixed: it predicts as the wrapped observer does and never learns.

    The repeated game fine-tunes a learned observer after every episode (``update``); wrapped, the
    observer keeps its pretrained weights for the whole run.  Against a fixed observer the agent's task is
    ordinary reinforcement learning, so this is where a learner is tested against a fixed observer that
    is not cost-based (issue 14's learning test; the cost-based observers are static already).

    Parameters
    ----------
    observer : observer
        Any observer with ``posterior`` and ``predict`` (typically a pretrained
        :class:`observers.lstm.LSTMObserver`); it is not copied, and nothing calls its ``update``.

    Examples
    --------
    >>> import numpy as np
    >>> class Counting:                      # an observer that counts its updates
    ...     updates = 0
    ...     def posterior(self, t): return np.full((len(t) + 1, 2), 0.5)
    ...     def predict(self, t): return np.full(2, 0.5)
    ...     def update(self, t, g): self.updates += 1
    >>> inner = Counting(); fixed = FixedObserver(inner)
    >>> fixed.update(None, 0); inner.updates
    0
    >>> fixed.predict([]).tolist()
    [0.5, 0.5]
    """

    def __init__(self, observer) -> None:
        if isinstance(observer, FixedObserver):
            observer = observer.observer
        self.observer = observer

    def posterior(self, trajectory) -> np.ndarray:
        return self.observer.posterior(trajectory)

    def predict(self, prefix) -> np.ndarray:
        return self.observer.predict(prefix)

    def posteriors(self, trajectories, **kwargs) -> list[np.ndarray]:
        inner = getattr(self.observer, "posteriors", None)
        if callable(inner):
            return inner(trajectories, **kwargs)
        return [self.observer.posterior(t) for t in trajectories]

    def update(self, trajectory, true_goal: int) -> None:
        """Held fixed: nothing is learned."""
        return None

    @property
    def name(self) -> str:
        return f"{getattr(self.observer, 'name', None) or type(self.observer).__name__} (fixed)"

    def describe(self) -> dict:
        """The run header's record: the wrapped observer's class and settings, and that it is fixed (so a
        run against the fixed observer never resumes as one against the learning one)."""
        out: dict = {"class": "FixedObserver", "observer.class": type(self.observer).__name__}
        config = getattr(self.observer, "config", None)
        if callable(getattr(config, "to_dict", None)):
            out["observer.config"] = config.to_dict()
        return out

    def __getattr__(self, name: str):
        # everything else (problem, n_goals, config, info, ...) is the wrapped observer's
        if name == "observer":  # not yet set (e.g. during unpickling): no recursion
            raise AttributeError(name)
        return getattr(self.observer, name)
