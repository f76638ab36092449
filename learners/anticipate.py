"""An agent that models the observer's learning and plans against the observer's future self.

DeMP (the RDPP paper, "Deceptive Meta Planning") anticipates the observer only implicitly: its
meta-gradient runs through the agent's own updates on data already collected, and its Theorem 2
speaks of a term that depends on the observer's learning gradient.  This agent computes that term
explicitly, in the planning-first way: it keeps its own model of the observer
(:class:`learners.surrogate.Surrogate`: pretrained like any observer of the map, from the agent's own
seed, updated after every episode with the agent's trajectory and true goal, calibrated against the
feedback) and chooses each episode's route by **receding-horizon look-ahead**:

``J(r) = D(r; φ̂) + Σ_{j=1..h} γ^j D(r_j; φ̂_j)``,  ``φ̂_1 = U(φ̂, r)``, ``φ̂_{j+1} = U(φ̂_j, r_j)``,

where ``φ̂`` is the surrogate's current state, ``U`` its update operator (the observer's, with the
calibrated settings), ``D(r; φ) = E_α[P(G* | r[0:⌊α T⌋]; φ)]`` the expected revealed probability of the
true goal over the protocol's prefix fraction ``α ~ U[lo, hi]`` (:func:`learners.surrogate.prefix_weights`),
and the simulated future routes ``r_j`` either

* ``future="greedy"`` (default): the route the agent would pick greedily against ``φ̂_j``
  (``r_j = argmin D(·; φ̂_j)`` over the ``pool`` routes best now), so ``J`` charges a route for what
  training the observer on it does to the deception *still available* afterwards; or
* ``future="repeat"``: ``r`` itself again (``r_j = r``), so ``J`` charges a route for how fast the
  observer learns it.

The agent walks ``argmin_r J(r)`` over the ``candidates`` routes best now (a cheap pre-score: one padded
forward pass over the whole library).  ``h = 0`` is the greedy agent against the current surrogate,
the ablation that shows what anticipation adds.

How the future observer is simulated (``dynamics``):

* ``"exact"``: every simulated episode is a real update of a scratch copy of the surrogate (the same
  operator, the same rehearsal draws in every branch); ``candidates × h`` updates per episode.
* ``"linear"``: one simulated update per candidate gives the one-step sensitivities
  ``S[a, b] = logit D(b; U(φ̂, a)) − logit D(b; φ̂)`` among the candidates; futures are rolled out by
  adding rows of ``S`` (held fixed over the horizon).  ``candidates`` updates per episode whatever
  ``h``, so long horizons (tens of episodes, the time scale on which the observer learns a route) cost
  no more than ``h = 1``.

Candidate routes (:class:`learners.routes.RouteLibrary`, built once per problem and true goal): honest,
AM, DEAM, Masters & Sardina, each also per decoy, segments and waypoint routes, within the cost budget
(default: AM's cost ratio on the problem).  ``route_sources`` is the hook for samples of a learned
policy: each is called every episode for fresh candidates.  The library is the problem's domain's
(:func:`learners.routes.route_library_class`): on a graph problem
:class:`learners.graph_routes.GraphRouteLibrary`'s, the same kinds of route along the out-edges (the
surrogate needs the learned observer's graph features, :meth:`dpp.domain.Domain.observer_features`); the
sampled routes are checked and costed by the domain (:meth:`dpp.domain.Domain.validate`,
:meth:`~dpp.domain.Domain.path_cost`).

Which observer the agent models is a setting (``anticipate:surrogate=...``, ``--surrogate``): the LSTM
by default (``full``, or ``quick`` for its small recipe), another family of
:data:`observers.families.FAMILIES` (``gru``, ``transformer``, ``memory``, each pretrained by its own
recipe; ``-quick`` for the small one), or ``ensemble``: one model per family
(:data:`learners.surrogate.ENSEMBLE_FAMILIES`, or ``members=lstm+gru+...``), the agent planning against
their mixture weighted online by how well each tracks the feedback
(:class:`learners.surrogate.EnsembleSurrogate`; every record carries the weights and each family's
error).  A real adversary does not know the observer's family; the ensemble is the answer that does
not assume it.

What the agent knows is only what a real adversary could (the map, the start, the candidates, its
true goal, the public recipe of the observer, and the feedback): it never sees the observer object,
and :meth:`AnticipatingAgent.describe` (the run header) records what it assumed.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from dpp.domain import domain_of
from dpp.errors import DPPError, InvalidTrajectoryError
from dpp.problem import Problem
from dpp.trajectory import Trajectory

from .routes import RouteLibrary, route_library_class
from .surrogate import (SURROGATE_FAMILIES, EnsembleSurrogate, RouteBatch, Surrogate, SurrogateConfig, make_surrogate,
                        surrogate_seed)

__all__ = [
    "DEFAULT_HORIZON",
    "ANTICIPATE_METHODS",
    "agent_name",
    "make_anticipating_agent",
    "ANTICIPATE_SETTINGS",
    "anticipate_settings",
    "surrogate_choice",
    "make_anticipate",
    "make_anticipate_h0",
    "make_anticipate_h2",
    "make_anticipate_h10",
    "FUTURES",
    "AnticipateConfig",
    "RouteLibrary",
    "LookaheadResult",
    "lookahead",
    "AnticipatingAgent",
]

#: Models of the agent's own future routes in the look-ahead (module docstring).
FUTURES = ("greedy", "repeat")
#: How the look-ahead simulates the observer: every future update (exact) or one-step sensitivities (linear).
DYNAMICS = ("exact", "linear")


@dataclass(frozen=True)
class AnticipateConfig:
    """Settings of the anticipating agent.

    Parameters
    ----------
    horizon : int
        Look-ahead ``h`` in episodes (0: greedy against the current surrogate).
    budget : float, optional
        Largest cost ratio (path cost / optimal cost) of a candidate route; None: AM's cost ratio on
        the problem.
    future : {"greedy", "repeat"}
        The agent's simulated future routes (module docstring).
    candidates : int
        Routes looked ahead from (the best by the current expected ``P(G*)``).
    pool : int
        Routes the simulated greedy future chooses from (the best now; ``>= candidates`` is usual).
    discount : float
        ``γ`` of the future terms, in (0, 1].
    waypoint_spacing : int
        Lattice spacing (cells) of the waypoint routes; 0: ``max(2, round(max(width, height) / 10))``;
        negative: no waypoint routes.
    prefix_range : (float, float)
        The protocol's range of the prefix fraction α (public: part of the protocol).
    surrogate : SurrogateConfig
        The observer model's update hypotheses and calibration.
    dynamics : {"linear", "exact"}
        How the look-ahead simulates the observer's learning (module docstring).
    """

    horizon: int = 0
    budget: float | None = None
    future: str = "greedy"
    candidates: int = 8
    pool: int = 16
    discount: float = 1.0
    waypoint_spacing: int = 0
    prefix_range: tuple[float, float] = (0.4, 0.6)
    surrogate: SurrogateConfig = field(default_factory=SurrogateConfig)
    dynamics: str = "linear"

    def __post_init__(self) -> None:
        if int(self.horizon) != self.horizon or self.horizon < 0:
            raise DPPError(f"horizon must be an integer >= 0, got {self.horizon!r}")
        if self.budget is not None and not (math.isfinite(float(self.budget)) and float(self.budget) >= 1.0):
            raise DPPError(f"budget is a cost ratio and must be a number >= 1 (1 = honest only), got {self.budget!r}")
        if self.dynamics not in DYNAMICS:
            raise DPPError(f"dynamics must be one of {', '.join(DYNAMICS)}, got {self.dynamics!r}")
        if self.future not in FUTURES:
            raise DPPError(f"future must be one of {', '.join(FUTURES)}, got {self.future!r}")
        for name in ("candidates", "pool"):
            v = getattr(self, name)
            if int(v) != v or v < 1:
                raise DPPError(f"{name} must be a positive integer, got {v!r}")
        if not 0.0 < float(self.discount) <= 1.0:
            raise DPPError(f"discount must be in (0, 1], got {self.discount!r}")
        lo, hi = (float(v) for v in self.prefix_range)
        if not 0.0 <= lo <= hi <= 1.0:
            raise DPPError(f"prefix_range must satisfy 0 <= lo <= hi <= 1, got {self.prefix_range!r}")
        object.__setattr__(self, "prefix_range", (lo, hi))
        object.__setattr__(self, "horizon", int(self.horizon))

    def to_dict(self) -> dict:
        return {"horizon": self.horizon, "budget": None if self.budget is None else float(self.budget),
                "future": self.future, "candidates": int(self.candidates), "pool": int(self.pool),
                "discount": float(self.discount), "waypoint_spacing": int(self.waypoint_spacing),
                "prefix_range": list(self.prefix_range), "surrogate": self.surrogate.to_dict(),
                "dynamics": self.dynamics}


# -- look-ahead ------------------------------------------------------------------------------------
@dataclass
class LookaheadResult:
    """Outcome of :func:`lookahead`.

    Attributes
    ----------
    choice : int
        Index (into the scored batch) of the route to walk.
    now : ndarray, shape (N,)
        ``D(r; φ̂)`` of every route (expected ``P(G*)`` under the current model, calibrated).
    total : ndarray, shape (N,)
        ``J(r)`` for the looked-ahead candidates, ``inf`` elsewhere (``now`` when ``h = 0``).
    future : list of int
        The simulated routes ``r_1 .. r_h`` after the chosen one.
    """

    choice: int
    now: np.ndarray
    total: np.ndarray
    future: list[int]


def lookahead(surrogate: Surrogate, batch: RouteBatch, horizon: int, future: str = "greedy", candidates: int = 6,
              pool: int = 16, discount: float = 1.0, dynamics: str = "exact") -> LookaheadResult:
    """Score routes by deception now plus over the next ``horizon`` episodes against the surrogate.

    Parameters
    ----------
    surrogate : Surrogate or EnsembleSurrogate
        The model planned against (its planning hypothesis and logit offsets; an ensemble's weighted
        mixture of its members').
    batch : RouteBatch
        The candidate routes, scored for ``batch.goal``.
    horizon : int
        ``h >= 0``.
    future : {"greedy", "repeat"}
    candidates, pool : int
        Look-ahead candidates and the simulated future's choice set (the best routes now).
    discount : float
        ``γ``.
    dynamics : {"exact", "linear"}
        Simulate every future update, or roll out one-step sensitivities (module docstring).

    Returns
    -------
    LookaheadResult
        Ties go to the route that is better now, then to the lower index.
    """
    offset = surrogate.offsets(batch)  # (N,), or (N, K) for an ensemble of K: rows index routes
    now = surrogate.expected(batch, offset)
    order = np.argsort(now, kind="stable")
    total = np.full(len(batch), np.inf)
    if horizon == 0:
        total[order] = now[order]
        return LookaheadResult(int(order[0]), now, total, [])
    cand = order[: int(candidates)]
    if dynamics == "linear":
        return _lookahead_linear(surrogate, batch, now, cand, int(horizon), future, float(discount), offset)
    choice_set = order[: max(int(pool), 1)] if future == "greedy" else cand
    sub = batch.subset(choice_set)
    goal = batch.goal
    futures: dict[int, list[int]] = {}
    for c in cand:
        sim = surrogate.simulator()
        value, route, seq = float(now[c]), int(c), []
        for j in range(1, int(horizon) + 1):
            sim.update(batch.routes[route], goal)
            scores = sim.expected(sub, offset[choice_set])
            if future == "greedy":
                k = int(np.argmin(scores))
                route = int(choice_set[k])
            else:
                k = int(np.flatnonzero(choice_set == c)[0])
            value += float(discount) ** j * float(scores[k])
            seq.append(route)
        total[c] = value
        futures[int(c)] = seq
    # stable over the candidates in their "now" order: ties go to the better-now route
    best = int(cand[int(np.argmin(total[cand]))])
    return LookaheadResult(best, now, total, futures[best])


def _logit_array(p: np.ndarray) -> np.ndarray:
    q = np.clip(p, 1e-6, 1 - 1e-6)
    return np.log(q) - np.log1p(-q)


def _lookahead_linear(surrogate, batch, now, cand, horizon, future, discount, offset) -> LookaheadResult:
    """The look-ahead with first-order dynamics: one simulated update per candidate, then rollouts.

    ``S[a, b] = logit D(b; U(φ̂, a)) − logit D(b; φ̂)`` (a, b among the candidates) is the change one
    episode on route ``a`` makes to route ``b``'s revealed probability, in logits; a simulated future is
    rolled out by adding rows of ``S`` (held fixed over the horizon), which costs no further updates.
    """
    sub = batch.subset(cand)
    base = _logit_array(now[cand])
    n = len(cand)
    shift = np.empty((n, n))
    for a, c in enumerate(cand):
        sim = surrogate.simulator()
        sim.update(batch.routes[int(c)], batch.goal)
        shift[a] = _logit_array(sim.expected(sub, offset[cand])) - base
    total = np.full(len(batch), np.inf)
    futures: dict[int, list[int]] = {}
    for a, c in enumerate(cand):
        state = base + shift[a]
        value, seq = float(now[c]), []
        for j in range(1, horizon + 1):
            k = int(np.argmin(state)) if future == "greedy" else a
            value += discount ** j / (1.0 + math.exp(-state[k]))
            seq.append(int(cand[k]))
            state = state + shift[k]
        total[c] = value
        futures[int(c)] = seq
    best = int(cand[int(np.argmin(total[cand]))])
    return LookaheadResult(best, now, total, futures[best])


# -- the agent -------------------------------------------------------------------------------------
def _valid(problem, route) -> bool:
    """Whether ``route`` is a legal walk on ``problem``'s map (its domain's :meth:`~dpp.domain.Domain.validate`)."""
    try:
        domain_of(problem).validate(problem, route)
    except InvalidTrajectoryError:
        return False
    return True


class AnticipatingAgent:
    """The RDPP agent that plans against its model of the observer's future (module docstring).

    Parameters
    ----------
    config : AnticipateConfig, optional
    seed : int
        The agent's seed: its surrogate is pretrained from :func:`learners.surrogate.surrogate_seed`.
    surrogate : Surrogate or EnsembleSurrogate, optional
        A ready model (e.g. built with known settings in tests); default: pretrained on first use, of
        the family ``config.surrogate.family`` (:func:`learners.surrogate.make_surrogate`).
    cache_dir : path, optional
        Observer cache of the surrogate's pretraining (default ``$DPP_CACHE_DIR`` / ``~/.cache/dpp``).
    use_cache : bool
        False: pretrain the surrogate afresh.
    route_sources : sequence of callables, optional
        ``source(problem, rng) -> Trajectory``: extra candidates drawn every episode (e.g. samples of
        a learned policy); routes that do not reach the true goal or break the budget are ignored.
    samples_per_source : int
        Draws from every source per episode.

    Attributes
    ----------
    surrogate : Surrogate or None
        The observer model (None until :meth:`prepare`).
    choices : list of dict
        Per episode: the route's name, its score now and its look-ahead total.

    Examples
    --------
    >>> agent = AnticipatingAgent(AnticipateConfig(horizon=0), seed=3)
    >>> agent.describe()["config"]["horizon"]
    0
    """

    name = "anticipate"

    def __init__(self, config: AnticipateConfig | None = None, seed: int = 0, *, surrogate: Surrogate | None = None,
                 cache_dir: str | os.PathLike | None = None, use_cache: bool = True,
                 route_sources: Sequence[Callable[[Problem, np.random.Generator], Trajectory]] = (),
                 samples_per_source: int = 4) -> None:
        self.config = config or AnticipateConfig()
        self.seed = int(seed)
        self.surrogate = surrogate
        self._given_surrogate = surrogate is not None
        self.cache_dir = cache_dir
        self.use_cache = bool(use_cache)
        self.route_sources = tuple(route_sources)
        self.samples_per_source = int(samples_per_source)
        self.choices: list[dict] = []
        self._libraries: dict[tuple, tuple[RouteLibrary, RouteBatch]] = {}

    # -- set-up ------------------------------------------------------------------------------------
    def prepare(self, problem: Problem, progress: bool = False) -> "AnticipatingAgent":
        """Pretrain (or load) the surrogate and build the route library of ``problem``; idempotent.

        ``progress``: a tqdm bar on stderr over the surrogate's pretraining epochs (the long part, about
        25 s the first time; cached after).
        """
        if self.surrogate is None:
            self.surrogate = make_surrogate(problem, surrogate_seed(self.seed), self.config.surrogate,
                                            cache_dir=self.cache_dir, use_cache=self.use_cache, progress=progress)
        self.library(problem)
        return self

    def library(self, problem: Problem) -> tuple[RouteLibrary, RouteBatch]:
        """The route library of ``problem`` (its true goal) and its featurised batch, built once."""
        library_class = route_library_class(problem)
        key = library_class.cache_key(problem)
        hit = self._libraries.get(key)
        if hit is None:
            if self.surrogate is None:
                self.prepare(problem)
                return self._libraries[key]
            lib = library_class.build(problem, self.config.budget, self.config.waypoint_spacing)
            batch = RouteBatch(self.surrogate.observer, lib.routes, problem.true_goal, self.config.prefix_range)
            hit = self._libraries[key] = (lib, batch)
        return hit

    # -- the protocol agent ------------------------------------------------------------------------
    def plan(self, problem: Problem, rng: np.random.Generator) -> Trajectory:
        """The route with the best look-ahead score (module docstring)."""
        lib, batch = self.library(problem)
        routes, names, ratios = lib.routes, lib.names, lib.cost_ratios
        if self.route_sources:
            batch, routes, names, ratios = self._with_samples(problem, lib, batch, rng)
        c = self.config
        res = lookahead(self.surrogate, batch, c.horizon, c.future, c.candidates, c.pool, c.discount,
                        dynamics=c.dynamics)
        i = res.choice
        info = {"route": names[i], "route_cost_ratio": float(ratios[i]), "route_model_p_true": float(res.now[i]),
                "route_score": float(res.total[i]), "library_size": len(routes)}
        self.choices.append({"route": names[i], "now": float(res.now[i]), "total": float(res.total[i]),
                             "future": [names[j] for j in res.future]})
        return routes[i].with_info(info)

    def _with_samples(self, problem, lib, batch, rng):
        domain = domain_of(problem)
        opt = domain.optimal_cost(problem, problem.true_goal)
        extra, extra_names = [], []
        for si, source in enumerate(self.route_sources):
            for k in range(self.samples_per_source):
                r = source(problem, rng)
                if (r.start == problem.start and r.end == problem.real_goal and _valid(problem, r)
                        and domain.path_cost(problem, r) <= lib.budget * opt + 1e-9):
                    extra.append(domain.bind_walk(problem, r.with_info({})))
                    extra_names.append(f"source{si}/{k}")
        if not extra:
            return batch, lib.routes, lib.names, lib.cost_ratios
        more = RouteBatch(self.surrogate.observer, extra, problem.true_goal, self.config.prefix_range)
        ratios = np.concatenate([lib.cost_ratios, [domain.path_cost(problem, r) / opt for r in extra]])
        return RouteBatch.concat([batch, more]), lib.routes + extra, lib.names + extra_names, ratios

    def feedback(self, feedback) -> None:
        """Calibrate and update the surrogate with the episode (the only thing the agent is told).

        The trajectory's ``info`` is annotated with the surrogate's prediction on ζ before its update
        (``surrogate_p_true``, raw and ``surrogate_p_calibrated``), so the protocol's record carries
        the tracking error; an ensemble adds every family's weight, prediction and error
        (:meth:`learners.surrogate.EnsembleSurrogate.feedback_info`).
        """
        if self.surrogate is None:
            self.prepare(feedback.problem)
        rec = self.surrogate.observe(feedback.trajectory, feedback.prefix_steps, feedback.prediction,
                                     feedback.true_goal)
        feedback.trajectory.info.update(self.surrogate.feedback_info(rec))

    def describe(self) -> dict:
        """The agent's settings and what it assumed about the observer (recorded in the run header)."""
        sc = self.config.surrogate
        assumed = {
            "observer": "LSTM sequence model, public default architecture and pretraining recipe "
                        "(observers.pretrain, non-deceptive paths of this map), pretrained by the agent "
                        "from its own seed" + (" (small configuration)" if sc.quick else ""),
            "update": f"{sc.update_steps} {sc.update_optimizer} step(s) per episode on the full trajectory "
                      f"with the true goal; learning rate among {list(sc.update_lrs)} and rehearsal "
                      f"among {list(sc.rehearsal_ratios)} fitted online to the feedback",
        }
        if sc.family != "lstm":
            assumed = _assumed_of_family(sc, self.surrogate)
        return {
            "class": type(self).__name__,
            "seed": self.seed,
            "config": self.config.to_dict(),
            "surrogate_seed": None if self._given_surrogate else surrogate_seed(self.seed),
            "surrogate_given": self._given_surrogate,
            "route_sources": len(self.route_sources),
            "assumed": {
                **assumed,
                "prefix_range": list(self.config.prefix_range),
                "not_known": "the observer's weights, seed and exact update hyper-parameters"
                             + ("" if sc.family == "lstm" else ", and its family"),
            },
        }

    def __repr__(self) -> str:
        c = self.config
        return f"AnticipatingAgent(horizon={c.horizon}, future={c.future!r}, budget={c.budget}, seed={self.seed})"


