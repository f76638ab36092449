"""The naive and DeMP agents in the RDPP protocol: imitation of AM, determinism, the meta-update,
persistence, the feedback check, bad settings and the command line."""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np
import pytest
import torch

from dpp import GridMap, Problem, TrainingError
from dpp.cli import main
from dpp.game.protocol import read_records, run_rdpp
from learners import DeMPAgent, FrozenAgent, LearnerConfig, NaiveAgent, load_agent
from learners.agents import read_feedback
from learners.meta import FunctionalAdam, flatten, leaf_copy, meta_gradient
from observers.cost_based import AMObserver
from planners import am_path

pytestmark = pytest.mark.usefixtures("one_torch_thread")

MAP = """\
............
............
....@@@@....
............
..@.....@...
..@.....@...
..@.....@...
............
....@@@@....
............
............
............"""

TINY = LearnerConfig(hidden=32, bc_starts=40, bc_steps=600, bc_batch=128, warm_episodes=4, warm_steps=30,
                     critic_updates=2, batch_size=16)


@pytest.fixture(scope="module")
def problem():
    return Problem(GridMap.from_string(MAP), (1, 11), [(10, 0), (1, 0), (10, 10)], true_goal=0)


@pytest.fixture(scope="module")
def demp(problem):
    return DeMPAgent(problem, TINY, seed=0)


def _strip(records):
    out = []
    for r in records:
        d = r.to_dict()
        d.pop("timings")
        out.append(d)
    return out


def test_the_cloned_policy_reproduces_am_on_a_small_map(problem, demp):
    fid = demp.pretrain_report["fidelity"]
    assert fid["move_agreement_problem"] == 1.0 and fid["policy_same_path"]
    assert fid["policy_cost_ratio"] == pytest.approx(fid["teacher_cost_ratio"])
    assert fid["move_agreement_held_out"] > 0.6  # off AM's path too (held-out starts)
    assert fid["teacher_cost_ratio"] == pytest.approx(am_path(problem).cost(problem.diagonal_cost) / 14.242640687119284, rel=0.2)


def test_honest_init_clones_the_optimal_walk(problem):
    a = NaiveAgent(problem, TINY.replace(init="honest", warm_steps=0), seed=0)
    fid = a.pretrain_report["fidelity"]
    assert fid["teacher_cost_ratio"] == pytest.approx(1.0) and fid["move_agreement_problem"] >= 0.9


def test_same_seed_gives_identical_records_and_another_seed_differs(problem, demp):
    runs = []
    for seed in (0, 0, 1):
        agent = DeMPAgent(problem, TINY, seed=seed) if seed else demp.clone()
        runs.append(_strip(run_rdpp(problem, agent, AMObserver(problem), episodes=5, seed=seed)))
    assert runs[0] == runs[1]
    assert runs[0] != runs[2]
    assert all(r["cells"][-1] == list(problem.real_goal) for r in runs[0])
    assert all({"policy_steps", "planner_steps", "planner_from"} <= set(r["info"]) for r in runs[0])


class _Spy(DeMPAgent):
    """Records θ(0), the block's steps and the meta batch of the last meta-update."""

    def _meta_update(self, meta_batch):
        self.seen = {"theta0": {k: v.clone() for k, v in self._theta0.items()}, "steps": list(self._steps),
                     "meta": meta_batch, "theta_m": {k: v.clone() for k, v in self.learner.theta.items()}}
        return super()._meta_update(meta_batch)


@pytest.mark.parametrize("variant", [dict(), dict(actor_optimizer="adam", alpha=0.01, actor_data="replay", inner_steps=3),
                                     dict(meta_carry=True), dict(meta_query="next"), dict(meta_optimizer="adam")])
def test_a_demp_meta_update_is_theta0_minus_beta_times_the_meta_gradient(problem, demp, variant):
    cfg = TINY.replace(**{"alpha": 0.05, "beta": 0.5, **variant})
    agent = _Spy(problem, cfg, seed=0, pretrain=False)
    agent.load_state_dict(demp.state_dict())
    episodes = 3 if cfg.meta_query == "next" else 2  # the query set is one more episode walked with θ(M)
    run_rdpp(problem, agent, AMObserver(problem), episodes=episodes, seed=3)
    seen = agent.seen
    assert len(agent.meta_log) == 1 and len(seen["steps"]) == 2 * cfg.inner_steps
    opt = FunctionalAdam(cfg.alpha) if cfg.actor_optimizer == "adam" else None
    g = meta_gradient(leaf_copy(seen["theta0"]), agent.learner.loss, seen["steps"], seen["meta"], cfg.alpha, optimizer=opt)
    base = seen["theta_m"] if cfg.meta_carry else seen["theta0"]
    if cfg.meta_optimizer == "adam":  # Adam's first step: −β · g / (|g| + ε) per coordinate
        want = {k: base[k] - cfg.beta * g[k] / (g[k].abs() + 1e-8) for k in base}
    else:
        want = {k: base[k] - cfg.beta * g[k] for k in base}
    for k, v in agent.learner.theta.items():
        torch.testing.assert_close(v, want[k], rtol=1e-5, atol=1e-6)
    log = agent.meta_log[-1]
    assert log["meta_cos_first_order"] < 1.0 and np.isfinite(log["meta_norm_ratio"])
    assert log["meta_batch_states"] == len(seen["meta"]) > 0


