"""The reproduction plans of the paper's experiments: which suites, methods, seeds, episodes and observer
make the figures and tables (:func:`dpp.game.reproduce.reproduce`), beside the suites (:mod:`dpp.suites`)
and the agents (:mod:`dpp.game.registry`) they name.  Each experiment of a plan is an
:class:`~dpp.game.experiment.ExperimentSpec` (:meth:`ReproductionPlan.experiment`).

(They were called "profiles"; that word now means only a learned agent's named settings,
``learners.config.PROFILES``.  The command line keeps its option names: ``examples/reproduce.py --quick``
/ ``--paper``; :mod:`dpp.game.profiles` keeps the old names as aliases.)

``quick``
    Suite drl-49 restricted to drl-13 and drl-21 (one problem per map), 2 seeds, 60 episodes, the small
    learned observer ``lstm-quick`` (seconds to pretrain; it does not pass the rational-observer check, so
    the runs are flagged and the captions say so), heatmap windows of 15 episodes, pirates after
    10 / 30 / 60 interactions with 40 trials and 1 seed, the ablation of DeMP's M on drl-13.
``paper``
    Suites drl-49 and drl-100 (all 8 problems each), 20 seeds, 400 episodes, the learned observer ``lstm``,
    windows 1-50 and 351-400, pirates after 50 / 200 / 400 interactions with 100 trials for each of 5 seeds
    (observer and agent seeds 0-4), the ablation on drl-49.
"""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["ReproductionPlan", "QUICK", "PAPER", "PLANS", "BASELINES", "LEARNER_SETS", "methods_with_learners"]

#: The static baselines of every reproduction.
BASELINES: tuple[str, ...] = ("honest", "am", "deam")
#: The learned agents of a reproduction by the name of their settings (``examples/reproduce.py
#: --learners``): ``paper``, the paper's literal rates (which hardly move the policy:
#: ``results/learning/``); ``adaptive``, the learners that learn (``learners.config.PROFILES``) with
#: DeMP's meta level as tuned (the meta-loss on the next episode) and its β = 0 control (the same agent
#: without the meta-update), the frozen control beside both.
LEARNER_SETS: dict[str, tuple[str, ...]] = {
    "paper": ("frozen", "naive", "demp"),
    "adaptive": ("frozen", "naive:profile=adaptive", "demp:profile=adaptive:meta_query=next",
                 "demp:profile=adaptive:meta_query=next:beta=0"),
}


def methods_with_learners(learners: str) -> tuple[str, ...]:
    """The baselines and the learned agents of :data:`LEARNER_SETS` ``[learners]``."""
    from dpp.errors import DPPError

    if learners not in LEARNER_SETS:
        raise DPPError(f"unknown learner set {learners!r}; choose one of {', '.join(LEARNER_SETS)}")
    return BASELINES + LEARNER_SETS[learners]


@dataclass(frozen=True)
class ReproductionPlan:
    """What :func:`dpp.game.reproduce.reproduce` runs: the experiments behind the paper's figures and tables.

    ``QUICK`` makes every figure in minutes, ``PAPER`` is the paper's grid (:data:`PLANS`);
    ``dataclasses.replace`` changes single fields (``examples/reproduce.py`` does so from its options).
    """

    name: str
    suites: tuple[str, ...]
    problems: dict = field(default_factory=dict)  # suite -> the problems kept (missing: all of the suite)
    max_problems: int | None = None  # keep the first N problems of each suite
    seeds: int = 2
    episodes: int = 60
    observer: str = "lstm-quick"
    methods: tuple[str, ...] = ("honest", "am", "deam", "frozen", "naive", "demp")  # = methods_with_learners("paper")
    window: int = 15  # episodes of each heatmap window
    smooth: int = 5  # moving average of the P(G*|ζ) curves
    ablation_m: tuple[int, ...] = (1, 2, 4, 8)
    ablation_problems: tuple[str, ...] | None = ("drl-13",)  # None: the first suite's problems
    pirate_problem: str = "pirate-49"
    pirate_seeds: int = 1
    pirate_interactions: tuple[int, ...] = (10, 30, 60)
    pirate_trials: int = 40
    waypoints: int = 16
    learner_settings: str = ""  # appended to every learned method (smoke runs: tiny networks)

    def suite_problems(self, suite: str) -> list[str]:
        """The problems of ``suite`` this plan runs (:attr:`problems`, then :attr:`max_problems`)."""
        from dpp.suites import suite_problems

        names = list(self.problems.get(suite) or suite_problems(suite))
        return names[: self.max_problems] if self.max_problems else names

    def experiment(self, suite: str, methods, problems=None):
        """The :class:`~dpp.game.experiment.ExperimentSpec` of ``methods`` on ``suite`` in this plan: its
        seeds, episodes and observer, the suite's problems of :meth:`suite_problems` unless ``problems``."""
        from .experiment import ExperimentConfig, ExperimentSpec

        return ExperimentSpec(suite, methods, self.seeds, self.episodes,
                              self.suite_problems(suite) if problems is None else problems,
                              ExperimentConfig(observer=self.observer))


QUICK = ReproductionPlan("quick", ("drl-49",), {"drl-49": ("drl-13", "drl-21")})
PAPER = ReproductionPlan("paper", ("drl-49", "drl-100"), {}, None, 20, 400, "lstm", window=50, smooth=10,
                            ablation_problems=None, pirate_interactions=(50, 200, 400), pirate_trials=100, pirate_seeds=5)

#: The plans by name.
PLANS: dict[str, ReproductionPlan] = {p.name: p for p in (QUICK, PAPER)}