_FAMILY_MODEL = {"lstm": "LSTM sequence model (observers.lstm)", "gru": "GRU sequence model (observers.lstm, cell gru)",
                 "transformer": "causal transformer encoder (observers.transformer)",
                 "memory": "memory of the routes seen with a cost-based prior (observers.memory)"}


def _assumed_of_family(sc: SurrogateConfig, surrogate) -> dict:
    """The run header's ``assumed`` entries of a surrogate of another family than the LSTM, or an ensemble."""
    size = " (small configuration)" if sc.quick else ""
    families = list(sc.ensemble_families) if sc.family == "ensemble" else [sc.family]
    if isinstance(surrogate, EnsembleSurrogate):
        families = list(surrogate.families)  # the memory is left out on a graph problem
    update = []
    for f in families:
        if f == "memory":
            update.append(f"memory: remembers every walk with weight among {list(sc.feedback_weights)}")
        else:
            update.append(f"{f}: {sc.update_steps} {sc.update_optimizer} step(s) per episode on the full trajectory "
                          f"with the true goal; learning rate among {list(sc.update_lrs)} and rehearsal among "
                          f"{list(sc.rehearsal_ratios)}")
    models = "; ".join(f"{_FAMILY_MODEL[f]}" for f in families)
    observer = (f"{models}, each by its family's public pretraining recipe on non-deceptive paths of this map, "
                f"pretrained by the agent from its own seed{size}")
    if sc.family == "ensemble":
        observer = (f"unknown family: an ensemble of {', '.join(families)} ({observer}), weighted online by "
                    f"exp(-{sc.ensemble_lr:g} x KL of each one's calibrated prediction of P(G*) fed back)")
    return {"observer": observer, "update": "; ".join(update) + " (fitted online to the feedback)",
            "family": sc.family}


