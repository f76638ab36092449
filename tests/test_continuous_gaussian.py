"""The tanh-squashed Gaussian policy over the step vector (learners.gaussian): its density against the
change of variables, its losses' gradients and DeMP's meta-gradient against finite differences, its
walks (free, on the goal, within the budget), determinism, resume, and that it learns."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from torch.func import functional_call

from dpp.builtin_problems import builtin_problem
from dpp.continuous import PointTrajectory
from dpp.errors import DPPError
from dpp.game.protocol import run_rdpp
from dpp.game.registry import UnknownMethodError, make_agent, make_cost_observer
from learners.agents import FrozenAgent, NaiveAgent
from learners.continuous_agents import HeadingFeatures, Headings
from learners.demp import DeMPAgent
from learners.factories import HeadingNaiveAgent
from learners.gaussian import (
    FULL_STEP_RADIUS,
    MIN_STEP_FRACTION,
    GaussianSteps,
    GaussianSACLearner,
    action_of_step,
    gaussian_divergence,
    gaussian_head,
    gaussian_rollout,
    squashed_log_prob,
    squashed_sample,
    step_vector,
)
from learners.meta import flatten, leaf_copy, meta_gradient, meta_objective
from learners.networks import NumpyPolicy

CHEAP = "hidden=16:bc_steps=40:bc_starts=1:bc_start_copies=1:warm_episodes=1:warm_steps=4:critic_updates=2"

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def problem():
    return builtin_problem("drl-13-c")


@pytest.fixture(scope="module")
def naive(problem):
    return make_agent(f"naive:policy=gaussian:{CHEAP}", problem, 0)


# -- the density ---------------------------------------------------------------------------------------
def test_squashed_log_prob_is_the_change_of_variables_density():
    mean = torch.tensor([[0.4, -1.1]], dtype=torch.float64)
    log_std = torch.tensor([[math.log(0.7), math.log(0.4)]], dtype=torch.float64)
    # an independent implementation of the same density: torch.distributions' tanh transform
    ref = torch.distributions.TransformedDistribution(
        torch.distributions.Normal(mean, log_std.exp()), [torch.distributions.transforms.TanhTransform()])
    u = torch.randn(1000, 2, dtype=torch.float64, generator=torch.Generator().manual_seed(1)) * 2.0
    a = torch.tanh(u).clamp(-1 + 1e-12, 1 - 1e-12)
    got = squashed_log_prob(mean, log_std, u)
    mask = a.abs().max(dim=1).values < 1 - 1e-9  # torch's atanh loses the tails
    torch.testing.assert_close(got[mask], ref.log_prob(a[mask]).sum(-1), rtol=1e-8, atol=1e-8)
    # integrates to 1 over (-1, 1)^2 (midpoint rule in a), and the samples' histogram follows it
    n = 400
    edges = np.linspace(-1, 1, n + 1)
    mid = torch.from_numpy(0.5 * (edges[1:] + edges[:-1]))
    A = torch.stack(torch.meshgrid(mid, mid, indexing="ij"), dim=-1).reshape(-1, 2)
    dens = squashed_log_prob(mean, log_std, torch.atanh(A)).exp().reshape(n, n)
    cell = (2.0 / n) ** 2
    assert float(dens.sum() * cell) == pytest.approx(1.0, abs=2e-3)
    noise = torch.randn(200_000, 2, dtype=torch.float64, generator=torch.Generator().manual_seed(2))
    samples, logp = squashed_sample(mean.expand(len(noise), 2), log_std.expand(len(noise), 2), noise)
    torch.testing.assert_close(logp, squashed_log_prob(mean, log_std, torch.atanh(samples.clamp(-1 + 1e-15, 1 - 1e-15))),
                               rtol=1e-6, atol=1e-6)
    coarse = 8
    hist, _, _ = np.histogram2d(samples[:, 0].numpy(), samples[:, 1].numpy(), bins=coarse, range=[[-1, 1], [-1, 1]])
    freq = hist / len(noise)
    want = dens.reshape(coarse, n // coarse, coarse, n // coarse).sum(dim=(1, 3)).numpy() * cell
    se = np.sqrt(np.maximum(want * (1 - want), 1e-12) / len(noise))
    assert np.all(np.abs(freq - want) <= 5 * se + 2e-3), np.abs(freq - want).max()


def test_step_vectors_are_at_most_one_step_and_the_labels_invert_them():
    rng = np.random.default_rng(0)
    a = np.tanh(rng.normal(0, 2, size=(5000, 2)))
    v = step_vector(a, 0.8)
    length = np.hypot(*v.T)
    assert np.all(length <= 0.8 + 1e-12) and np.all(length >= MIN_STEP_FRACTION * 0.8 - 1e-12)
    full = np.abs(a).max(axis=1) >= FULL_STEP_RADIUS
    assert np.allclose(length[full], 0.8)
    cos = np.sum(v * a, axis=1) / (length * np.hypot(*a.T))
    assert np.allclose(cos, 1.0)  # along a
    steps = rng.normal(size=(500, 2))
    steps *= (rng.uniform(0.5, 1.0, size=500) * 0.8 / np.hypot(*steps.T))[:, None]
    labels = action_of_step(steps, 0.8)
    assert np.abs(labels).max() <= FULL_STEP_RADIUS + 1e-12
    assert np.allclose(step_vector(labels, 0.8), steps)


# -- gradients against finite differences ---------------------------------------------------------------
def _learner_and_batches():
    learner = GaussianSACLearner(n_features=4, hidden=5, seed=3, init_temperature=0.3, dtype=torch.float64)
    g = torch.Generator().manual_seed(0)

    def batch(n):
        return learner.actor_batch(torch.randn(n, 4, generator=g, dtype=torch.float64), torch.ones(n, 16, dtype=torch.bool))

    return learner, [batch(6), batch(5)], batch(9)


def _fd(objective, theta0, eps=1e-6):
    base = flatten(theta0).detach()
    shapes = [(k, v.shape, v.numel()) for k, v in theta0.items()]

    def at(vec):
        p, i = {}, 0
        for k, shape, n in shapes:
            p[k] = vec[i: i + n].reshape(shape).clone().requires_grad_(True)
            i += n
        return float(objective(p))

    fd = torch.empty_like(base)
    for i in range(base.numel()):
        e = torch.zeros_like(base)
        e[i] = eps
        fd[i] = (at(base + e) - at(base - e)) / (2 * eps)
    return fd


def test_reparameterised_actor_loss_gradient_equals_finite_differences():
    learner, (b, _), _ = _learner_and_batches()
    theta = leaf_copy(learner.theta)
    loss = learner.loss(theta, b)
    # the loss is the formula: alpha log pi(a|s) - min_i Q_i(s, a) at a = tanh(mu + sigma eps)
    mean, log_std = gaussian_head(functional_call(learner.actor, theta, (b.states,)))
    a, logp = squashed_sample(mean, log_std, b.noise)
    q = learner.critics(torch.cat([b.states, a], -1))[..., 0].amin(dim=0)
    assert float(loss.detach()) == pytest.approx(float((b.alpha * logp - q).mean().detach()), rel=1e-12)
    grad = flatten(dict(zip(theta, torch.autograd.grad(loss, list(theta.values())))))
    fd = _fd(lambda p: learner.loss(p, b).detach(), theta)
    assert float((grad - fd).norm() / fd.norm()) < 1e-6
    # the critic snapshot is data: a later critic step does not change the batch's loss
    before = float(learner.loss(theta, b).detach())
    with torch.no_grad():
        for p in learner.critics.parameters():
            p.add_(1.0)
    assert float(learner.loss(theta, b).detach()) == before


def test_demp_meta_gradient_through_two_inner_steps_equals_finite_differences():
    learner, batches, meta = _learner_and_batches()
    theta0 = leaf_copy(learner.theta)
    lr = 0.5
    g2 = flatten(meta_gradient(theta0, learner.loss, batches, meta, lr, 1))
    g1 = flatten(meta_gradient(theta0, learner.loss, batches, meta, lr, 1, first_order=True))
    fd = _fd(lambda p: meta_objective(p, learner.loss, batches, meta, lr, 1)[0].detach(), theta0)
    assert float((g2 - fd).norm() / fd.norm()) < 1e-5
    assert float((g1 - fd).norm() / fd.norm()) > 1e-3  # the Hessian terms matter


def test_kl_is_the_closed_form_and_tv_its_monte_carlo_estimate():
    learner, (b, _), _ = _learner_and_batches()
    other = {k: v * 1.3 for k, v in learner.theta.items()}
    kl, tv = gaussian_divergence(learner, learner.theta, other, b.states.numpy(), n_samples=20_000)
    mp, lp = learner.policy(b.states)
    mq, lq = learner.policy(b.states, None, other)
    p = torch.distributions.Normal(mp, lp.exp())
    q = torch.distributions.Normal(mq, lq.exp())
    assert kl == pytest.approx(float(torch.distributions.kl_divergence(p, q).sum(-1).mean()), rel=1e-9)
    # TV of the 2-D Gaussians by a fine grid in u, per state
    tvs = []
    for i in range(len(b)):
        lo, hi = (torch.minimum(mp[i] - 6 * lp[i].exp(), mq[i] - 6 * lq[i].exp()),
                  torch.maximum(mp[i] + 6 * lp[i].exp(), mq[i] + 6 * lq[i].exp()))
        xs = [torch.linspace(float(lo[j]), float(hi[j]), 600, dtype=torch.float64) for j in range(2)]
        U = torch.stack(torch.meshgrid(*xs, indexing="ij"), -1)
        dp = torch.distributions.Normal(mp[i], lp[i].exp()).log_prob(U).sum(-1).exp()
        dq = torch.distributions.Normal(mq[i], lq[i].exp()).log_prob(U).sum(-1).exp()
        area = float((xs[0][1] - xs[0][0]) * (xs[1][1] - xs[1][0]))
        tvs.append(0.5 * float((dp - dq).abs().sum()) * area)
    assert tv == pytest.approx(float(np.mean(tvs)), abs=0.01)
    assert gaussian_divergence(learner, learner.theta, learner.theta, b.states.numpy()) == (0.0, 0.0)


# -- walks -------------------------------------------------------------------------------------------------
def _check_walk(problem, ep, budget):
    traj = PointTrajectory.from_points(ep.points)
    traj.validate(problem.world, problem.step)  # every point and segment free, every step <= l
    assert traj.end == problem.real_goal
    assert traj.cost() <= budget * problem.optimal_cost() + 1e-6
    lengths = np.hypot(*np.diff(ep.points[: ep.policy_steps + 1], axis=0).T)
    assert np.all(lengths >= MIN_STEP_FRACTION * problem.step - 1e-6)


def test_every_walk_ends_on_the_true_goal_free_and_within_the_budget(problem, naive):
    table = HeadingFeatures(problem, problem.start, problem.true_goal, naive.config.budget)
    for seed in range(4):
        ep = gaussian_rollout(table, naive._policy, np.random.default_rng(seed))
        assert ep.policy_steps > 0 and ep.states.shape == (ep.policy_steps + 1, naive.n_features)
        _check_walk(problem, ep, naive.config.budget)
    # a policy that always heads +x at full step runs into walls: its steps are shortened, the walk stays legal
    theta = {k: torch.zeros_like(v) for k, v in naive.learner.theta.items()}
    theta["l3.bias"] = torch.tensor([3.0, 0.0, -20.0, -20.0])
    for goal in range(problem.n_goals):
        for budget in (1.2, 2.0):
            t = HeadingFeatures(problem, problem.start, goal, budget)
            ep = gaussian_rollout(t, NumpyPolicy(theta), np.random.default_rng(0))
            _check_walk(problem.with_true_goal(goal), ep, budget)
    walls = [gaussian_rollout(HeadingFeatures(problem, s, g, 8.0), NumpyPolicy(theta), np.random.default_rng(0))
             for g in range(problem.n_goals) for s in [problem.start, (3.5, 3.5), (20.5, 30.5)]
             if problem.world.point_free(s)]
    assert sum(ep.shortened for ep in walls) > 0


# -- determinism, resume ---------------------------------------------------------------------------------
def test_same_seed_same_walks_and_a_ten_episode_run_resumes_deterministically(problem, tmp_path):
    obs = make_cost_observer("am", problem)
    method = f"demp:policy=gaussian:M=3:{CHEAP}"
    ref = run_rdpp(problem, make_agent(method, problem, 0), obs, episodes=10, seed=3)
    again = run_rdpp(problem, make_agent(method, problem, 0), obs, episodes=4, seed=3)
    assert [r.to_dict()["points"] for r in again] == [r.to_dict()["points"] for r in ref[:4]]
    out = tmp_path / "run.jsonl"
    run_rdpp(problem, make_agent(method, problem, 0), obs, episodes=5, seed=3, out_path=out)  # stops mid-block
    resumed = run_rdpp(problem, make_agent(method, problem, 0), obs, episodes=10, seed=3, out_path=out)
    assert [r.to_dict()["points"] for r in resumed] == [r.to_dict()["points"] for r in ref]
    assert [r.info.get("meta_grad_norm") for r in resumed] == [r.info.get("meta_grad_norm") for r in ref]
    info = ref[0].info
    assert info["policy_steps"] > 0 and "bc_agreement" in info and info["kl_init"] == 0.0
    assert any(r.info.get("meta_grad_norm") for r in ref) and ref[-1].info["kl_init"] > 0


def test_agents_by_name_clone_and_bad_settings(problem, naive):
    assert isinstance(naive, NaiveAgent) and isinstance(naive.action, GaussianSteps) and naive.learner.actor.l3.out_features == 4
    assert naive.buffer.actions.shape[1] == 2 and naive.describe()["policy"] == "gaussian"
    frozen = make_agent(f"frozen:policy=gaussian:{CHEAP.replace(':critic_updates=2', '')}", problem, 0)
    assert isinstance(frozen, FrozenAgent) and frozen.record_class == "GaussianFrozenAgent"
    assert all(torch.equal(frozen.learner.theta[k], naive.learner.theta[k]) for k in naive.learner.theta)  # same θ(0)
    fo = make_agent(f"demp-fo:policy=gaussian:{CHEAP}", problem, 0)
    assert isinstance(fo, DeMPAgent) and isinstance(fo.action, GaussianSteps) and fo.name == "demp-fo"
    assert isinstance(make_agent(f"naive:{CHEAP}", problem, 0).action, Headings)  # headings by default
    copy = naive.clone()
    assert type(copy) is NaiveAgent and copy.record_class == "GaussianNaiveAgent" and copy.learner.n_actor_batches == naive.learner.n_actor_batches
    with pytest.raises(DPPError, match="grid problem"):
        make_agent(f"naive:policy=gaussian:{CHEAP}", builtin_problem("drl-13"), 0)
    with pytest.raises(UnknownMethodError, match="policy"):
        make_agent("naive:policy=beta", problem, 0)
    with pytest.raises(DPPError, match="policy"):
        HeadingNaiveAgent(problem, naive.config)
