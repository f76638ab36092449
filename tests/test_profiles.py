"""The profiles of the paper's experiments name suites, problems and agents that exist."""

import dataclasses

import pytest

from dpp.game.profiles import PAPER, PROFILES, QUICK
from dpp.game.registry import agent_factory
from dpp.suites import suite_problems


@pytest.mark.parametrize("name", sorted(PROFILES))
def test_a_profile_names_what_exists(name):
    profile = PROFILES[name]
    assert profile.name == name
    for suite in profile.suites:
        problems = profile.suite_problems(suite)
        assert problems and set(problems) <= set(suite_problems(suite))
    for method in profile.methods:
        agent_factory(method)  # raises UnknownMethodError for a name the registry does not know
    suite_problems(profile.pirate_problem)
    assert all(n >= 0 for n in profile.pirate_interactions) and profile.seeds >= 1 and profile.episodes >= 1


def test_quick_is_a_small_cut_of_paper_and_max_problems_keeps_the_first():
    assert QUICK.suite_problems("drl-49") == ["drl-13", "drl-21"]
    assert len(PAPER.suite_problems("drl-49")) == 8 and PAPER.episodes == 400 and PAPER.seeds == 20
    assert dataclasses.replace(PAPER, max_problems=1).suite_problems("drl-100") == ["drl-29"]