# -- factories by name (the registry of the repeated game refers to these by "module:function") --------
#: Look-ahead of the method ``anticipate`` when no horizon is given.
DEFAULT_HORIZON = 0
#: Method names of the anticipating agent: (horizon, dynamics) of each (None: the defaults).
ANTICIPATE_METHODS = {"anticipate-h0": (0, None), "anticipate-h10": (10, None), "anticipate-h2": (2, "exact"),
                      "anticipate": (None, None)}


def agent_name(horizon: int, dynamics: str | None = None) -> str:
    """The method name of these look-ahead settings (``anticipate-hH-DYNAMICS`` when none is registered)."""
    d = dynamics or AnticipateConfig.dynamics
    for name, (mh, md) in ANTICIPATE_METHODS.items():
        mh = DEFAULT_HORIZON if mh is None else mh
        if mh == horizon and (horizon == 0 or (md or AnticipateConfig.dynamics) == d):  # h = 0 looks nowhere
            return name
    return f"anticipate-h{horizon}-{d}"


def make_anticipating_agent(problem: Problem | None, seed: int, horizon: int | None = None, budget: float | None = None,
                            future: str | None = None, candidates: int | None = None, pool: int | None = None,
                            dynamics: str | None = None, quick: bool = False, cache_dir=None, use_cache: bool = True,
                            prepare: bool = True, family: str | None = None, members: Sequence[str] | None = None):
    """An :class:`learners.anticipate.AnticipatingAgent`; with a problem, its surrogate is pretrained now.

    ``horizon`` defaults to :data:`DEFAULT_HORIZON`; the other settings left None keep the defaults of
    :class:`AnticipateConfig`.  ``family``: the surrogate's observer family or ``ensemble``
    (:data:`learners.surrogate.SURROGATE_FAMILIES`; None: the LSTM), ``quick`` its small recipe;
    ``members``: the families of an ensemble (default :data:`learners.surrogate.ENSEMBLE_FAMILIES`).

    Raises
    ------
    DPPError
        A setting out of range (the message names the option, as the command line spells it).
    """

    h = DEFAULT_HORIZON if horizon is None else horizon
    given = {k: v for k, v in (("future", future), ("candidates", candidates), ("pool", pool), ("dynamics", dynamics))
             if v is not None}
    try:
        fam = None if family is None else surrogate_choice(family).get("family", "lstm")
        if members is not None and fam != "ensemble":
            raise DPPError(f"members={'+'.join(members)} names the families of an ensemble; give surrogate=ensemble "
                           f"(or ensemble-quick) with it")
        extra = {} if members is None else {"ensemble_families": tuple(members)}
        surrogate = SurrogateConfig(quick=quick) if fam is None else SurrogateConfig(quick=quick, family=fam, **extra)
        config = AnticipateConfig(horizon=h, budget=budget, surrogate=surrogate, **given)
    except DPPError as exc:
        flag = next((f for f in ("horizon", "budget", "future", "candidates", "pool", "dynamics")
                     if str(exc).startswith(f)), None)
        raise DPPError(f"--{flag}: {exc}" if flag else str(exc)) from None
    agent = AnticipatingAgent(config, seed, cache_dir=cache_dir, use_cache=use_cache)
    agent.name = agent_name(h, dynamics)
    if problem is not None and prepare:
        agent.prepare(problem)
    return agent


