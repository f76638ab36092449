"""The reproduction plans under their older names (:mod:`dpp.game.plans`: a "profile" is now only a
learned agent's named settings, ``learners.config.PROFILES``)."""

from __future__ import annotations

from .plans import BASELINES, LEARNER_SETS, PAPER, PLANS, QUICK, ReproductionPlan, methods_with_learners

__all__ = ["ReproductionProfile", "QUICK", "PAPER", "PROFILES", "BASELINES", "LEARNER_SETS", "methods_with_learners"]

#: The older name of :class:`dpp.game.plans.ReproductionPlan`.
ReproductionProfile = ReproductionPlan
#: The older name of :data:`dpp.game.plans.PLANS`.
PROFILES = PLANS
