"""One learned agent, its action space a strategy: the domain's choice in one place, the old class names
in headers and agent files, no multiple inheritance among the learners' classes."""

from __future__ import annotations

import importlib
import inspect
import pkgutil

import pytest

import learners
from dpp.builtin_problems import builtin_problem
from dpp.continuous import ContinuousProblem
from dpp.errors import DPPError, TrainingError
from learners import DeMPAgent, FrozenAgent, LearnerConfig, NaiveAgent, SACAgent, load_agent
from learners.action_space import GridMoves
from learners.actions import action_strategy
from learners.continuous_agents import Headings
from learners.factories import GaussianDeMPAgent, HeadingNaiveAgent, make_naive
from learners.gaussian import GaussianSteps

GAUSSIAN = LearnerConfig(policy="gaussian", hidden=8)


@pytest.fixture(scope="module")
def grid():
    return builtin_problem("drl-13")


@pytest.fixture(scope="module")
def plane():
    return builtin_problem("drl-13-c")


def test_the_domain_and_the_policy_setting_choose_the_action_space(grid, plane):
    assert type(action_strategy(grid, LearnerConfig())) is GridMoves
    assert type(action_strategy(plane, LearnerConfig())) is Headings
    assert type(action_strategy(plane, GAUSSIAN)) is GaussianSteps
    with pytest.raises(DPPError, match="grid problem"):
        action_strategy(grid, GAUSSIAN)
    with pytest.raises(DPPError, match="continuous problems"):
        Headings(grid, LearnerConfig())
    with pytest.raises(DPPError, match="policy"):  # an action space given by hand must fit the settings
        NaiveAgent(plane, LearnerConfig(hidden=8), pretrain=False, action=GaussianSteps(plane, GAUSSIAN))


def test_every_update_rule_acts_through_every_action_space(grid, plane):
    for problem, config, prefix in ((grid, LearnerConfig(hidden=8), ""), (plane, LearnerConfig(hidden=8), "Heading"),
                                    (plane, GAUSSIAN, "Gaussian")):
        for klass in (NaiveAgent, FrozenAgent, DeMPAgent):
            agent = klass(problem, config, seed=0, pretrain=False)
            assert agent.record_class == prefix + klass.__name__ == agent.describe()["class"]
            assert agent.head is agent.action.head and agent.n_features == agent.action.n_features
    assert type(HeadingNaiveAgent(plane, LearnerConfig(hidden=8), pretrain=False)) is NaiveAgent
    assert GaussianDeMPAgent(plane, GAUSSIAN, pretrain=False).record_class == "GaussianDeMPAgent"


def test_agent_files_keep_their_class_names_and_load_into_the_right_rule(plane, tmp_path):
    agent = DeMPAgent(plane, GAUSSIAN, seed=2, pretrain=False)
    path = tmp_path / "a.pt"
    agent.save(path)
    back = load_agent(path, plane)
    assert type(back) is DeMPAgent and type(back.action) is GaussianSteps and back.seed == 2
    assert SACAgent.load(path, plane).record_class == "GaussianDeMPAgent"
    with pytest.raises(TrainingError, match="holds a GaussianDeMPAgent, not a GaussianNaiveAgent"):
        NaiveAgent.load(path, plane)
    with pytest.raises(TrainingError, match="another problem"):
        load_agent(path, builtin_problem("drl-13"))
    with pytest.raises(TrainingError, match="another problem"):
        load_agent(path, ContinuousProblem(plane.world, (17.5, 18.0), plane.goals, 0, plane.step))  # another start


def test_the_factories_build_the_agent_of_either_domain(grid, plane):
    assert type(make_naive(grid, 0, hidden=8, bc_steps=1, bc_starts=1, warm_steps=0).action) is GridMoves
    assert type(make_naive(plane, 0, hidden=8, bc_steps=1, bc_starts=1, warm_steps=0).action) is Headings


def test_no_class_of_the_learners_has_two_bases():
    for mod in pkgutil.iter_modules(learners.__path__):
        module = importlib.import_module(f"learners.{mod.name}")
        for name, cls in inspect.getmembers(module, inspect.isclass):
            if cls.__module__ == module.__name__:
                assert len(cls.__bases__) == 1, f"learners.{mod.name}.{name} has bases {cls.__bases__}"