#: The settings an anticipating agent's method name may carry (``anticipate:horizon=4:budget=1.5``), with
#: their types; ``surrogate`` is ``full`` (the default) or ``quick`` (the LSTM's recipes), an observer family
#: (``lstm``, ``gru``, ``transformer``, ``memory``) or ``ensemble``, each with an optional ``-quick``
#: (:func:`surrogate_choice`); ``members`` the families of an ensemble joined by ``+``
#: (``surrogate=ensemble:members=lstm+gru+transformer+memory``).
ANTICIPATE_SETTINGS: dict[str, type] = {"horizon": int, "budget": float, "future": str, "candidates": int,
                                        "pool": int, "dynamics": str, "surrogate": str, "members": str}


def anticipate_settings(pairs: dict[str, str]) -> dict:
    """The keyword settings of :func:`make_anticipating_agent` from a method name's ``KEY=VALUE`` pairs
    (the registry's settings function of ``anticipate``, ``anticipate-h0`` and ``anticipate-h2``).

    Raises
    ------
    DPPError
        An unknown key (the message lists :data:`ANTICIPATE_SETTINGS`) or a value of the wrong type.
    """
    out: dict = {}
    for key, text in pairs.items():
        kind = ANTICIPATE_SETTINGS.get(key)
        if kind is None:
            raise DPPError(f"unknown setting {key!r}; the anticipating agent takes {', '.join(ANTICIPATE_SETTINGS)}")
        try:
            out[key] = kind(text)
        except ValueError:
            raise DPPError(f"{key}={text!r} is not {'an integer' if kind is int else 'a number'}") from None
    if "surrogate" in out:
        out.update(surrogate_choice(out.pop("surrogate")))
    if "members" in out:
        members = tuple(m for m in out["members"].split("+") if m)
        bad = [m for m in members if m not in SURROGATE_FAMILIES[:-1]]
        if bad or not members:
            raise DPPError(f"members={out['members']!r}: give observer families ({', '.join(SURROGATE_FAMILIES[:-1])}) "
                           f"joined by +, e.g. lstm+gru+transformer+memory")
        if out.get("family") != "ensemble":
            raise DPPError("members names the families of an ensemble; give surrogate=ensemble (or ensemble-quick) "
                           "with it")
        out["members"] = members
    return out


