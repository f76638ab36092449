"""Settings of the learned agents (discrete SAC, behaviour cloning, the naive adapter and DeMP).

Every hyperparameter lives in :class:`LearnerConfig`; the run header of the RDPP protocol records
all of them (``agent.describe()``), so a run is never resumed with other settings.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

from dpp.errors import TrainingError

__all__ = ["LearnerConfig", "INITS", "POLICIES", "ACTOR_OPTIMIZERS", "ACTOR_DATA", "META_QUERIES", "PROFILES", "profile_config",
           "SETTING_ALIASES", "META_SETTINGS", "settings_from_strings", "naive_settings", "demp_settings",
           "demp_fo_settings", "frozen_settings"]

#: Teachers of the behaviour-cloning initialisation.
INITS = ("am", "honest")
#: Optimisers of the episode-level actor step (``learners.meta``): the paper's plain step, or Adam.
ACTOR_OPTIMIZERS = ("sgd", "adam")
#: Data of the episode-level actor loss: the episode's own policy states (the paper), or replay batches.
ACTOR_DATA = ("episode", "replay")
#: Data of DeMP's meta-loss L(M)(θ(M)): the block's own policy states, or the next episode's (query set).
META_QUERIES = ("block", "next")
#: Policies of the continuous-domain agents: 16 discrete headings, or a tanh-squashed Gaussian over the
#: step vector (``learners.gaussian``).  Grid problems have the 8-move policy only ("headings").
POLICIES = ("headings", "gaussian")
#: Settings added after run headers and agent files were first written: :meth:`LearnerConfig.to_dict`
#: leaves them out at their defaults, so those files' headers still match (resume) and still load.
_LATER_FIELDS = ("policy", "gaussian_entropy")


@dataclass(frozen=True)
class LearnerConfig:
    """Hyperparameters of :class:`learners.agents.NaiveAgent` and :class:`learners.agents.DeMPAgent`.

    Parameters
    ----------
    hidden : int
        Width of the two hidden layers of the actor and of each critic.
    gamma : float
        Discount factor of the deceptive MDP, in (0, 1].
    budget : float
        The agent's own cost budget, in multiples of the optimal cost ``C*``: a sampled move that
        would make (cost walked + remaining optimal cost) exceed ``budget · C*`` is not taken, and the
        honest planner finishes the walk.  Must not exceed the protocol's step cap factor (default 8).
    lam : float
        λ, the weight of the regulariser ``KL(O(ζ) ‖ Unif(G))``, entered as ``−λ · KL`` in the
        terminal reward.
    arrival_reward : float
        ``r(G*)``, the reward on arrival at the true goal; the deceptive reward is
        ``(1 − P(G* | ζ)) · r(G*)``.
    alpha : float
        Episode-level learning rate α (plain gradient descent on the SAC actor loss).
    beta : float
        Meta-level learning rate β (DeMP only).
    meta_episodes : int
        M, the episodes per meta-level update (DeMP only).
    inner_steps : int
        Actor steps of each episode-level adaptation (each on the episode's states, or on a fresh replay
        batch with ``actor_data="replay"``).
    actor_optimizer : {"sgd", "adam"}
        The episode-level step: ``θ ← θ − α ∇L`` (the paper's equation), or Adam at learning rate α
        (functional, so DeMP's meta-gradient flows through it; ``learners.meta.FunctionalAdam``).  The
        naive adapter keeps its Adam moments across episodes; DeMP starts them afresh with every block.
    actor_data : {"episode", "replay"}
        Data of the actor loss L(k): the states where the policy chose the move in episode k (the
        paper), or ``batch_size`` states drawn from the replay buffer for every actor step (standard
        SAC practice, CleanRL / Stable-Baselines3).
    mc_mix : float
        Weight m of the Monte-Carlo return in the critics' target, ``y = (1 − m) y_TD + m G_t``
        (mixed Monte-Carlo, Ostrovski et al. 2017): ``G_t`` is the soft discounted return the episode
        actually earned from step t (the terminal deceptive reward reaches every step at once instead
        of one step per bootstrapping pass).  0 is SAC's one-step target.
    first_order : bool
        DeMP's first-order variant: the Hessian terms of the meta-gradient are dropped.
    meta_query : {"block", "next"}
        DeMP's meta-loss L(M) at θ(M): on the policy states of the block's own M episodes, or on the
        states of one more episode walked with θ(M) after the block (the MAML query-set reading; a
        cycle then has M + 1 episodes).
    meta_optimizer : {"sgd", "adam"}
        DeMP's meta-level step on θ(0): ``θ(0) ← θ(0) − β ∇`` (the paper's equation), or Adam at
        learning rate β over the sequence of meta-gradients (MAML's outer loop, Finn et al. 2017, uses
        Adam); its moments persist across blocks.
    meta_carry : bool
        DeMP: start the next block from ``θ(M) − β ∇_{θ(0)} L(M)`` (carry the adaptation forward)
        instead of the meta-updated ``θ(0) − β ∇_{θ(0)} L(M)`` (the paper's Algorithm 1).
    critic_lr, temperature_lr : float
        Adam learning rates of the twin critics and of log α (the SAC temperature).
    init_temperature : float
        Initial SAC temperature α_H.
    target_entropy : float
        Target entropy of the automatic temperature, as a fraction of ``log(number of legal moves)``
        at each state (CleanRL's discrete SAC uses 0.89 of ``log |A|``; an imitation policy needs a
        much smaller target or the temperature drives it to a random walk).
    critic_updates : int
        SAC critic (and temperature) gradient steps after each episode, on replay batches.
    batch_size : int
        Replay batch size.
    buffer_size : int
        Replay capacity in transitions.
    polyak : float
        ρ of the target critics, ``Q̄ ← (1 − ρ) Q̄ + ρ Q`` after every critic step.
    init : {"am", "honest"}
        Teacher of the behaviour cloning.
    bc_starts : int
        Random start cells of the imitation data (besides the problem's own start).
    bc_start_copies : int
        Copies of the problem's own start's teacher paths in the imitation data.
    bc_steps, bc_batch, bc_lr : int, int, float
        Adam steps, batch size and learning rate of the behaviour cloning.
    warm_episodes : int
        Rollouts of the cloned policy per candidate goal for the critics' warm start.
    warm_steps : int
        Regression steps of the critics' warm start.
    warm_prefix : (float, float)
        Prefix range of the cost-based AM observer's prediction in the warm start's terminal reward.
    policy : {"headings", "gaussian"}
        The continuous-domain agents' policy: a categorical one over 16 headings
        (``learners.continuous_agents``), or a tanh-squashed Gaussian over the step vector with SAC for
        continuous actions (``learners.gaussian``).  Grid problems take "headings" only (their 8 moves).
    gaussian_entropy : float
        Target entropy H̄ of the Gaussian policy's automatic temperature, in nats of the squashed
        2-D action (Haarnoja et al. 2018's heuristic ``−dim(A) = −2``); ``target_entropy`` is the
        categorical policies' one.
    """

    hidden: int = 128
    gamma: float = 0.99
    budget: float = 2.0
    lam: float = 0.1
    arrival_reward: float = 1.0
    alpha: float = 1e-3
    beta: float = 1e-4
    meta_episodes: int = 2
    inner_steps: int = 1
    actor_optimizer: str = "sgd"
    actor_data: str = "episode"
    mc_mix: float = 0.0
    first_order: bool = False
    meta_query: str = "block"
    meta_optimizer: str = "sgd"
    meta_carry: bool = False
    critic_lr: float = 3e-4
    temperature_lr: float = 3e-4
    init_temperature: float = 0.02
    target_entropy: float = 0.3
    critic_updates: int = 8
    batch_size: int = 64
    buffer_size: int = 50_000
    polyak: float = 0.005
    init: str = "am"
    bc_starts: int = 120
    bc_start_copies: int = 10
    bc_steps: int = 1500
    bc_batch: int = 256
    bc_lr: float = 1e-3
    warm_episodes: int = 24
    warm_steps: int = 400
    warm_prefix: tuple = (0.4, 0.6)
    policy: str = "headings"
    gaussian_entropy: float = -2.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "warm_prefix", tuple(float(v) for v in self.warm_prefix))
        self.validate()

    def validate(self) -> None:
        """Raise :class:`TrainingError` naming the first bad setting and its valid range."""
        def bad(name, why):
            raise TrainingError(f"learner setting {name}={getattr(self, name)!r} is invalid: {why}")

        for name in ("hidden", "meta_episodes", "inner_steps", "critic_updates", "batch_size", "buffer_size",
                     "bc_steps", "bc_batch", "warm_steps", "warm_episodes", "bc_starts", "bc_start_copies"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int):
                bad(name, "must be an integer")
        for name in ("hidden", "meta_episodes", "inner_steps", "batch_size", "buffer_size", "bc_batch"):
            if getattr(self, name) < 1:
                bad(name, "must be at least 1" + (" (M = 1 is a meta-update after every episode)" if name == "meta_episodes" else ""))
        for name in ("critic_updates", "bc_steps", "warm_steps", "warm_episodes", "bc_starts", "bc_start_copies"):
            if getattr(self, name) < 0:
                bad(name, "must be >= 0")
        floats = ("gamma", "budget", "lam", "arrival_reward", "alpha", "beta", "critic_lr", "temperature_lr",
                  "init_temperature", "target_entropy", "polyak", "bc_lr", "gaussian_entropy")
        for name in floats:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                bad(name, "must be a finite number")
        for name in ("alpha", "beta", "lam", "critic_lr", "temperature_lr", "bc_lr", "target_entropy"):
            if getattr(self, name) < 0:
                bad(name, "must be >= 0 (a learning rate or weight cannot be negative)")
        if not 0 < self.gamma <= 1:
            bad("gamma", "must be in (0, 1]")
        if not 1.0 <= self.budget <= 8.0:
            bad("budget", "must be in [1, 8] x the optimal cost (at most the protocol's default step cap factor)")
        if not self.init_temperature > 0:
            bad("init_temperature", "must be > 0")
        if not 0 <= self.polyak <= 1:
            bad("polyak", "must be in [0, 1]")
        if self.target_entropy > 1:
            bad("target_entropy", "is a fraction of log(number of legal moves): must be in [0, 1]")
        if self.init not in INITS:
            bad("init", f"must be one of {', '.join(INITS)}")
        for name, choices in (("actor_optimizer", ACTOR_OPTIMIZERS), ("actor_data", ACTOR_DATA), ("policy", POLICIES),
                              ("meta_query", META_QUERIES), ("meta_optimizer", ACTOR_OPTIMIZERS)):
            if getattr(self, name) not in choices:
                bad(name, f"must be one of {', '.join(choices)}")
        if not isinstance(self.meta_carry, bool):
            bad("meta_carry", "must be true or false")
        if isinstance(self.mc_mix, bool) or not isinstance(self.mc_mix, (int, float)) or not 0 <= self.mc_mix <= 1:
            bad("mc_mix", "must be in [0, 1] (0: one-step TD targets, 1: Monte-Carlo returns)")
        lo, hi = self.warm_prefix
        if not 0 <= lo <= hi <= 1:
            bad("warm_prefix", "must satisfy 0 <= lo <= hi <= 1")

    def to_dict(self) -> dict:
        d = asdict(self)
        d["warm_prefix"] = list(self.warm_prefix)
        default = LearnerConfig.__dataclass_fields__
        for name in _LATER_FIELDS:  # at their defaults, as in the files written before they existed
            if d[name] == default[name].default:
                del d[name]
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "LearnerConfig":
        names = {f.name for f in fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise TrainingError(f"unknown learner settings {sorted(unknown)}; known: {sorted(names)}")
        return cls(**d)

    def replace(self, **changes) -> "LearnerConfig":
        d = asdict(self)
        d.update(changes)
        return LearnerConfig.from_dict(d)

    @property
    def cycle_episodes(self) -> int:
        """Episodes per DeMP cycle: the block's M episodes, plus the query episode walked with θ(M) when
        ``meta_query="next"`` (:mod:`learners.demp`).  Episode ``e`` (0-based) of a run starts a block —
        it is walked with the block's initial parameters, θ(0) (the carried parameters with
        ``meta_carry``) — when ``e % cycle_episodes == 0``; the others with adapted parameters."""
        return self.meta_episodes + (1 if self.meta_query == "next" else 0)

    def changed_fields(self) -> dict:
        """The fields whose values differ from the defaults, as a dict (JSON-friendly values)."""
        default = asdict(LearnerConfig())
        return {k: v for k, v in asdict(self).items() if v != default[k]}


#: Named settings profiles of the learned agents.  ``paper``: the paper's literal settings (plain SGD
#: episode-level step at α = 1e-3 on the episode's own states, β = 1e-4, M = 2, one inner step, reset to
#: θ(0) after each block) = the defaults of :class:`LearnerConfig`.  ``adaptive``: a learner that
#: measurably learns within 400 episodes, chosen on tuning seeds by the rule in ``results/learning/``.
PROFILES: dict[str, dict] = {
    "paper": {},
    "adaptive": {"actor_optimizer": "adam", "alpha": 3e-4, "actor_data": "replay", "inner_steps": 64,
                 "critic_updates": 32, "batch_size": 128, "mc_mix": 1.0, "gamma": 1.0, "target_entropy": 0.1,
                 "arrival_reward": 3.0},
}


def profile_config(name: str) -> LearnerConfig:
    """The :class:`LearnerConfig` of profile ``name`` (:data:`PROFILES`).

    Raises
    ------
    TrainingError
        Not a known profile (the message lists them).
    """
    if name not in PROFILES:
        raise TrainingError(f"unknown learner profile {name!r}; known: {', '.join(PROFILES)}")
    return LearnerConfig().replace(**PROFILES[name])


# -- settings written in a method name (``demp:M=4``; see dpp.game.registry) ------------------------
#: Short names accepted in a method name besides the field names of :class:`LearnerConfig`.
SETTING_ALIASES = {"M": "meta_episodes"}
#: Settings of DeMP's meta level (refused for the naive adapter, which has none).
META_SETTINGS = ("meta_episodes", "beta", "first_order", "meta_query", "meta_optimizer", "meta_carry")
_TRUE, _FALSE = ("true", "1", "yes"), ("false", "0", "no")


def _convert(name: str, text: str, default):
    """``text`` as the type of the field's default (bool, int, float or str)."""
    t = text.strip()
    if isinstance(default, bool):
        if t.lower() in _TRUE:
            return True
        if t.lower() in _FALSE:
            return False
        raise TrainingError(f"learner setting {name}={text!r} is invalid: must be true or false")
    if isinstance(default, int):
        try:
            return int(t)
        except ValueError:
            raise TrainingError(f"learner setting {name}={text!r} is invalid: must be an integer") from None
    if isinstance(default, float):
        try:
            return float(t)
        except ValueError:
            raise TrainingError(f"learner setting {name}={text!r} is invalid: must be a number") from None
    if isinstance(default, str):
        return t
    raise TrainingError(f"learner setting {name} cannot be given in a method name; set it in Python "
                        f"(LearnerConfig.replace)")


def settings_from_strings(pairs: dict[str, str], refused: tuple[str, ...] = (), why: str = "",
                          base: "LearnerConfig | None" = None) -> dict:
    """Typed and validated :class:`LearnerConfig` overrides from the ``KEY=VALUE`` strings of a method name.

    Parameters
    ----------
    pairs : dict str -> str
        Keys are field names of :class:`LearnerConfig` or :data:`SETTING_ALIASES` (``M``), or
        ``profile`` (a name of :data:`PROFILES`, the base the other keys change).
    refused : tuple of str
        Fields this agent does not take (``why`` says why).
    base : LearnerConfig, optional
        The configuration the overrides apply to when validating (default ``LearnerConfig()``).

    Returns
    -------
    dict
        ``{field: value}``, typed as the field (int, float, bool or str), and ``profile`` when given.

    Raises
    ------
    TrainingError
        An unknown or refused key, a key given twice, a value of the wrong type or out of range
        (the message names the key and the valid choices or range).
    """
    out: dict = {}
    pairs = dict(pairs)
    if "profile" in pairs:  # a named profile is the base the other settings change
        name = pairs.pop("profile").strip()
        base = profile_config(name).replace(**{k: v for k, v in (base or LearnerConfig()).changed_fields().items()})
        out["profile"] = name
    base = base or LearnerConfig()
    defaults = {f.name: getattr(base, f.name) for f in fields(base)}
    for key, text in pairs.items():
        name = SETTING_ALIASES.get(key, key)
        if name not in defaults:
            known = sorted(set(defaults) - {"warm_prefix"}) + sorted(SETTING_ALIASES)
            raise TrainingError(f"unknown learner setting {key!r}; known: {', '.join(known)}")
        if name in refused:
            raise TrainingError(f"learner setting {key!r} does not apply here{why}")
        if name in out:
            raise TrainingError(f"learner setting {name} is given twice")
        out[name] = _convert(name, text, defaults[name])
    base.replace(**{k: v for k, v in out.items() if k != "profile"})  # validates every value (TrainingError names it)
    return out


def naive_settings(pairs: dict[str, str]) -> dict:
    """:func:`settings_from_strings` for the naive adapter (no meta-level settings)."""
    return settings_from_strings(pairs, META_SETTINGS, " (the naive agent has no meta level; use demp)")


def demp_settings(pairs: dict[str, str]) -> dict:
    """:func:`settings_from_strings` for DeMP."""
    return settings_from_strings(pairs)


def demp_fo_settings(pairs: dict[str, str]) -> dict:
    """:func:`settings_from_strings` for DeMP's first-order variant (``first_order`` is fixed)."""
    return settings_from_strings(pairs, ("first_order",), " (demp-fo is first-order by definition; use demp)",
                                 LearnerConfig(first_order=True))


def frozen_settings(pairs: dict[str, str]) -> dict:
    """:func:`settings_from_strings` for the frozen control (its policy never moves: no learning-rate,
    critic or meta-level settings).  ``profile`` is accepted (it changes nothing the frozen agent uses
    but the cloning settings), so ``frozen`` can stand beside any profile's learners."""
    return settings_from_strings(pairs, FROZEN_REFUSED, " (the frozen control never updates its policy)")


#: Settings the frozen control refuses (it never updates its policy).
FROZEN_REFUSED = ("alpha", "beta", "meta_episodes", "first_order", "inner_steps", "actor_optimizer", "actor_data",
                  "mc_mix", "critic_updates", "meta_query", "meta_optimizer", "meta_carry")