def test_the_walks_of_a_block_use_the_chain_the_meta_gradient_differentiates(problem, demp):
    """θ(M) acted with (taken without a graph) equals θ(M) of the meta-gradient's functional chain."""
    from learners.meta import meta_objective

    cfg = TINY.replace(alpha=0.02, actor_optimizer="adam", actor_data="replay", inner_steps=2, meta_episodes=3)
    agent = _Spy(problem, cfg, seed=0, pretrain=False)
    agent.load_state_dict(demp.state_dict())
    run_rdpp(problem, agent, AMObserver(problem), episodes=3, seed=1)
    seen = agent.seen
    _, theta_m = meta_objective(leaf_copy(seen["theta0"]), agent.learner.loss, seen["steps"], seen["meta"],
                                optimizer=FunctionalAdam(cfg.alpha))
    torch.testing.assert_close(flatten(theta_m).detach(), flatten(seen["theta_m"]), rtol=1e-5, atol=1e-7)


def test_frozen_control_starts_where_the_learners_start_and_never_moves(problem, demp):
    frozen = FrozenAgent(problem, TINY, seed=0)
    naive = NaiveAgent(problem, TINY.replace(alpha=0.05), seed=0)
    for k, v in demp.learner.theta.items():  # same seed, same cloning settings: the same θ(0)
        torch.testing.assert_close(frozen.learner.theta[k], v, rtol=0, atol=0)
        torch.testing.assert_close(naive.learner.theta[k], v, rtol=0, atol=0)
    recs = run_rdpp(problem, frozen, AMObserver(problem), episodes=4, seed=0)
    assert all(r.info["kl_init"] == 0.0 and r.info["theta_dist_init"] == 0.0 for r in recs)
    for k, v in demp.learner.theta.items():
        assert torch.equal(frozen.learner.theta[k], v)
    assert frozen.learner.n_critic_steps == 0 and len(frozen.buffer) == 0
    first = run_rdpp(problem, naive, AMObserver(problem), episodes=1, seed=0)[0]
    assert first.trajectory.cells.tolist() == recs[0].trajectory.cells.tolist()  # episode 0: the same policy


def test_learning_diagnostics_measure_how_far_the_policy_moved(problem, demp):
    agent = NaiveAgent(problem, TINY.replace(alpha=0.01, actor_optimizer="adam", actor_data="replay", inner_steps=4),
                       seed=0, pretrain=False)
    agent.load_state_dict(demp.state_dict())
    recs = run_rdpp(problem, agent, AMObserver(problem), episodes=4, seed=0)
    assert recs[0].info["kl_init"] == 0.0 and recs[0].info["tv_prev"] == 0.0
    assert all(r.info["kl_init"] > 0 and 0 < r.info["tv_init"] <= 1 and r.info["theta_dist_init"] > 0 for r in recs[1:])
    assert all({"actor_loss", "actor_loss_after", "critic_ev", "return", "critic_loss"} <= set(r.info) for r in recs)
    # an independent recomputation of the last episode's TV from the initial policy
    last = recs[-1]
    table = agent.action.features.for_problem(problem)
    states, masks = table.along(last.trajectory.flat(problem.grid), last.trajectory.actions)
    p_now = agent.learner.policy(torch.from_numpy(states[:-1]), torch.from_numpy(masks[:-1]), agent._theta_prev)[0]
    p_0 = agent.learner.policy(torch.from_numpy(states[:-1]), torch.from_numpy(masks[:-1]), agent.theta_init)[0]
    assert last.info["tv_init"] == pytest.approx(float(0.5 * (p_now - p_0).abs().sum(-1).mean()), rel=1e-5)


