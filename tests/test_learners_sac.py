"""Discrete SAC losses against hand computations; features, rollouts and the meta-gradient against
independent oracles (the AM observer's Q-differences, central finite differences)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from dpp import GridMap, Problem, TrainingError
from dpp.trajectory import Trajectory
from learners.buffer import ReplayBuffer
from learners.features import StateFeatures, feature_names, n_features
from learners.meta import (FunctionalAdam, adapt, adapt_sequence, alignment, flatten, leaf_copy, meta_gradient,
                           meta_objective)
from learners.networks import NumpyPolicy, make_mlp
from learners.rollout import rollout
from learners.sac import (ActorBatch, ActorLoss, SACLearner, actor_objective, check_finite, critic_loss, critic_target,
                          masked_log_probs, soft_state_value, temperature_loss, entropy_targets)
from observers.cost_based import divergence
from planners import am_path

pytestmark = pytest.mark.usefixtures("one_torch_thread")

MAP = """\
..........
..........
...@@@@...
..........
..@....@..
..@....@..
..........
...@@@@...
..........
.........."""


@pytest.fixture(scope="module")
def problem():
    return Problem(GridMap.from_string(MAP), (0, 9), [(9, 0), (0, 0), (9, 9)], true_goal=0)


# -- the losses, by hand -------------------------------------------------------------------------
def _np_masked(logits, mask):
    out_p, out_lp = np.zeros_like(logits), np.zeros_like(logits)
    for i in range(logits.shape[0]):
        legal = np.flatnonzero(mask[i])
        z = logits[i, legal] - logits[i, legal].max()
        lp = z - math.log(np.exp(z).sum())
        out_p[i, legal] = np.exp(lp)
        out_lp[i, legal] = lp
    return out_p, out_lp


@pytest.fixture
def tiny():
    g = np.random.default_rng(3)
    logits = g.normal(size=(4, 8))
    mask = np.ones((4, 8), bool)
    mask[0, [1, 4]] = False
    mask[2, :6] = False
    mask[3, 7] = False
    q = g.normal(size=(4, 8))
    return logits, mask, q


def test_masked_softmax_gives_exact_zeros_and_no_nan(tiny):
    logits, mask, _ = tiny
    p, lp = masked_log_probs(torch.tensor(logits), torch.tensor(mask))
    ep, elp = _np_masked(logits, mask)
    assert np.array_equal(p.numpy()[~mask], np.zeros((~mask).sum()))
    np.testing.assert_allclose(p.numpy(), ep, atol=1e-12)
    np.testing.assert_allclose(lp.numpy(), elp, atol=1e-12)
    assert torch.isfinite(p * lp).all()


def test_each_sac_loss_matches_a_hand_computation(tiny):
    logits, mask, q = tiny
    alpha, gamma = 0.3, 0.9
    p, lp = _np_masked(logits, mask)
    tp, tlp = masked_log_probs(torch.tensor(logits), torch.tensor(mask))
    # soft state value V = Σ_a π (Q − α log π)
    v = [sum(p[i, a] * (q[i, a] - alpha * lp[i, a]) for a in range(8) if mask[i, a]) for i in range(4)]
    np.testing.assert_allclose(soft_state_value(tp, tlp, torch.tensor(q), alpha).numpy(), v, atol=1e-12)
    # critic target y = r + γ (1 − done) V(s')
    r, done = np.array([0.1, -0.2, 1.5, 0.0]), np.array([0.0, 0.0, 1.0, 0.0])
    y = critic_target(torch.tensor(r), torch.tensor(done), gamma, torch.tensor(v))
    np.testing.assert_allclose(y.numpy(), r + gamma * (1 - done) * np.array(v), atol=1e-12)
    assert not y.requires_grad
    # critic loss Σ_i ½ mean (Q_i(s, a) − y)²
    q1, q2 = np.array([0.5, 0.1, 1.0, -1.0]), np.array([0.4, 0.3, 1.2, -0.8])
    want = 0.5 * np.mean((q1 - y.numpy()) ** 2) + 0.5 * np.mean((q2 - y.numpy()) ** 2)
    assert float(critic_loss(torch.tensor(q1), torch.tensor(q2), y)) == pytest.approx(want, abs=1e-12)
    # actor loss mean_s Σ_a π (α log π − Q)
    want = np.mean([sum(p[i, a] * (alpha * lp[i, a] - q[i, a]) for a in range(8) if mask[i, a]) for i in range(4)])
    assert float(actor_objective(tp, tlp, torch.tensor(q), alpha)) == pytest.approx(want, abs=1e-12)
    # temperature loss mean_s Σ_a π (−α (log π + H̄(s))), H̄ = κ log n_legal, and its gradient in log α
    kappa = 0.4
    hbar = kappa * np.log(mask.sum(axis=1))
    log_a = torch.tensor(math.log(alpha), dtype=torch.float64, requires_grad=True)
    loss = temperature_loss(log_a, tp, tlp, entropy_targets(torch.tensor(mask), kappa, torch.float64))
    per = [sum(p[i, a] * (-alpha * (lp[i, a] + hbar[i])) for a in range(8) if mask[i, a]) for i in range(4)]
    assert float(loss.detach()) == pytest.approx(np.mean(per), abs=1e-12)
    loss.backward()
    assert float(log_a.grad) == pytest.approx(np.mean(per), abs=1e-12)  # d/dlogα of −α(...) is −α(...)


def test_critic_step_minimises_the_hand_computed_td_loss():
    torch.manual_seed(0)
    L = SACLearner(5, 6, seed=1, init_temperature=0.2, gamma=0.95, dtype=torch.float64)
    g = np.random.default_rng(0)
    buf = ReplayBuffer(10, 5, torch.float64)
    n = 6
    masks = np.ones((n, 8), bool)
    masks[:, 0] = False
    buf.add(g.random((n, 5)).astype(np.float32), g.integers(1, 8, n), g.normal(size=n), g.random((n, 5)).astype(np.float32),
            (g.random(n) < 0.3).astype(float), masks, masks)
    b = buf.sample(8, np.random.default_rng(1))
    with torch.no_grad():
        s, s2 = b["states"], b["next_states"]
        logits2 = L.actor(s2).numpy()
        p2, lp2 = _np_masked(logits2, b["next_masks"].numpy())
        qt = L.critics_target(s2).numpy()
        qbar = np.minimum(qt[0], qt[1])
        v2 = (p2 * (qbar - 0.2 * lp2)).sum(axis=1)
        y = b["rewards"].numpy() + 0.95 * (1 - b["dones"].numpy()) * v2
        a = b["actions"].numpy()
        q1, q2 = (q.numpy()[np.arange(8), a] for q in L.q_values(s))
        want = 0.5 * np.mean((q1 - y) ** 2) + 0.5 * np.mean((q2 - y) ** 2)
    assert L.critic_step(b) == pytest.approx(want, rel=1e-10)


def test_nan_in_a_loss_is_a_training_error():
    with pytest.raises(TrainingError, match="diverged"):
        check_finite(torch.tensor(float("nan")), "SAC critic loss")
    L = SACLearner(5, 4, seed=0)
    L.theta = {k: torch.full_like(v, float("nan")) for k, v in L.theta.items()}
    batch = L.actor_batch(torch.rand(3, 5), torch.ones(3, 8, dtype=torch.bool))
    with pytest.raises(TrainingError, match="actor loss"):
        adapt(leaf_copy(L.theta), L.loss, batch, 1e-3)


# -- features and rollouts -----------------------------------------------------------------------
def test_features_match_the_am_observer_divergence_and_q_differences(problem):
    t = StateFeatures(problem)
    path = am_path(problem)
    flat = path.flat(problem.grid)
    states, masks = t.along(flat, path.actions)
    assert states.shape == (len(path) + 1, n_features(3)) == (len(path) + 1, len(feature_names(3)))
    delta = divergence(problem, path)[:, t.order]  # the AM observer's Δ_g, in feature order
    np.testing.assert_allclose(states[:, -3:], -delta / t.optimal_cost, atol=1e-6)
    k = 2 + 3
    step = states[:-1, k: k + 24].reshape(-1, 8, 3)[np.arange(len(path)), path.actions]
    np.testing.assert_allclose(np.cumsum(step, axis=0), -delta[1:], atol=1e-5)
    np.testing.assert_allclose(states[0, 2:5], 1.0)  # cost-to-go / cost from the start
    assert states[-1, 2] == 0.0 and masks[flat[:-1] * 0 + np.arange(len(path)), path.actions].all()
    one = t.state(int(flat[3]), float(path.prefix(3).cost(problem.diagonal_cost)), -delta[3])
    np.testing.assert_allclose(one, states[3], atol=1e-6)


def test_rollout_reaches_the_goal_within_the_budget_and_the_planner_finishes(problem):
    t = StateFeatures(problem)
    net = make_mlp(n_features(3), 8, 8, seed=0)
    pol = NumpyPolicy(dict(net.named_parameters()))
    for seed in range(5):
        ep = rollout(t, pol, np.random.default_rng(seed), budget=1.5)
        tr = Trajectory.from_flat(problem.grid, ep.flat).validate(problem.grid)
        assert tr.end == problem.real_goal and ep.cost() <= 1.5 * t.optimal_cost + 1e-9
        np.testing.assert_array_equal(tr.actions, ep.actions)
        assert ep.policy_steps + ep.planner_steps == len(tr)
    tight = rollout(t, pol, np.random.default_rng(0), budget=1.0)  # only optimal moves fit
    assert tight.cost() == pytest.approx(t.optimal_cost) and tight.planner_steps > 0


# -- meta-gradients against finite differences ---------------------------------------------------
def _meta_setup():
    torch.manual_seed(0)
    net = make_mlp(4, 8, 5, seed=2, dtype=torch.float64)
    loss = ActorLoss(net)
    g = torch.Generator().manual_seed(0)

    def batch(n):
        m = torch.rand(n, 8, generator=g) < 0.8
        m[:, 0] = True
        return ActorBatch(torch.randn(n, 4, generator=g, dtype=torch.float64), m,
                          torch.randn(n, 8, generator=g, dtype=torch.float64), 0.3)

    batches = [batch(6), batch(5)]
    meta = batch(9)
    theta0 = leaf_copy(dict(net.named_parameters()))
    return loss, batches, meta, theta0


@pytest.mark.parametrize("inner", ["sgd", "adam"])
def test_meta_gradient_equals_finite_differences_and_differs_from_first_order(inner):
    loss, batches, meta, theta0 = _meta_setup()
    lr, steps = (0.5, 2) if inner == "sgd" else (0.05, 2)  # large enough that the Hessian terms are visible
    opt = FunctionalAdam(lr) if inner == "adam" else None
    g2 = flatten(meta_gradient(theta0, loss, batches, meta, lr, steps, optimizer=opt))
    g1 = flatten(meta_gradient(theta0, loss, batches, meta, lr, steps, first_order=True, optimizer=opt))
    base = flatten(theta0).detach()
    shapes = [(k, v.shape, v.numel()) for k, v in theta0.items()]

    def objective(vec):
        p, i = {}, 0
        for k, shape, n in shapes:
            p[k] = vec[i: i + n].reshape(shape).clone().requires_grad_(True)
            i += n
        return float(meta_objective(p, loss, batches, meta, lr, steps, optimizer=opt)[0].detach())

    eps = 1e-6
    fd = torch.empty_like(base)
    for i in range(base.numel()):
        e = torch.zeros_like(base)
        e[i] = eps
        fd[i] = (objective(base + e) - objective(base - e)) / (2 * eps)
    rel = float((g2 - fd).norm() / fd.norm())
    rel_fo = float((g1 - fd).norm() / fd.norm())
    assert rel < 1e-5
    assert rel_fo > 1e-3  # the first-order gradient misses the Hessian terms
    cos, ratio = alignment(dict(a=g2), dict(a=g1))
    assert cos < 1.0 - 1e-6 and ratio != pytest.approx(1.0, abs=1e-6)


def test_first_order_meta_gradient_is_the_gradient_at_the_adapted_parameters():
    loss, batches, meta, theta0 = _meta_setup()
    g1 = meta_gradient(theta0, loss, batches, meta, 0.5, 1, first_order=True)
    p = theta0
    for b in batches:
        p = adapt(p, loss, b, 0.5, 1, first_order=True)
    p_m = leaf_copy(p)
    want = torch.autograd.grad(loss(p_m, meta), list(p_m.values()))
    for got, w in zip(g1.values(), want):
        torch.testing.assert_close(got, w, rtol=1e-12, atol=1e-12)


def test_functional_adam_takes_torch_adams_steps():
    """Detached, the functional Adam of the inner loop is torch.optim.Adam (an independent implementation)."""
    loss, batches, _, theta0 = _meta_setup()
    chain = [b for b in batches for _ in range(3)]
    mine, state, _ = adapt_sequence(leaf_copy(theta0), loss, chain, FunctionalAdam(0.01), first_order=True)
    ref = leaf_copy(theta0)
    opt = torch.optim.Adam(list(ref.values()), lr=0.01, foreach=False)
    for b in chain:
        opt.zero_grad()
        loss(ref, b).backward()
        opt.step()
    assert state["t"] == len(chain)
    for k in ref:
        torch.testing.assert_close(mine[k].detach(), ref[k].detach(), rtol=1e-12, atol=1e-14)
