"""The reproduction plans of the paper's experiments (once called profiles) name suites, problems and
agents that exist."""

import dataclasses

import pytest

from dpp.game.experiment import ExperimentSpec
from dpp.game.plans import PAPER, PLANS, QUICK, ReproductionPlan
from dpp.game.registry import agent_factory
from dpp.suites import suite_problems


@pytest.mark.parametrize("name", sorted(PLANS))
def test_a_plan_names_what_exists(name):
    plan = PLANS[name]
    assert plan.name == name
    for suite in plan.suites:
        problems = plan.suite_problems(suite)
        assert problems and set(problems) <= set(suite_problems(suite))
        spec = plan.experiment(suite, plan.methods)  # each experiment of a plan is an ExperimentSpec
        assert isinstance(spec, ExperimentSpec) and list(spec.problems) == problems
        assert (spec.episodes, len(spec.seeds), spec.config.observer) == (plan.episodes, plan.seeds, plan.observer)
    for method in plan.methods:
        agent_factory(method)  # raises UnknownMethodError for a name the registry does not know
    suite_problems(plan.pirate_problem)
    assert all(n >= 0 for n in plan.pirate_interactions) and plan.seeds >= 1 and plan.episodes >= 1


def test_quick_is_a_small_cut_of_paper_and_max_problems_keeps_the_first():
    assert QUICK.suite_problems("drl-49") == ["drl-13", "drl-21"]
    assert len(PAPER.suite_problems("drl-49")) == 8 and PAPER.episodes == 400 and PAPER.seeds == 20
    assert dataclasses.replace(PAPER, max_problems=1).suite_problems("drl-100") == ["drl-29"]


def test_the_older_names_still_import():
    from dpp.game.profiles import PROFILES, ReproductionProfile

    assert ReproductionProfile is ReproductionPlan and PROFILES is PLANS