def test_naive_agent_keeps_its_episode_level_updates(problem, demp):
    agent = NaiveAgent(problem, TINY.replace(alpha=0.05), seed=0, pretrain=False)
    agent.load_state_dict(demp.state_dict())
    before = {k: v.clone() for k, v in agent.learner.theta.items()}
    run_rdpp(problem, agent, AMObserver(problem), episodes=2, seed=0)
    assert any(not torch.equal(before[k], v) for k, v in agent.learner.theta.items())
    assert not agent.meta_log and agent.timings["critic_s"] > 0


def test_save_and_load_mid_block_continue_identically(problem, demp, tmp_path):
    cfg = TINY.replace(alpha=0.05, meta_episodes=3)
    a = DeMPAgent(problem, cfg, seed=0, pretrain=False)
    a.load_state_dict(demp.state_dict())
    obs = AMObserver(problem)
    run_rdpp(problem, a, obs, episodes=1, seed=0)  # one episode into a block of three
    path = tmp_path / "a.pt"
    a.save(path)
    torch.load(path, weights_only=True)
    b = load_agent(path, problem)
    assert isinstance(b, DeMPAgent) and b._theta0 is not None and len(b._steps) == 1
    for agent in (a, b):
        agent.rest = _strip(run_rdpp(problem, agent, obs, episodes=3, seed=5))
    assert a.rest == b.rest
    for k in a.learner.theta:
        torch.testing.assert_close(a.learner.theta[k], b.learner.theta[k])
    other = Problem(problem.grid, (0, 11), problem.goals, 0)
    with pytest.raises(TrainingError, match="another problem"):
        DeMPAgent.load(path, other)
    with pytest.raises(TrainingError, match="not a NaiveAgent"):
        NaiveAgent.load(path, problem)


@dataclass
class _Fb:
    episode: int
    problem: Problem
    trajectory: object
    alpha: float
    prefix_steps: int
    prediction: object


def test_the_agent_reads_only_the_protocol_feedback(problem):
    traj = am_path(problem)
    ok = read_feedback(_Fb(0, problem, traj, 0.5, 3, np.array([0.2, 0.3, 0.5])), 3)
    assert ok.p_true == pytest.approx(0.2)

    class Leaky(_Fb):
        observer = None

    with pytest.raises(TrainingError, match="never the observer"):
        read_feedback(Leaky(0, problem, traj, 0.5, 3, np.array([0.2, 0.3, 0.5])), 3)
    attached = torch.tensor([0.2, 0.3, 0.5], requires_grad=True) * 1.0
    with pytest.raises(TrainingError, match="autograd graph"):
        read_feedback(_Fb(0, problem, traj, 0.5, 3, attached), 3)
    with pytest.raises(TrainingError, match="not a distribution"):
        read_feedback(_Fb(0, problem, traj, 0.5, 3, np.array([np.nan, 0.5, 0.5])), 3)


@pytest.mark.parametrize("bad", [dict(meta_episodes=0), dict(alpha=-1e-3), dict(beta=-1.0), dict(inner_steps=0),
                                 dict(lam=float("nan")), dict(budget=0.5), dict(init="ds4"), dict(gamma=0.0)])
def test_bad_hyperparameters_raise_a_clear_error(bad):
    name = next(iter(bad))
    with pytest.raises(TrainingError, match=name):
        LearnerConfig(**bad)


@pytest.mark.slow
def test_cli_runs_demp_and_records_its_settings(tmp_path, capsys):
    out = tmp_path / "d.jsonl"
    small = ["--hidden", "16", "--bc-starts", "4", "--bc-steps", "50", "--warm-steps", "10", "--critic-updates", "1"]
    args = ["rdpp", "--scenario", "standard-49", "--method", "demp", "--episodes", "3", "--observer", "am", "--out",
            str(out), "--json", "--no-progress", "--meta-episodes", "2", "--first-order", *small]
    assert main(args) == 0
    s = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    header, recs = read_records(out)
    assert s["episodes"] == 3 == len(recs)
    st = header["agent_settings"]
    assert header["agent"] == "demp-fo" and st["meta_episodes"] == 2 and st["first_order"] and st["hidden"] == 16
    # the first meta-update came with the feedback of the 2nd episode: in its record, and in no other
    assert "meta_grad_norm" in recs[1].info and "meta_grad_norm" not in recs[0].info | recs[2].info
    assert main(args[:-len(small) - 1] + ["--hidden", "17"]) == 2  # resume with other settings: refused
    assert "another run" in capsys.readouterr().err


@pytest.mark.parametrize("extra", [["--method", "demp", "--meta-episodes", "0"], ["--method", "naive", "--beta", "1e-3"],
                                   ["--method", "am", "--alpha", "0.1"], ["--method", "demp", "--alpha", "-1"]])
