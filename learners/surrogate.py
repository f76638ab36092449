"""The agent's own model of a learned observer: a surrogate, updated like it and calibrated online.

An adversary in repeated deceptive path planning (RDPP) knows the map, the start, the candidate goals,
its own true goal, that the observer is a sequence model pretrained on non-deceptive paths of this map
and fine-tuned on every full trajectory with the true goal (the update operator
``φ^(k+1) = U(φ^(k), τ^(k), G*)`` of the RDPP paper, "Observer's Learning Dynamics"), and the prediction
``P(G | ζ^(k); φ^(k))`` it is told after each episode.  It does not know the observer's weights, its seed
or its exact update hyper-parameters.

:class:`Surrogate` is what such an adversary can build:

* **its own pretrained observer**, trained the way any observer of the map would be (the public
  architecture and pretraining recipe of :mod:`observers.pretrain`), from the agent's *own* seed
  (:func:`surrogate_seed`);
* **a bank of update hypotheses** (:class:`SurrogateConfig`: online learning rates × rehearsal
  ratios), one copy of the pretrained network per hypothesis, every copy updated after every episode
  with the agent's own trajectory and true goal;
* **online calibration against the feedback**: before either model learns from an episode, each
  hypothesis' prediction on the prefix ζ the real observer saw is compared with the prediction
  received.  The residual ``logit P_real(G*|ζ) − logit P_model(G*|ζ)`` feeds exponentially weighted
  logit offsets: one per route walked (``calibrate="route"``, the default: the two networks come from
  different seeds and disagree most on deceptive routes, which neither was pretrained on, and
  differently on each) and one overall, used for routes never walked.  The hypothesis whose
  *calibrated* predictions have the smallest exponentially weighted squared error is the one planned
  against: the offsets absorb the level, so the choice among update settings rests on how well each
  predicts the *changes* the observer's learning makes.  An offset is a monotone map of ``P(G*)`` on
  its route: the observer model supplies the dynamics, the feedback the level.

:class:`SimulatedObserver` is a scratch copy used to look ahead: reset it to the planning hypothesis,
apply simulated updates (the same update operator, the same rehearsal draws for every simulated
branch: common random numbers), score routes, reset again.  Resetting copies tensors into
preallocated ones, which is far cheaper than deep-copying the observer for every branch.

:class:`RouteBatch` holds the features of a fixed set of routes, padded once, and scores all of them in
one forward pass: the expected ``P(G* | ζ)`` over the protocol's prefix fraction ``α ~ U[lo, hi]``
(:func:`prefix_weights`).

**Families.**  The observer model need not be the LSTM: ``SurrogateConfig(family=...)`` pretrains one
of any family of :data:`observers.families.FAMILIES` by that family's own recipe
(:func:`observers.cache.pretrained_observer`), from the agent's seed.  The GRU and the transformer are
network observers with the LSTM's update operator, bank and distillation; the memory observer
(:class:`observers.memory.MemoryObserver`) takes no gradient steps (its update remembers the walk), so
its bank is of feedback weights, it is not distilled, and :class:`SimulatedMemory` simulates it by
copying its memory; it exists on grid problems only, and a memory surrogate elsewhere is refused.
``family="ensemble"`` is :class:`EnsembleSurrogate`: one surrogate per family, the agent planning
against their mixture, weighted online by how well each tracks the predictions fed back (the formula
is in its docstring).

Given the real observer's seed and update settings (:meth:`Surrogate.pretrain` with ``seed`` and a
one-hypothesis bank), the surrogate *is* the real observer: same weights, same updates, same rehearsal
draws, so its predictions on ζ equal the feedback.  The tests check this.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field, replace
from typing import Sequence

import numpy as np
import torch

from dpp.errors import DPPError, InvalidProblemError, TrainingError
from dpp.metrics import prefix_index
from dpp.problem import Problem
from dpp.trajectory import Trajectory
from observers.families import FAMILIES, family_of
from observers.lstm import LSTMObserver

__all__ = [
    "SURROGATE_SPAWN_KEY",
    "CALIBRATIONS",
    "surrogate_seed",
    "prefix_weights",
    "SURROGATE_FAMILIES",
    "ENSEMBLE_FAMILIES",
    "SurrogateConfig",
    "RouteBatch",
    "SimulatedObserver",
    "SimulatedMemory",
    "Surrogate",
    "EnsembleSurrogate",
    "make_surrogate",
    "binary_kl",
]

#: Spawn key of the agent's surrogate seed: ``SeedSequence(agent_seed, spawn_key=(SURROGATE_SPAWN_KEY,))``
#: (the protocol's episode streams use key 0 and the observers pretrained by the CLI key 2, so the
#: surrogate's seed never coincides with the observer's for the same run seed).
SURROGATE_SPAWN_KEY = 7

_LOGIT_CLIP = 1e-6
#: Calibrations of the model's P(G*) against the feedback (SurrogateConfig.calibrate).
CALIBRATIONS = ("route", "overall", "none")
#: What the agent's observer model may be: one observer family (:data:`observers.families.FAMILIES`),
#: pretrained by that family's own recipe, or an ``ensemble`` of several (:class:`EnsembleSurrogate`).
#: The Bayesian cost-based observer (``bayes``) is an adversary only: its update is a refit, which the
#: surrogate's simulated-update machinery (banks of update settings, preallocated resets) does not model.
SURROGATE_FAMILIES: tuple[str, ...] = tuple(f for f in FAMILIES if f != "bayes") + ("ensemble",)
#: The families of the default ensemble: the LSTM, the transformer and the memory (the memory is left out
#: on a graph problem, where it does not exist).  The GRU is left out by time: its online update costs
#: about 4x the LSTM's (docs/observers.md), and with it the ensemble at h = 10 took 3.9x the CPU time of
#: the lone LSTM surrogate against 2.3x without (drl-1, full recipes, 50 episodes against the LSTM;
#: ``quick`` ones on standard-49: 4.9x against 2.8x), while it is the LSTM's recurrent kind.  Name it with
#: ``SurrogateConfig(ensemble_families=...)`` (a method name's ``members=lstm+gru+transformer+memory``).
ENSEMBLE_FAMILIES: tuple[str, ...] = ("lstm", "transformer", "memory")


def surrogate_seed(agent_seed: int) -> int:
    """The seed the agent pretrains its surrogate observer from (its own; not the observer's).

    Examples
    --------
    >>> surrogate_seed(0) == surrogate_seed(0) != surrogate_seed(1)
    True
    """
    ss = np.random.SeedSequence(int(agent_seed), spawn_key=(SURROGATE_SPAWN_KEY,))
    return int(ss.generate_state(1, np.uint32)[0])


def prefix_weights(n_steps: int, prefix_range: tuple[float, float]) -> np.ndarray:
    """Probability of every prefix length when ``α ~ U[lo, hi]`` and the observer sees ``⌊α T⌋`` moves.

    Parameters
    ----------
    n_steps : int
        ``T``, the number of moves of the full trajectory.
    prefix_range : (lo, hi)
        ``0 <= lo <= hi <= 1``; ``lo == hi`` is a point mass at ``⌊lo T⌋``.

    Returns
    -------
    ndarray of float64, shape (T + 1,)
        ``w[k] = P(⌊α T⌋ = k)`` (the floor as :func:`dpp.metrics.prefix_index`); sums to 1.

    Examples
    --------
    >>> prefix_weights(10, (0.4, 0.6)).round(3).tolist()
    [0.0, 0.0, 0.0, 0.0, 0.5, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0]
    """
    lo, hi = (float(v) for v in prefix_range)
    if not 0.0 <= lo <= hi <= 1.0:
        raise DPPError(f"prefix_range must satisfy 0 <= lo <= hi <= 1, got ({lo}, {hi}); e.g. (0.4, 0.6)")
    t = int(n_steps)
    if t < 0:
        raise DPPError(f"n_steps must be >= 0, got {n_steps}")
    w = np.zeros(t + 1)
    if t == 0:
        w[0] = 1.0
        return w
    if hi - lo < 1e-12:
        w[prefix_index(t, lo)] = 1.0
        return w
    # prefix_index floors α T + 1e-9: k is observed for α in [(k - 1e-9) / T, (k + 1 - 1e-9) / T)
    k = np.arange(t + 1, dtype=np.float64)
    a = np.maximum(lo, (k - 1e-9) / t)
    b = np.minimum(hi, (k + 1 - 1e-9) / t)
    w = np.clip(b - a, 0.0, None)
    w[w < 1e-8 * (hi - lo)] = 0.0  # lengths of ~1e-10 left by the 1e-9 guard: measure-zero events
    return w / w.sum()


@dataclass(frozen=True)
class SurrogateConfig:
    """What the agent assumes about the observer's online update, and how it calibrates.

    Parameters
    ----------
    update_lrs : tuple of float
        Candidate online learning rates (a log grid around Adam's customary 1e-3).
    rehearsal_ratios : tuple of float
        Candidate numbers of pretraining paths mixed into every online update (0: none).  The bank is
        the product ``update_lrs × rehearsal_ratios``.
    update_steps : int
        Gradient steps per online update assumed (1: one step per episode).
    update_optimizer : {"adam", "sgd"}
        The optimiser assumed for the online update.
    error_decay : float
        Weight of the past in the exponentially weighted squared tracking error of each hypothesis
        (and in the logit offset), in [0, 1).
    distill_lr : float
        Learning rate of a distillation step per episode (0: none): every hypothesis takes one Adam
        step on the cross-entropy between the predictions received and its own on the last
        ``distill_buffer`` prefixes ζ, before it learns the episode like the observer.  It pulls the
        model towards the real observer on the routes the agent walks (the ones that matter), which
        the logit offsets alone cannot do for the *changes* the observer's learning makes.
    distill_buffer : int
        Feedback pairs ``(ζ, P_real(·|ζ))`` kept for distillation (the most recent).
    calibrate : {"route", "overall", "none"}
        Logit offsets on the model's ``P(G*)`` (module docstring): per route walked before (others get
        the overall one), one overall offset, or none.
    quick : bool
        Pretrain the small observer of :func:`observers.cache.observer_configs` (tests, smoke runs).
    family : str
        The observer family assumed (:data:`SURROGATE_FAMILIES`): ``lstm`` (the default, the paper's),
        ``gru``, ``transformer`` or ``memory``, each pretrained by its own recipe
        (:func:`observers.cache.pretrained_observer`), or ``ensemble`` (:class:`EnsembleSurrogate`).
    feedback_weights : tuple of float
        The memory family's bank in place of the learning rates: candidate weights of a walk fed back
        (:class:`observers.memory.MemoryObserverConfig` ``feedback_weight``; the memory takes no
        gradient steps, so ``update_lrs``, ``rehearsal_ratios`` and distillation do not apply to it).
    ensemble_families : tuple of str
        The members of an ``ensemble`` (network families and ``memory``; at least one).
    ensemble_lr : float
        ``η`` of the ensemble's exponentiated weights (:class:`EnsembleSurrogate`), > 0.
    """

    update_lrs: tuple[float, ...] = (3e-4, 1e-3, 3e-3)
    rehearsal_ratios: tuple[float, ...] = (2.0,)
    update_steps: int = 1
    update_optimizer: str = "adam"
    error_decay: float = 0.9
    calibrate: str = "route"
    distill_lr: float = 3e-3
    distill_buffer: int = 16
    quick: bool = False
    family: str = "lstm"
    feedback_weights: tuple[float, ...] = (0.5, 1.0, 2.0)
    ensemble_families: tuple[str, ...] = ENSEMBLE_FAMILIES
    ensemble_lr: float = 2.0

    def __post_init__(self) -> None:
        if self.family not in SURROGATE_FAMILIES:
            raise TrainingError(f"unknown surrogate family {self.family!r}; choose one of {', '.join(SURROGATE_FAMILIES)}")
        object.__setattr__(self, "feedback_weights", tuple(float(v) for v in self.feedback_weights))
        if not self.feedback_weights or any(not (math.isfinite(v) and v > 0) for v in self.feedback_weights):
            raise TrainingError(f"SurrogateConfig.feedback_weights must be positive numbers, got {self.feedback_weights}")
        object.__setattr__(self, "ensemble_families", tuple(str(f) for f in self.ensemble_families))
        bad = [f for f in self.ensemble_families if f not in SURROGATE_FAMILIES[:-1]]
        if not self.ensemble_families or bad or len(set(self.ensemble_families)) != len(self.ensemble_families):
            raise TrainingError(f"SurrogateConfig.ensemble_families must be distinct observer families "
                                f"({', '.join(SURROGATE_FAMILIES[:-1])}), got {list(self.ensemble_families)}")
        if not (math.isfinite(float(self.ensemble_lr)) and float(self.ensemble_lr) > 0):
            raise TrainingError(f"SurrogateConfig.ensemble_lr must be a positive number, got {self.ensemble_lr!r}")
        object.__setattr__(self, "update_lrs", tuple(float(v) for v in self.update_lrs))
        object.__setattr__(self, "rehearsal_ratios", tuple(float(v) for v in self.rehearsal_ratios))
        if not self.update_lrs or any(not (math.isfinite(v) and v > 0) for v in self.update_lrs):
            raise TrainingError(f"SurrogateConfig.update_lrs must be positive numbers, got {self.update_lrs}")
        if not self.rehearsal_ratios or any(not (math.isfinite(v) and v >= 0) for v in self.rehearsal_ratios):
            raise TrainingError(f"SurrogateConfig.rehearsal_ratios must be numbers >= 0, got {self.rehearsal_ratios}")
        if int(self.update_steps) != self.update_steps or self.update_steps < 1:
            raise TrainingError(f"SurrogateConfig.update_steps must be a positive integer, got {self.update_steps}")
        if self.update_optimizer not in ("adam", "sgd"):
            raise TrainingError(f"SurrogateConfig.update_optimizer must be 'adam' or 'sgd', got {self.update_optimizer!r}")
        if not (math.isfinite(float(self.distill_lr)) and self.distill_lr >= 0):
            raise TrainingError(f"SurrogateConfig.distill_lr must be a number >= 0, got {self.distill_lr}")
        if int(self.distill_buffer) != self.distill_buffer or self.distill_buffer < 1:
            raise TrainingError(f"SurrogateConfig.distill_buffer must be a positive integer, got {self.distill_buffer}")
        if self.calibrate not in CALIBRATIONS:
            raise TrainingError(f"SurrogateConfig.calibrate must be one of {', '.join(CALIBRATIONS)}, got {self.calibrate!r}")
        if not 0.0 <= float(self.error_decay) < 1.0:
            raise TrainingError(f"SurrogateConfig.error_decay must be in [0, 1), got {self.error_decay}")

    def hypotheses(self) -> list[dict]:
        """The bank of online-update settings, as the observer's ``with_config`` keyword arguments
        (the memory's: its feedback weights; a network's: learning rates × rehearsal ratios)."""
        if self.family == "memory":
            return [{"feedback_weight": w} for w in self.feedback_weights]
        return [{"update_lr": lr, "rehearsal_ratio": r, "update_steps": int(self.update_steps),
                 "update_optimizer": self.update_optimizer}
                for r in self.rehearsal_ratios for lr in self.update_lrs]

    def to_dict(self) -> dict:
        return {"update_lrs": list(self.update_lrs), "rehearsal_ratios": list(self.rehearsal_ratios),
                "update_steps": int(self.update_steps), "update_optimizer": self.update_optimizer,
                "error_decay": float(self.error_decay), "calibrate": self.calibrate,
                "distill_lr": float(self.distill_lr), "distill_buffer": int(self.distill_buffer),
                "quick": bool(self.quick), **self._family_entries()}

    def _family_entries(self) -> dict:
        """The family settings in :meth:`to_dict`; none for the LSTM (its record is the one from before)."""
        if self.family == "lstm":
            return {}
        out: dict = {"family": self.family}
        if self.family == "ensemble":
            out.update(ensemble_families=list(self.ensemble_families), ensemble_lr=float(self.ensemble_lr))
        if self.family == "memory" or (self.family == "ensemble" and "memory" in self.ensemble_families):
            out["feedback_weights"] = list(self.feedback_weights)
        return out


class RouteBatch:
    """A fixed set of routes, featurised and padded once, scored in one forward pass.

    Only the rows a prefix of fraction ``α <= hi`` can show are kept (``⌊hi T⌋ + 1`` per route):
    row ``i`` of the observer's output depends on cells ``0..i`` only.

    A memory observer (which has no features) scores the routes by its own ``posterior``; a network
    observer whose feature groups differ from the batch's gets its own features, computed once.

    Parameters
    ----------
    observer : LSTMObserver or MemoryObserver
        Any observer of the problem (a network's feature settings are used; its weights are not).
    routes : sequence of Trajectory
        Non-empty.
    goal : int
        The goal whose probability is scored (the agent's true goal).
    prefix_range : (lo, hi)
        The protocol's range of α.

    Attributes
    ----------
    weights : torch.Tensor, shape (N, L)
        ``P(⌊α T_n⌋ = i)`` for route ``n`` (:func:`prefix_weights`), zero on padding.
    """

    def __init__(self, observer: LSTMObserver, routes: Sequence[Trajectory], goal: int,
                 prefix_range: tuple[float, float] = (0.4, 0.6)) -> None:
        if len(routes) == 0:
            raise DPPError("a RouteBatch needs at least one route")
        if not 0 <= int(goal) < observer.problem.n_goals:
            raise InvalidProblemError(f"goal must be an index in [0, {observer.problem.n_goals - 1}], got {goal!r}")
        self.goal = int(goal)
        self.prefix_range = (float(prefix_range[0]), float(prefix_range[1]))
        self.routes = list(routes)
        self.keys = [_key(r) for r in self.routes]
        weights = []
        for r in self.routes:
            w = prefix_weights(len(r), self.prefix_range)
            weights.append(w[: int(np.flatnonzero(w)[-1]) + 1])
        n = max(w.shape[0] for w in weights)
        w_all = np.zeros((len(weights), n))
        for i, w in enumerate(weights):
            w_all[i, : w.shape[0]] = w
        self.weights = torch.from_numpy(w_all)
        self.feature_key = _feature_key(observer)
        self.step = self.goal_features = None  # (N, L, F) and (N, L, G, 5): a network observer's features
        self._other: dict = {}  # features of other feature settings, feature key -> (step, goal)
        if self.feature_key is not None:
            self.step, self.goal_features = self._featurise(observer)

    def _featurise(self, observer) -> tuple[torch.Tensor, torch.Tensor]:
        """The padded features of every route under ``observer``'s feature settings, (N, L, F), (N, L, G, 5)."""
        n = self.weights.shape[1]
        # rows a prefix can show: up to the last of positive weight (the rest stays zero padding)
        keeps = (self.weights > 0).cumsum(dim=1).argmax(dim=1) + 1
        step = goal_f = None
        for i, r in enumerate(self.routes):
            s, g = observer.features(r)
            if step is None:
                step = torch.zeros((len(self.routes), n, s.shape[1]), dtype=torch.float32)
                goal_f = torch.zeros((len(self.routes), n) + g.shape[1:], dtype=torch.float32)
            keep = int(keeps[i])
            step[i, :keep] = torch.from_numpy(s[:keep])
            goal_f[i, :keep] = torch.from_numpy(g[:keep])
        return step, goal_f

    def features_for(self, observer) -> tuple[torch.Tensor, torch.Tensor]:
        """The batch's padded features under a network ``observer``'s feature settings."""
        key = _feature_key(observer)
        if key == self.feature_key:
            return self.step, self.goal_features
        if key not in self._other:
            self._other[key] = self._featurise(observer)
        return self._other[key]

    def __len__(self) -> int:
        return len(self.routes)

    def subset(self, index: Sequence[int]) -> "RouteBatch":
        """The same batch restricted to routes ``index`` (shares no tensors with this one)."""
        idx = torch.as_tensor(np.asarray(index, dtype=np.int64))
        out = object.__new__(RouteBatch)
        out.goal, out.prefix_range = self.goal, self.prefix_range
        out.routes = [self.routes[int(i)] for i in idx]
        out.keys = [self.keys[int(i)] for i in idx]
        out.feature_key, out._other = self.feature_key, {}
        out.step = None if self.step is None else self.step[idx].clone()
        out.goal_features = None if self.goal_features is None else self.goal_features[idx].clone()
        out.weights = self.weights[idx].clone()
        return out

    @staticmethod
    def concat(batches: Sequence["RouteBatch"]) -> "RouteBatch":
        """One batch of the routes of several (same goal and prefix range), re-padded."""
        if not batches or any(b.goal != batches[0].goal or b.prefix_range != batches[0].prefix_range
                              or b.feature_key != batches[0].feature_key for b in batches):
            raise DPPError("RouteBatch.concat needs at least one batch, all for the same goal, prefix range and "
                           "observer features")
        n = max(b.step.shape[1] for b in batches)

        def pad(t: torch.Tensor) -> torch.Tensor:
            extra = n - t.shape[1]
            if extra == 0:
                return t
            return torch.cat([t, torch.zeros((t.shape[0], extra) + tuple(t.shape[2:]), dtype=t.dtype)], dim=1)

        out = object.__new__(RouteBatch)
        out.goal, out.prefix_range = batches[0].goal, batches[0].prefix_range
        out.routes = [r for b in batches for r in b.routes]
        out.keys = [k for b in batches for k in b.keys]
        out.feature_key, out._other = batches[0].feature_key, {}
        out.step = out.goal_features = None
        if out.feature_key is not None:
            out.step = torch.cat([pad(b.step) for b in batches])
            out.goal_features = torch.cat([pad(b.goal_features) for b in batches])
        out.weights = torch.cat([pad(b.weights) for b in batches])
        return out

    def expected_p_true(self, net, offset: float | np.ndarray = 0.0) -> np.ndarray:
        """``E_α[P(goal | ζ)]`` of every route under ``net``, shape (N,), float64.

        ``net`` is a network (the batch's features go in), a network observer (its own features), or
        an observer without a network (the memory: its ``posterior`` of every route).  ``offset`` (a
        number, or one per route) is added to the goal's logit against the others (a calibration), i.e.
        ``P' = σ(logit P + offset)`` row by row, before averaging over α.
        """
        if isinstance(net, torch.nn.Module):
            with torch.inference_mode():
                logits = net(self.step, self.goal_features).double()
            p = torch.softmax(logits, dim=-1)[..., self.goal]
        elif isinstance(getattr(net, "net", None), torch.nn.Module):
            step, goal_f = self.features_for(net)
            with torch.inference_mode():
                logits = net.net(step, goal_f).double()
            p = torch.softmax(logits, dim=-1)[..., self.goal]
        else:  # an observer without a network: its posterior of every route, padded like the features
            n = self.weights.shape[1]
            p = torch.zeros(self.weights.shape, dtype=torch.float64)
            for i, r in enumerate(self.routes):
                post = np.asarray(net.posterior(r)[:n, self.goal], dtype=np.float64)
                p[i, : post.shape[0]] = torch.from_numpy(post)
        off = np.asarray(offset, dtype=np.float64)
        if np.any(off != 0):
            p = _shift(p, torch.from_numpy(off.reshape(-1, 1)) if off.ndim else float(off))
        return (p * self.weights).sum(dim=1).numpy()


def _feature_key(observer):
    """What a network observer's features depend on (its feature groups); None for the memory."""
    if not callable(getattr(observer, "features", None)):
        return None
    return tuple(getattr(observer.config, "features", ()))


def _shift(p, offset):
    """``σ(logit p + offset)`` for a tensor or array of probabilities (``offset`` broadcasts)."""
    if isinstance(p, torch.Tensor):
        q = p.clamp(_LOGIT_CLIP, 1 - _LOGIT_CLIP)
        return torch.sigmoid(torch.log(q) - torch.log1p(-q) + offset)
    q = np.clip(p, _LOGIT_CLIP, 1 - _LOGIT_CLIP)
    return 1.0 / (1.0 + np.exp(-(np.log(q) - np.log1p(-q) + offset)))


def _key(trajectory: Trajectory) -> bytes:
    """A route's identity for its calibration offset: its cells (a graph walk's nodes)."""
    cells = getattr(trajectory, "cells", None)
    return np.ascontiguousarray(trajectory.vertices if cells is None else cells, dtype=np.int64).tobytes()


def _logit(p: float) -> float:
    q = min(max(float(p), _LOGIT_CLIP), 1 - _LOGIT_CLIP)
    return math.log(q) - math.log1p(-q)


class SimulatedObserver:
    """A scratch copy of an :class:`LSTMObserver` for simulated futures (reset cheaply, then update).

    Parameters
    ----------
    template : LSTMObserver
        Copied once (architecture, rehearsal store, update settings).

    Examples
    --------
    ``sim.reset(obs); sim.update(route, g); batch.expected_p_true(sim.net)`` scores routes against
    ``U(φ, route, g)`` while ``obs`` stays as it is.
    """

    def __init__(self, template: LSTMObserver) -> None:
        self.observer = template.clone()
        self._params = list(self.observer.net.parameters())

    @property
    def net(self) -> torch.nn.Module:
        return self.observer.net

    def reset(self, source: LSTMObserver) -> "SimulatedObserver":
        """Make this copy equal to ``source``: weights, optimiser state, rehearsal sampler, settings."""
        dst = self.observer
        if source.config != dst.config:
            dst.config = source.config
            dst.optimizer = dst._make_optimizer()
        src_params = list(source.net.parameters())
        with torch.no_grad():
            for p_dst, p_src in zip(self._params, src_params):
                p_dst.copy_(p_src)
        opt_state = dst.optimizer.state
        opt_state.clear()
        for p_dst, p_src in zip(self._params, src_params):
            st = source.optimizer.state.get(p_src)
            if st:
                opt_state[p_dst] = {k: (v.clone() if isinstance(v, torch.Tensor) else v) for k, v in st.items()}
        dst._rng.bit_generator.state = source._rng.bit_generator.state
        dst.n_updates = source.n_updates
        return self

    def update(self, trajectory: Trajectory, true_goal: int) -> None:
        """The observer's update operator on the scratch copy (:meth:`LSTMObserver.update`)."""
        self.observer.update(trajectory, true_goal)

    def expected(self, batch: "RouteBatch", offset: float | np.ndarray = 0.0) -> np.ndarray:
        """:meth:`RouteBatch.expected_p_true` of ``batch`` under the scratch copy, shape (N,)."""
        return batch.expected_p_true(self.net, offset)


class SimulatedMemory:
    """The scratch copy of a memory observer (:class:`observers.memory.MemoryObserver`) for simulated
    futures: :meth:`reset` copies the source (its remembered routes), :meth:`update` remembers a walk.

    The memory draws nothing at random, so the simulated update is the real operator exactly.
    """

    def __init__(self, template) -> None:
        self.observer = template.clone()

    def reset(self, source) -> "SimulatedMemory":
        """Make this copy equal to ``source`` (its memory, parameters and update count)."""
        self.observer = source.clone()
        return self

    def update(self, trajectory: Trajectory, true_goal: int) -> None:
        """Remember the walk (:meth:`observers.memory.MemoryObserver.update`)."""
        self.observer.update(trajectory, true_goal)

    def expected(self, batch: "RouteBatch", offset: float | np.ndarray = 0.0) -> np.ndarray:
        """:meth:`RouteBatch.expected_p_true` of ``batch`` under the scratch copy, shape (N,)."""
        return batch.expected_p_true(self.observer, offset)


@dataclass
class _Offset:
    """Exponentially weighted mean of logit residuals (bias-corrected: the weights are normalised)."""

    num: float = 0.0
    weight: float = 0.0

    def add(self, residual: float, decay: float) -> None:
        self.num = decay * self.num + residual
        self.weight = decay * self.weight + 1.0

    @property
    def value(self) -> float:
        return self.num / self.weight if self.weight else 0.0


@dataclass
class _Hypothesis:
    settings: dict
    observer: LSTMObserver
    sq_error: float = 0.0     # exponentially weighted squared error of the calibrated P(G*|ζ)
    overall: _Offset = field(default_factory=_Offset)
    routes: dict = field(default_factory=dict)  # route key (cells bytes) -> _Offset
    history: list = field(default_factory=list)
    distill_opt: object = None

    def offset_for(self, key: bytes, mode: str) -> float:
        if mode == "none":
            return 0.0
        if mode == "route" and key in self.routes:
            return self.routes[key].value
        return self.overall.value


class Surrogate:
    """The agent's model of the learned observer (module docstring).

    Build it with :meth:`pretrain` (the agent's use) or from an observer you already have
    (``Surrogate(observer, config)``: every hypothesis starts from a copy of ``observer``).

    Parameters
    ----------
    observer : LSTMObserver or MemoryObserver
        The pretrained starting point (not modified; each hypothesis gets its own copy), of any family
        (:data:`observers.families.FAMILIES`: the LSTM, the GRU and the transformer are network
        observers with one update operator; the memory observer's update remembers the walk, so its
        bank is of feedback weights and it is not distilled).  ``config.family`` is set to its family.
    config : SurrogateConfig, optional
    hypotheses : list of dict, optional
        Online-update settings of the bank (default ``config.hypotheses()``), e.g.
        ``[{"update_lr": 1e-3, "rehearsal_ratio": 4}]``.

    Attributes
    ----------
    records : list of dict
        One entry per observed episode: ``p_real`` (the feedback's ``P(G*|ζ)``), ``p_model`` (the
        planning hypothesis' raw prediction on ζ), ``p_calibrated`` (with its logit offset), and
        ``hypothesis`` (the index planned against in that episode).
    """

    def __init__(self, observer: LSTMObserver, config: SurrogateConfig | None = None,
                 hypotheses: list[dict] | None = None) -> None:
        family = family_of(observer)
        if family not in SURROGATE_FAMILIES[:-1] or not callable(getattr(observer, "with_config", None)) or \
                not callable(getattr(observer, "clone", None)):
            raise TrainingError(f"a Surrogate starts from a pretrained learned observer of one of the families "
                                f"{', '.join(SURROGATE_FAMILIES[:-1])} (it simulates its update), got "
                                f"{type(observer).__name__}")
        self.config = config or SurrogateConfig()
        if self.config.family != family:
            self.config = replace(self.config, family=family)
        self.family = family
        settings = list(hypotheses) if hypotheses is not None else self.config.hypotheses()
        if not settings:
            raise TrainingError("a Surrogate needs at least one update hypothesis")
        self.problem = observer.problem
        self.seed = int(observer.config.seed)
        self.hypotheses = [_Hypothesis(dict(s), observer.with_config(**s)) for s in settings]
        self.best = 0
        self.records: list[dict] = []
        self._sims: dict[int, SimulatedObserver] = {}
        self._feedback: list[tuple[tuple[np.ndarray, np.ndarray], np.ndarray]] = []  # (ζ features, P_real)

    @classmethod
    def pretrain(cls, problem: Problem, seed: int, config: SurrogateConfig | None = None,
                 hypotheses: list[dict] | None = None, cache_dir: str | os.PathLike | None = None,
                 use_cache: bool = True, progress: bool = False) -> "Surrogate":
        """Pretrain (or load from the observer cache) an observer of ``problem``'s map from ``seed``.

        Uses the public recipe of :func:`observers.cache.pretrained_observer` (default architecture,
        non-deceptive data of the map); the agent passes its own seed (:func:`surrogate_seed`).
        ``progress``: a tqdm bar on stderr over the pretraining epochs (nothing when it is cached).
        """
        from observers.cache import pretrained_observer

        config = config or SurrogateConfig()
        if config.family == "ensemble":
            raise TrainingError("Surrogate.pretrain builds one family's model; an ensemble is EnsembleSurrogate.pretrain "
                                "(or make_surrogate)")
        _check_domain(problem, config.family)
        kw = {} if config.family == "lstm" else {"family": config.family}
        with torch.random.fork_rng(devices=[]):  # leave the caller's torch stream alone
            obs, _ = pretrained_observer(problem, int(seed), quick=config.quick, cache_dir=cache_dir,
                                         use_cache=use_cache, progress=progress,
                                         progress_desc="anticipating agent: pretraining its observer model", **kw)
        return cls(obs, config, hypotheses)

    # -- the planning hypothesis -----------------------------------------------------------------
    @property
    def observer(self) -> LSTMObserver:
        """The hypothesis planned against (smallest weighted tracking error so far)."""
        return self.hypotheses[self.best].observer

    @property
    def offset(self) -> float:
        """The overall logit offset on ``P(G*)`` of the planning hypothesis (0 when calibration is off)."""
        if self.config.calibrate == "none":
            return 0.0
        return self.hypotheses[self.best].overall.value

    def offsets(self, batch: "RouteBatch") -> np.ndarray:
        """The planning hypothesis' logit offset of every route of ``batch``, shape (N,).

        With ``calibrate="route"`` a route walked before has the offset of its own residuals; any other
        route the overall one.
        """
        h, mode = self.hypotheses[self.best], self.config.calibrate
        return np.array([h.offset_for(k, mode) for k in batch.keys])

    def settings(self) -> dict:
        """The planning hypothesis' update settings."""
        return dict(self.hypotheses[self.best].settings)

    def simulator(self) -> SimulatedObserver | SimulatedMemory:
        """A scratch copy reset to the planning hypothesis (reused across calls)."""
        sim = self._sims.get(self.best)
        if sim is None:
            kind = SimulatedMemory if self.family == "memory" else SimulatedObserver
            sim = self._sims[self.best] = kind(self.observer)
        return sim.reset(self.observer)

    def expected(self, batch: "RouteBatch", offset: float | np.ndarray = 0.0) -> np.ndarray:
        """``E_α[P(G* | ζ)]`` of every route of ``batch`` under the planning hypothesis, with ``offset``
        (:meth:`offsets`), shape (N,)."""
        h = self.observer
        return batch.expected_p_true(h if self.family == "memory" else h.net, offset)

    def feedback_info(self, rec: dict) -> dict:
        """What the agent writes into the walk's info after :meth:`observe` returned ``rec``: the
        prediction on ζ before the update (raw and calibrated) and the planning hypothesis' settings."""
        h = self.hypotheses[rec["hypothesis"]].settings
        info = {"surrogate_p_true": rec["p_model"], "surrogate_p_calibrated": rec["p_calibrated"]}
        if self.family == "memory":
            info["surrogate_feedback_weight"] = float(h["feedback_weight"])
        else:
            info.update(surrogate_update_lr=float(h["update_lr"]), surrogate_rehearsal=float(h["rehearsal_ratio"]))
        return info

    # -- learning from an episode ----------------------------------------------------------------
    def observe(self, trajectory: Trajectory, prefix_steps: int, prediction: np.ndarray, true_goal: int) -> dict:
        """Calibrate against the feedback of one episode, then update every hypothesis like the observer.

        For every hypothesis: its calibrated prediction on ζ (made before this feedback) is scored
        against the feedback, its residual ``logit P_real(G*|ζ) − logit P_model(G*|ζ)`` joins its overall
        and this route's offsets, and then it is updated with ``(τ, G*)``.  The next episode plans
        against the hypothesis with the smallest exponentially weighted squared error.

        Parameters
        ----------
        trajectory : Trajectory
            The agent's full trajectory τ.
        prefix_steps : int
            ``⌊α T⌋``, the moves the real observer saw.
        prediction : ndarray, shape (G,)
            The real observer's ``P(G | ζ)`` (the protocol's feedback).
        true_goal : int

        Returns
        -------
        dict
            This episode's entry of :attr:`records`.
        """
        g = int(true_goal)
        p_real = float(np.asarray(prediction, dtype=np.float64)[g])
        d, mode = float(self.config.error_decay), self.config.calibrate
        key = _key(trajectory)
        best_before = self.best
        rec = {"p_real": p_real, "hypothesis": best_before}
        for i, h in enumerate(self.hypotheses):
            p = float(h.observer.posterior(trajectory)[int(prefix_steps), g])
            off = h.offset_for(key, mode)
            p_cal = float(_shift(np.array(p), off)) if off else p
            if i == best_before:
                rec["p_model"], rec["p_calibrated"] = p, p_cal
            h.sq_error = d * h.sq_error + (p_cal - p_real) ** 2
            residual = _logit(p_real) - _logit(p)
            h.overall.add(residual, d)
            h.routes.setdefault(key, _Offset()).add(residual, d)
            h.history.append(p)
        self.records.append(rec)
        if self.config.distill_lr > 0 and self.family != "memory":  # the memory has nothing to distil into
            step, goal_f = self.hypotheses[0].observer.features(trajectory)
            n = int(prefix_steps) + 1
            self._feedback.append(((step[:n], goal_f[:n]), np.asarray(prediction, dtype=np.float64).copy()))
            del self._feedback[: -int(self.config.distill_buffer)]
            for h in self.hypotheses:
                self._distill(h)
        for h in self.hypotheses:
            h.observer.update(trajectory, g)
        # the next episode plans against the hypothesis that has tracked the feedback best (first on ties)
        self.best = int(np.argmin([h.sq_error for h in self.hypotheses]))
        return rec

    def _distill(self, h: _Hypothesis) -> None:
        """One Adam step of ``h`` towards the predictions received on the recent prefixes."""
        obs = h.observer
        if h.distill_opt is None:
            h.distill_opt = torch.optim.Adam(obs.net.parameters(), lr=float(self.config.distill_lr))
        feats = [f for f, _ in self._feedback]
        target = torch.from_numpy(np.stack([q for _, q in self._feedback])).float()
        rows = torch.tensor([f[0].shape[0] - 1 for f in feats])
        obs.net.train()
        try:
            logits = obs.logits_batch(feats)[torch.arange(len(feats)), rows]
            loss = -(target * torch.log_softmax(logits, dim=-1)).sum(-1).mean()
            h.distill_opt.zero_grad(set_to_none=True)
            loss.backward()
            if obs.config.clip_norm > 0:
                torch.nn.utils.clip_grad_norm_(obs.net.parameters(), obs.config.clip_norm)
            h.distill_opt.step()
        finally:
            obs.net.eval()

    def tracking_error(self, window: int = 50, calibrated: bool = True) -> list[float]:
        """Mean ``|P_model(G*|ζ) − P_real(G*|ζ)|`` per window of ``window`` observed episodes."""
        key = "p_calibrated" if calibrated else "p_model"
        e = np.array([abs(r[key] - r["p_real"]) for r in self.records])
        return [float(e[i : i + window].mean()) for i in range(0, e.size, int(window))]

    def describe(self) -> dict:
        return {"seed": self.seed, "config": self.config.to_dict(),
                "hypotheses": [dict(h.settings) for h in self.hypotheses]}


def _check_domain(problem: Problem, family: str) -> None:
    """Refuse the memory family on a problem whose walks are not grid cells (it remembers cells)."""
    if family != "memory":
        return
    from dpp.domain import domain_of

    domain = domain_of(problem).name
    if domain != "grid":
        raise DPPError(f"surrogate=memory: the memory observer remembers grid cells and cannot be simulated on "
                       f"{problem.name or 'this problem'}, a {domain} problem; give surrogate=lstm, gru, transformer "
                       f"or ensemble (whose default leaves the memory out there)")


def binary_kl(p: float, q: float) -> float:
    """``KL(Bern(p) ‖ Bern(q))`` in nats, ``q`` clipped to ``[1e-6, 1 − 1e-6]`` (0 when ``q = p``).

    Examples
    --------
    >>> binary_kl(0.3, 0.3), round(binary_kl(0.3, 0.44), 4)
    (0.0, 0.0413)
    """
    p = min(max(float(p), 0.0), 1.0)
    q = min(max(float(q), _LOGIT_CLIP), 1 - _LOGIT_CLIP)
    out = 0.0
    if p > 0:
        out += p * math.log(p / q)
    if p < 1:
        out += (1 - p) * math.log((1 - p) / (1 - q))
    return max(out, 0.0)


def _member_offsets(offset, n: int, k: int) -> np.ndarray:
    """``offset`` as the (N, K) logit offsets of ``k`` members on ``n`` routes (a number: the same for all)."""
    off = np.asarray(offset, dtype=np.float64)
    if off.ndim == 0:
        return np.full((n, k), float(off))
    if off.shape != (n, k):
        raise DPPError(f"an ensemble's offsets are (routes, members) = ({n}, {k}), got shape {off.shape}")
    return off


class _EnsembleSimulator:
    """Scratch copies of every member, updated together; scores are the weighted mixture."""

    def __init__(self, sims: list, weights: np.ndarray) -> None:
        self.sims, self.weights = sims, weights

    def update(self, trajectory: Trajectory, true_goal: int) -> None:
        for sim in self.sims:
            sim.update(trajectory, true_goal)

    def expected(self, batch: "RouteBatch", offset: float | np.ndarray = 0.0) -> np.ndarray:
        off = _member_offsets(offset, len(batch), len(self.sims))
        return sum(w * sim.expected(batch, off[:, k]) for k, (w, sim) in enumerate(zip(self.weights, self.sims)))


class EnsembleSurrogate:
    """Observer models of several families, weighted online by how well each tracks the feedback.

    Every member is a :class:`Surrogate` of one family (pretrained by that family's recipe, its own bank,
    calibration and distillation), fed every episode's feedback like a lone surrogate.  The agent plans
    against the **weighted mixture** of the members' calibrated predictions,
    ``D(r) = Σ_k w_k D_k(r)`` (and the simulated futures update every member).  The weights are
    exponentiated negative losses (Hedge): after episode ``t``, with ``p_t = P_real(G* | ζ_t)`` the
    prediction fed back and ``q_{k,t}`` member ``k``'s calibrated prediction of it made *before* the
    feedback (its planning hypothesis'),

    ``ℓ_{k,t} = KL(Bern(p_t) ‖ Bern(q_{k,t})) = p_t log(p_t / q_{k,t}) + (1 − p_t) log((1 − p_t) / (1 − q_{k,t}))``,
    ``w_{k,t+1} = w_{k,t} exp(−η ℓ_{k,t}) / Σ_j w_{j,t} exp(−η ℓ_{j,t})``,  ``w_{k,1} = 1 / K``,

    ``η = config.ensemble_lr`` (nats⁻¹).  The loss is 0 for a member that predicts the feedback exactly, so
    the weight of a member that *is* the real observer grows whenever another errs.  :attr:`records`
    carries per episode the weights planned with, the weights after, and each member's absolute error
    ``|q_{k,t} − p_t|`` and loss.

    Parameters
    ----------
    members : sequence of Surrogate
        At least one, of distinct families.
    config : SurrogateConfig, optional
        ``family="ensemble"``; ``ensemble_lr`` is ``η``.
    """

    family = "ensemble"

    def __init__(self, members: Sequence[Surrogate], config: SurrogateConfig | None = None) -> None:
        members = list(members)
        families = [m.family for m in members]
        if not members or len(set(families)) != len(families):
            raise TrainingError(f"an EnsembleSurrogate needs at least one member, of distinct families; got {families}")
        self.config = config or SurrogateConfig(family="ensemble")
        if self.config.family != "ensemble":
            self.config = replace(self.config, family="ensemble")
        self.members = members
        self.families = tuple(families)
        self.weights = np.full(len(members), 1.0 / len(members))
        self.records: list[dict] = []
        self.seed = members[0].seed

    @classmethod
    def pretrain(cls, problem: Problem, seed: int, config: SurrogateConfig | None = None,
                 cache_dir: str | os.PathLike | None = None, use_cache: bool = True,
                 progress: bool = False) -> "EnsembleSurrogate":
        """Pretrain (or load) one member per family of ``config.ensemble_families`` from ``seed``, each by
        its family's recipe; on a problem that is not a grid the memory is left out."""
        from dpp.domain import domain_of

        config = config or SurrogateConfig(family="ensemble")
        families = [f for f in config.ensemble_families
                    if not (f == "memory" and domain_of(problem).name != "grid")]
        if not families:
            raise DPPError(f"surrogate=ensemble: none of its families {list(config.ensemble_families)} applies to "
                           f"{problem.name or 'this problem'} (the memory observer needs a grid problem)")
        members = [Surrogate.pretrain(problem, seed, replace(config, family=f), cache_dir=cache_dir,
                                      use_cache=use_cache, progress=progress) for f in families]
        return cls(members, config)

    @property
    def observer(self):
        """A member's planning observer (the first network family's, for the route batch's features)."""
        nets = [m for m in self.members if m.family != "memory"]
        return (nets or self.members)[0].observer

    @property
    def problem(self) -> Problem:
        return self.members[0].problem

    def weight_of(self) -> dict[str, float]:
        """The current weight of every family."""
        return {f: float(w) for f, w in zip(self.families, self.weights)}

    def offsets(self, batch: "RouteBatch") -> np.ndarray:
        """Every member's logit offset of every route, shape (N, K) (rows index routes, as a lone
        surrogate's (N,))."""
        return np.stack([m.offsets(batch) for m in self.members], axis=1)

    def expected(self, batch: "RouteBatch", offset: float | np.ndarray = 0.0) -> np.ndarray:
        """The weighted mixture ``Σ_k w_k D_k(r)`` of every route of ``batch``, shape (N,); ``offset``: one
        number, or the members' logit offsets (N, K) (:meth:`offsets`)."""
        off = _member_offsets(offset, len(batch), len(self.members))
        return sum(w * m.expected(batch, off[:, k]) for k, (w, m) in enumerate(zip(self.weights, self.members)))

    def simulator(self) -> _EnsembleSimulator:
        """Scratch copies of every member's planning hypothesis, scored with the current weights."""
        return _EnsembleSimulator([m.simulator() for m in self.members], self.weights.copy())

    def observe(self, trajectory: Trajectory, prefix_steps: int, prediction: np.ndarray, true_goal: int) -> dict:
        """Every member observes the episode (:meth:`Surrogate.observe`); the weights follow their losses
        (class docstring).  Returns this episode's entry of :attr:`records`."""
        before = self.weights.copy()
        recs = [m.observe(trajectory, prefix_steps, prediction, true_goal) for m in self.members]
        p_real = recs[0]["p_real"]
        losses = np.array([binary_kl(p_real, r["p_calibrated"]) for r in recs])
        logw = np.log(np.maximum(before, 1e-300)) - float(self.config.ensemble_lr) * losses
        logw -= logw.max()
        w = np.exp(logw)
        self.weights = w / w.sum()
        rec = {"p_real": p_real,
               "p_model": float(np.dot(before, [r["p_model"] for r in recs])),
               "p_calibrated": float(np.dot(before, [r["p_calibrated"] for r in recs])),
               "weights": before.tolist(), "weights_after": self.weights.tolist(),
               "errors": [abs(r["p_calibrated"] - p_real) for r in recs], "losses": losses.tolist(),
               "members": recs}
        self.records.append(rec)
        return rec

    def feedback_info(self, rec: dict) -> dict:
        """The walk's info: the mixture's prediction on ζ (raw and calibrated, with the weights planned
        with), and per family its weight planned with (``ensemble_weight_F``), after this episode
        (``ensemble_weight_after_F``), its calibrated prediction (``ensemble_p_F``) and its absolute
        tracking error ``|q − p|`` (``ensemble_error_F``)."""
        info = {"surrogate_p_true": rec["p_model"], "surrogate_p_calibrated": rec["p_calibrated"]}
        for k, f in enumerate(self.families):
            info[f"ensemble_weight_{f}"] = float(rec["weights"][k])
            info[f"ensemble_weight_after_{f}"] = float(rec["weights_after"][k])
            info[f"ensemble_p_{f}"] = float(rec["members"][k]["p_calibrated"])
            info[f"ensemble_error_{f}"] = float(rec["errors"][k])
        return info

    def tracking_error(self, window: int = 50, calibrated: bool = True) -> list[float]:
        """Mean ``|P_mix(G*|ζ) − P_real(G*|ζ)|`` per window of ``window`` observed episodes."""
        key = "p_calibrated" if calibrated else "p_model"
        e = np.array([abs(r[key] - r["p_real"]) for r in self.records])
        return [float(e[i : i + window].mean()) for i in range(0, e.size, int(window))]

    def family_errors(self, window: int | None = None) -> dict[str, float]:
        """Each family's mean absolute calibrated tracking error over the last ``window`` episodes (all)."""
        recs = self.records[-int(window):] if window else self.records
        if not recs:
            return {f: float("nan") for f in self.families}
        e = np.array([r["errors"] for r in recs])
        return {f: float(v) for f, v in zip(self.families, e.mean(axis=0))}

    def describe(self) -> dict:
        return {"seed": self.seed, "config": self.config.to_dict(), "families": list(self.families),
                "members": [m.describe() for m in self.members], "weights": self.weight_of()}


def make_surrogate(problem: Problem, seed: int, config: SurrogateConfig | None = None,
                   cache_dir: str | os.PathLike | None = None, use_cache: bool = True,
                   progress: bool = False) -> "Surrogate | EnsembleSurrogate":
    """The agent's observer model of ``config.family`` pretrained on ``problem``'s map from ``seed``:
    a :class:`Surrogate` of one family, or an :class:`EnsembleSurrogate`."""
    config = config or SurrogateConfig()
    if config.family == "ensemble":
        return EnsembleSurrogate.pretrain(problem, seed, config, cache_dir=cache_dir, use_cache=use_cache,
                                          progress=progress)
    return Surrogate.pretrain(problem, seed, config, cache_dir=cache_dir, use_cache=use_cache, progress=progress)
