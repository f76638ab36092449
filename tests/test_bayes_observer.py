"""The online Bayesian cost-based observer (family ``bayes``, issue 30 item 1's optional recogniser): the
objective's gradient and Hessian against finite differences, the fit against scipy's L-BFGS-B, its limits
(AM's observer before any route; the Dirichlet posterior mean as β → 0), what it learns from routes
(the goal frequencies, the rationality of the walks), the repeated game's feedback, files, names and the
rational-observer check, and bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import minimize

from dpp.builtin_problems import builtin_problem
from dpp.errors import InvalidProblemError, ObserverFileError, TrainingError
from dpp.game.observers import build_observer, observer_identity
from observers.bayes import BayesObserver, BayesObserverConfig, fit_objective, pretrain_bayes
from observers.cost_based import AMObserver
from observers.families import family_of, load_observer
from observers.pretrain import DataConfig, generate_pretraining_data
from planners import am_path, honest_path

TINY_DATA = DataConfig(n_honest=4, n_noisy=4, n_varied=6, seed=5)


@pytest.fixture(scope="module")
def problem():
    return builtin_problem("standard-49")


@pytest.fixture(scope="module")
def data(problem):
    return generate_pretraining_data(problem, TINY_DATA)


@pytest.fixture(scope="module")
def fitted(problem, data):
    return pretrain_bayes(problem, BayesObserverConfig(seed=1), data=data)


def _fd(fun, theta, h=1e-6):
    return np.array([(fun(theta + e) - fun(theta - e)) / (2 * h) for e in np.eye(theta.size) * h])


@pytest.mark.parametrize("sd", [0.7, math.inf])
def test_gradient_and_hessian_against_finite_differences(fitted, sd):
    obs = fitted[0]
    delta, labels, weights = obs._stacked()
    cfg = BayesObserverConfig(pseudo_count=2.5, beta_prior_sd=sd, beta_init=0.8)
    theta = np.concatenate([[math.log(0.6)], np.random.default_rng(3).normal(size=obs.problem.n_goals)])
    value, grad, hess = fit_objective(theta, delta, labels, weights, cfg, 7.0, hessian=True)
    assert math.isfinite(value)
    np.testing.assert_allclose(grad, _fd(lambda t: fit_objective(t, delta, labels, weights, cfg, 7.0)[0], theta),
                               atol=1e-6, rtol=1e-6)
    np.testing.assert_allclose(hess, _fd(lambda t: fit_objective(t, delta, labels, weights, cfg, 7.0)[1], theta),
                               atol=1e-6, rtol=1e-6)
    # the objective by hand, row by row
    beta, pi = math.exp(theta[0]), np.exp(theta[1:]) / np.exp(theta[1:]).sum()
    nll = 0.0
    for row, y, c in zip(delta, labels, weights):
        z = np.where(np.isfinite(row), beta * np.where(np.isfinite(row), row, 0) + np.log(pi), -np.inf)
        nll -= c * (z[y] - np.log(np.exp(z - z.max()).sum()) - z.max())
    prior = -2.5 * np.log(pi).sum() + ((theta[0] - math.log(0.8)) ** 2 / (2 * sd * sd) if math.isfinite(sd) else 0.0)
    assert value * 7.0 == pytest.approx(nll + prior, rel=1e-10)


def test_the_newton_fit_is_scipys_optimum(fitted):
    obs = fitted[0]
    delta, labels, weights = obs._stacked()
    scale = sum(obs._weights) + 1.0
    c = obs.config
    ref = minimize(fit_objective, np.zeros(1 + obs.problem.n_goals), args=(delta, labels, weights, c, scale), jac=True,
                   method="L-BFGS-B", options={"ftol": 1e-15, "gtol": 1e-12, "maxiter": 5000})
    assert obs.beta == pytest.approx(math.exp(ref.x[0]), rel=1e-5)
    pi_ref = np.exp(ref.x[1:] - ref.x[1:].max())
    np.testing.assert_allclose(obs.goal_prior, pi_ref / pi_ref.sum(), atol=1e-6)
    assert obs.objective()[0] <= ref.fun * scale + 1e-9
    assert np.abs(obs.objective()[1][1:]).max() < 1e-8  # stationary in π (β is inside its bounds)


@pytest.mark.parametrize("name", ["standard-49", "drl-13-c", "road-oakland-1"])
def test_before_any_route_it_is_ams_observer(name):
    p = builtin_problem(name)
    walk = am_path(p) if name != "road-oakland-1" else honest_path(p, goal=0)
    np.testing.assert_allclose(BayesObserver(p).posterior(walk), AMObserver(p).posterior(walk), atol=1e-12)
    # and with a fitted β, π it is AM's observer at that rationality and prior
    obs = BayesObserver(p)
    obs.remember([honest_path(p, goal=1)] * 3, [1] * 3)
    np.testing.assert_allclose(obs.posterior(walk), AMObserver(p, beta=obs.beta, prior=obs.goal_prior).posterior(walk),
                               atol=1e-10)


def test_with_beta_pinned_near_zero_the_prior_is_the_dirichlet_posterior_mean(problem):
    cfg = BayesObserverConfig(pseudo_count=2.0, beta_init=2e-6, beta_min=1e-6, beta_max=3e-6, beta_prior_sd=1e-3)
    obs = BayesObserver(problem, cfg)
    routes, labels = [], []
    for g, n in enumerate([5, 0, 2, 9, 1]):
        routes += [honest_path(problem, goal=g)] * n
        labels += [g] * n
    obs.remember(routes, labels, weight=np.linspace(0.5, 1.5, len(routes)))
    w = np.zeros(problem.n_goals)
    np.add.at(w, labels, np.linspace(0.5, 1.5, len(routes)))
    np.testing.assert_allclose(obs.goal_prior, (w + 2.0) / (w.sum() + 5 * 2.0), atol=1e-4)


def test_it_learns_the_goal_frequencies_and_the_walks_rationality(problem):
    """Boltzmann-rational walks (``honest_path(beta=...)``, per cost unit as the observer's β): the fit
    finds their rationality, and a goal walked to more often gains prior weight against the same
    number of walks spread evenly (π is not the raw frequency: it also absorbs where the cost model's
    likelihood favours a goal early on, so it is compared with the fit on even walks)."""
    rng = np.random.default_rng(0)
    skewed = rng.choice(problem.n_goals, size=60, p=[0.5, 0.1, 0.1, 0.2, 0.1])
    even = np.repeat(np.arange(problem.n_goals), 12)

    def fit(goals, walk_beta):
        walks = [honest_path(problem, goal=int(g), beta=walk_beta, rng=rng) for g in goals]
        obs = BayesObserver(problem, BayesObserverConfig(pseudo_count=0.5, beta_prior_sd=math.inf))
        obs.remember(walks, goals)
        return obs

    for walk_beta in (5.0, 0.5):
        a, b = fit(skewed, walk_beta), fit(even, walk_beta)
        for obs in (a, b):
            assert walk_beta / 1.5 < obs.beta < walk_beta * 1.5, (walk_beta, obs.beta)
        ratio = a.goal_prior / b.goal_prior
        freq = np.bincount(skewed, minlength=problem.n_goals) / 12.0
        assert int(ratio.argmax()) == int(freq.argmax()) and ratio.max() > 1.5
        assert np.all(ratio[freq < 0.5] < 1.0), (ratio, freq)


def test_the_repeated_game_feedback_raises_the_true_goal(fitted, problem):
    obs = fitted[0].clone()
    g = 2
    walk = am_path(problem.with_true_goal(g))
    first = obs.posterior(walk)[:, g]
    losses = [obs.update(walk, g) for _ in range(10)]
    assert all(math.isfinite(x) for x in losses) and losses[-1] < losses[0]
    assert obs.n_updates == 10 and obs.n_routes == fitted[0].n_routes + 10
    assert obs.posterior(walk)[0, g] > first[0] + 0.05  # the base rate, before the first move
    assert obs.goal_prior[g] > fitted[0].goal_prior[g] + 0.05
    assert fitted[0].posterior(walk)[:, g].mean() == pytest.approx(first.mean())  # the clone's source untouched
    # feedback weighs feedback_weight routes each
    heavy = fitted[0].with_config(feedback_weight=5.0)
    heavy.update(walk, g)
    light = fitted[0].clone()
    light.update(walk, g)
    assert heavy.goal_prior[g] > light.goal_prior[g]


def test_pretraining_report_files_and_identity(fitted, problem, tmp_path):
    obs, report = fitted
    assert family_of(obs) == "bayes" and obs.name == "bayes"
    assert report.n_train == obs.n_routes and report.heldout_loss < report.cost_based_heldout_loss
    assert set(report.accuracy) == {0.1, 0.3, 0.5, 0.7, 1.0}
    walk = am_path(problem)
    o = obs.clone()
    o.update(walk, 4)
    path = tmp_path / "bayes.pt"
    o.save(path)
    back = load_observer(path, problem)
    assert isinstance(back, BayesObserver) and back.weights_sha256() == o.weights_sha256()
    assert back.pretraining_data_sha256() == o.pretraining_data_sha256() == obs.pretraining_data_sha256() is not None
    assert back.weights_sha256() != obs.weights_sha256()  # the update changed it
    np.testing.assert_array_equal(back.posterior(walk), o.posterior(walk))
    back.update(walk, 4)
    o.update(walk, 4)
    np.testing.assert_allclose(back.posterior(walk), o.posterior(walk), atol=1e-12)
    with pytest.raises(ObserverFileError, match="not a 'memory' one"):
        load_observer(path, problem, family="memory")
    path.write_bytes(path.read_bytes()[:100])
    with pytest.raises(ObserverFileError):
        load_observer(path, problem)


def test_by_name_cached_checked_and_fixed(problem, tmp_path):
    built = build_observer("bayes-quick", problem, 0, cache_dir=tmp_path, checked=True)
    assert isinstance(built.observer, BayesObserver) and built.cache_key
    assert built.check_report["passed"], built.check_report["checks"]
    again = build_observer("bayes-quick", problem, 0, cache_dir=tmp_path).observer
    assert observer_identity(again)["observer_weights_sha256"] == built.observer.weights_sha256()
    fixed = build_observer("bayes-quick", problem, 0, cache_dir=tmp_path, fixed=True).observer
    walk = am_path(problem)
    before = fixed.posterior(walk)
    fixed.update(walk, 0)
    np.testing.assert_array_equal(fixed.posterior(walk), before)


def test_bad_input_is_named(fitted, problem):
    obs = fitted[0]
    assert obs.with_config(rehearsal_ratio=4.0).config == obs.config  # refits on all it remembers: ignored
    with pytest.raises(TrainingError, match="no gradient steps"):
        obs.with_config(update_lr=1e-2)
    with pytest.raises(TrainingError, match="beta_min < beta_init < beta_max"):
        BayesObserverConfig(beta_init=500.0)
    with pytest.raises(TrainingError, match="pseudo_count"):
        BayesObserverConfig(pseudo_count=-1)
    with pytest.raises(TrainingError, match="feedback_weight"):
        BayesObserverConfig(feedback_weight=float("nan"))
    with pytest.raises(InvalidProblemError, match=r"\[0, 4\]"):
        obs.clone().update(honest_path(problem), 7)
    with pytest.raises(InvalidProblemError, match="weight"):
        obs.clone().remember([honest_path(problem)], [0], weight=0.0)
    with pytest.raises(TrainingError, match="2 routes but 1"):
        obs.clone().remember([honest_path(problem)] * 2, [0])


def test_the_command_line_trains_a_bayes_observer(tmp_path, capsys):
    import json

    from dpp.cli import main

    out = tmp_path / "bayes.pt"
    assert main(["observer", "train", "--problem", "standard-49", "--observer", "bayes", "--trajectories", "12",
                 "--out", str(out), "--quiet", "--json"]) == 0
    trained = json.loads(capsys.readouterr().out)
    assert trained["family"] == "bayes" and set(trained["fitted"]) == {"beta", "goal_prior"}
    assert main(["observer", "train", "--problem", "standard-49", "--observer", "bayes", "--hidden", "8",
                 "--out", str(out)]) == 2
    assert "no --epochs or --hidden" in capsys.readouterr().err