def test_cli_bad_learner_options_exit_2(tmp_path, capsys, extra):
    args = ["rdpp", "--scenario", "standard-49", "--episodes", "2", "--observer", "am", "--out", str(tmp_path / "x.jsonl"),
            "--no-progress", *extra]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:")


def test_paired_t_interval_matches_scipys_paired_test():
    from scipy.stats import ttest_rel

    from dpp.stats import paired_t_interval

    rng = np.random.default_rng(0)
    a, b = rng.normal(0.3, 0.1, 5), rng.normal(0.4, 0.1, 5)
    r = paired_t_interval(a, b)
    ci = ttest_rel(a, b).confidence_interval(0.95)
    assert r["mean"] == pytest.approx(float(np.mean(a - b)))
    assert (r["ci_lo"], r["ci_hi"]) == pytest.approx((ci.low, ci.high), rel=1e-9)
    assert r["excludes_zero"] == (ci.low > 0 or ci.high < 0)


def test_diagnostics_figure_and_summary_of_a_learning_run(problem, demp, tmp_path):
    from dpp.game.figures import plot_learning_diagnostics
    from dpp.game.experiment.summary import summarize

    agent = NaiveAgent(problem, TINY.replace(alpha=0.01, actor_optimizer="adam", actor_data="replay"), seed=0, pretrain=False)
    agent.load_state_dict(demp.state_dict())
    recs = run_rdpp(problem, agent, AMObserver(problem), episodes=3, seed=0)
    frozen = run_rdpp(problem, FrozenAgent(problem, TINY, seed=0), AMObserver(problem), episodes=3, seed=0)
    s = summarize(recs, window=2)
    assert s["learning"]["tv_init"]["first"] == pytest.approx(np.mean([r.info["tv_init"] for r in recs[:2]]))
    assert summarize(frozen, window=2)["learning"]["tv_init"]["last"] == 0.0
    out = plot_learning_diagnostics({"naive": [recs], "frozen": [frozen]}, tmp_path / "d.png")
    assert out.stat().st_size > 10_000


def test_cli_runs_the_frozen_control_and_a_profile(tmp_path, capsys):
    small = ["--hidden", "16", "--bc-starts", "4", "--bc-steps", "50", "--warm-steps", "10"]
    base = ["rdpp", "--problem", "standard-49", "--episodes", "2", "--observer", "am", "--json", "--no-progress", *small]
    assert main(base + ["--method", "frozen", "--out", str(tmp_path / "f.jsonl")]) == 0
    header, recs = read_records(tmp_path / "f.jsonl")
    assert header["agent"] == "frozen" and all(r.info["tv_init"] == 0.0 for r in recs)
    assert main(base + ["--method", "naive:profile=adaptive:inner_steps=2", "--out", str(tmp_path / "n.jsonl")]) == 0
    st = read_records(tmp_path / "n.jsonl")[0]["agent_settings"]
    assert st["actor_optimizer"] == "adam" and st["inner_steps"] == 2 and st["mc_mix"] == 1.0 and st["hidden"] == 16
    capsys.readouterr()
    assert main(base + ["--method", "frozen", "--alpha", "0.1", "--out", str(tmp_path / "x.jsonl")]) == 2
    assert "frozen" in capsys.readouterr().err
    assert main(base + ["--method", "demp:profile=nope", "--out", str(tmp_path / "y.jsonl")]) == 2
    assert "unknown learner profile" in capsys.readouterr().err


@pytest.mark.parametrize("meta_query, m", [("next", 2), ("block", 2), ("next", 1)])
def test_a_cycle_starts_from_theta0_every_cycle_episodes(problem, demp, meta_query, m):
    """With β = 0 θ(0) never moves, so the episodes walked with it are those whose policy is at TV 0 from
    the run's start; they are exactly the episodes e with e % cycle_episodes == 0."""
    cfg = TINY.replace(alpha=0.02, actor_optimizer="adam", actor_data="replay", beta=0.0, meta_episodes=m,
                       meta_query=meta_query)
    agent = DeMPAgent(problem, cfg, seed=0, pretrain=False)
    agent.load_state_dict(demp.state_dict())
    recs = run_rdpp(problem, agent, AMObserver(problem), episodes=7, seed=3)
    at_theta0 = [r.episode for r in recs if r.info["tv_init"] == 0.0]
    assert at_theta0 == [e for e in range(7) if e % cfg.cycle_episodes == 0]
    assert cfg.cycle_episodes == m + (meta_query == "next")