def surrogate_choice(text: str) -> dict:
    """``{"quick": bool}`` (and ``"family"`` unless it is the LSTM's ``full`` or ``quick``) of a
    ``surrogate=`` value or ``--surrogate`` choice: ``full``, ``quick``, ``FAMILY`` or ``FAMILY-quick``
    with FAMILY one of :data:`learners.surrogate.SURROGATE_FAMILIES` (``ensemble`` included).

    Raises
    ------
    DPPError
        Another value; the message names the known ones.

    Examples
    --------
    >>> surrogate_choice("quick"), surrogate_choice("gru-quick")
    ({'quick': True}, {'quick': True, 'family': 'gru'})
    """
    text = str(text)
    if text in ("full", "quick"):
        return {"quick": text == "quick"}
    family, quick = (text[: -len("-quick")], True) if text.endswith("-quick") else (text, False)
    if family not in SURROGATE_FAMILIES:
        raise DPPError(f"surrogate={text!r}: give full or quick (the LSTM's recipes), an observer family "
                       f"({', '.join(SURROGATE_FAMILIES[:-1])}) or ensemble, each optionally with -quick "
                       f"(e.g. transformer-quick)")
    return {"quick": quick, "family": family}


def make_anticipate(problem: Problem | None, seed: int = 0, **settings) -> "AnticipatingAgent":
    """``anticipate``: look-ahead of :data:`DEFAULT_HORIZON` episodes with the default (linear) dynamics;
    ``settings`` are :func:`make_anticipating_agent`'s keywords."""
    return make_anticipating_agent(problem, seed, **settings)


def make_anticipate_h0(problem: Problem | None, seed: int = 0, **settings) -> "AnticipatingAgent":
    """``anticipate-h0``: the greedy ablation, against the current surrogate only."""
    return make_anticipating_agent(problem, seed, **{"horizon": 0, **settings})


def make_anticipate_h10(problem: Problem | None, seed: int = 0, **settings) -> "AnticipatingAgent":
    """``anticipate-h10``: ten episodes of look-ahead with the linear dynamics (``anticipate``'s default
    until the look-ahead study, ``results/lookahead/``, found it no better than h = 0)."""
    return make_anticipating_agent(problem, seed, **{"horizon": 10, **settings})


def make_anticipate_h2(problem: Problem | None, seed: int = 0, **settings) -> "AnticipatingAgent":
    """``anticipate-h2``: two episodes of look-ahead, every future update simulated exactly."""
    return make_anticipating_agent(problem, seed, **{"horizon": 2, "dynamics": "exact", **settings})
