"""The learned agents on continuous problems: 16 headings through the discrete SAC, DeMP's updates."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from dpp.continuous import PointTrajectory
from dpp.errors import DPPError
from dpp.game.protocol import run_rdpp
from dpp.game.registry import make_agent, make_cost_observer
from dpp.builtin_problems import builtin_problem
from learners.agents import NaiveAgent
from learners.continuous_agents import (
    N_HEADINGS,
    HeadingFeatures,
    Headings,
    heading_imitation_data,
    heading_n_features,
    heading_rollout,
)
from learners.demp import DeMPAgent
from learners.factories import HeadingNaiveAgent
from learners.networks import NumpyPolicy

CHEAP = "hidden=16:bc_steps=40:bc_starts=1:bc_start_copies=1:warm_episodes=1:warm_steps=4:critic_updates=2"

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def problem():
    return builtin_problem("drl-13-c")


def test_the_registry_builds_heading_agents_on_continuous_problems(problem):
    naive = make_agent(f"naive:{CHEAP}", problem, 0)
    demp = make_agent(f"demp:M=2:{CHEAP}", problem, 0)
    fo = make_agent(f"demp-fo:{CHEAP}", problem, 0)
    assert isinstance(naive, NaiveAgent) and isinstance(demp, DeMPAgent) and fo.name == "demp-fo"
    assert all(isinstance(a.action, Headings) for a in (naive, demp, fo))
    assert (naive.record_class, demp.record_class) == ("HeadingNaiveAgent", "HeadingDeMPAgent")  # as in the records
    assert naive.learner.actor.l3.out_features == N_HEADINGS and naive.buffer.masks.shape[1] == N_HEADINGS
    assert naive.n_features == heading_n_features(problem.n_goals) == 3 + 2 * 5 + 16 * 6
    grid = make_agent(f"naive:{CHEAP}", builtin_problem("drl-13"), 0)
    assert grid.record_class == "NaiveAgent" and type(grid.action).__name__ == "GridMoves"  # the grid's own moves
    with pytest.raises(DPPError, match="continuous problems"):
        HeadingNaiveAgent(builtin_problem("drl-13"))


def test_rollouts_follow_headings_and_end_on_the_goal_within_the_budget(problem):
    agent = make_agent(f"naive:{CHEAP}", problem, 0)
    table = HeadingFeatures(problem, problem.start, problem.true_goal, agent.config.budget)
    for seed in range(3):
        ep = heading_rollout(table, agent._policy, np.random.default_rng(seed))
        traj = PointTrajectory.from_points(ep.points)
        traj.validate(problem.world, problem.step)
        assert traj.end == problem.real_goal
        assert traj.cost() <= agent.config.budget * problem.optimal_cost() + 1e-6
        steps = np.diff(ep.points[: ep.policy_steps + 1], axis=0)
        want = problem.step * np.stack([np.cos(2 * np.pi * ep.actions / N_HEADINGS),
                                        np.sin(2 * np.pi * ep.actions / N_HEADINGS)], axis=1)
        assert np.allclose(steps, want, atol=1e-12)  # every policy step is a full step along its heading
        assert ep.states.shape == (ep.policy_steps + 1, agent.n_features)
        assert np.all(ep.masks[np.arange(ep.policy_steps), ep.actions])  # only legal headings


def test_imitation_labels_are_the_nearest_legal_headings(problem):
    data = heading_imitation_data(problem, [problem.start], budget=2.0)
    assert data.n_walks == problem.n_goals and data.states.shape[1] == heading_n_features(problem.n_goals)
    assert np.all(data.masks[np.arange(len(data.actions)), data.actions])
    # behaviour cloning fits them: a few hundred steps agree with most labels, far above chance
    agent = HeadingNaiveAgent(problem, config=make_agent(f"naive:{CHEAP}", problem, 0).config.replace(
        bc_steps=400, bc_starts=0), seed=1)
    chance = float(np.mean(1.0 / data.masks.sum(axis=1)))
    assert agent.pretrain_report["bc_agreement"] > max(0.5, 5 * chance), agent.pretrain_report


def test_a_continuous_learned_run_resumes_deterministically(problem, tmp_path):
    out = tmp_path / "demp.jsonl"
    obs = make_cost_observer("am", problem)
    ref = run_rdpp(problem, make_agent(f"demp:M=2:{CHEAP}", problem, 0), obs, episodes=6, seed=3)
    run_rdpp(problem, make_agent(f"demp:M=2:{CHEAP}", problem, 0), obs, episodes=3, seed=3, out_path=out)
    resumed = run_rdpp(problem, make_agent(f"demp:M=2:{CHEAP}", problem, 0), obs, episodes=6, seed=3, out_path=out)
    assert [r.to_dict()["points"] for r in resumed] == [r.to_dict()["points"] for r in ref]
    assert all(r.trajectory.end == problem.real_goal for r in ref)
    assert ref[0].info["policy_steps"] > 0 and "bc_agreement" in ref[0].info


def test_the_agents_learn_and_clone(problem):
    agent = make_agent(f"demp:M=2:{CHEAP}", problem, 0)
    before = {k: v.clone() for k, v in agent.learner.theta.items()}
    run_rdpp(problem, agent, make_cost_observer("am", problem), episodes=2, seed=0)
    assert agent.episodes == 2 and len(agent.meta_log) == 1  # M = 2: one meta-update
    assert any(not torch.equal(before[k], agent.learner.theta[k]) for k in before)
    copy = agent.clone()
    assert type(copy) is DeMPAgent and isinstance(copy.action, Headings) and copy.episodes == 2
    x = np.zeros(agent.n_features)
    m = np.ones(N_HEADINGS, dtype=bool)
    assert np.allclose(NumpyPolicy(copy.learner.theta).probs(x, m), NumpyPolicy(agent.learner.theta).probs(x, m))
    assert math.isfinite(agent.learner.alpha)
