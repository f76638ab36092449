"""The anticipating agent (learners.anticipate) and its observer model (learners.surrogate).

Oracles: Monte Carlo over α for the prefix weights; per-route, unbatched observer posteriors and deep
copies of the observer (instead of the batched scoring and the scratch simulator) for the scores and
the look-ahead; brute-force enumeration of every simple path within the budget on a small map for the
greedy choice; the real observer itself for the surrogate given the real settings.
"""

from __future__ import annotations

import gc
import inspect
import json

import networkx as nx
import numpy as np
import pytest
import torch

from dpp import GridMap, Problem
from dpp.errors import DPPError
from dpp.game.protocol import run_rdpp
from dpp.metrics import prefix_index
from dpp.trajectory import Trajectory
from learners.anticipate import AnticipateConfig, AnticipatingAgent, lookahead
from learners.routes import RouteLibrary
from learners.surrogate import (RouteBatch, SimulatedObserver, Surrogate, SurrogateConfig, prefix_weights,
                                surrogate_seed)

pytestmark = pytest.mark.usefixtures("one_torch_thread")

TINY = "\n".join([
    "..........",
    "..........",
    "....TT....",
    "....TT....",
    "..........",
    "..........",
])
REAL = {"update_lr": 1e-3, "rehearsal_ratio": 4.0}  # the CLI's default online update (RDPP_REHEARSAL = 4)


@pytest.fixture(scope="module")
def tiny() -> Problem:
    return Problem(GridMap.from_string(TINY, "tiny"), (0, 3), [(9, 0), (9, 5), (5, 0)], 0, 1.414, "tiny")


@pytest.fixture(scope="module")
def real_observer(tiny):
    """The protocol's observer as the CLI builds it (quick recipe, seed 11, default online update)."""
    from dpp.game.observers import make_observer

    return make_observer("lstm-quick", tiny, 11)


def _surrogate(problem, seed, hypotheses=None, **config) -> Surrogate:
    config.setdefault("distill_lr", 0.0)  # exact comparisons; distillation has a test of its own
    cfg = SurrogateConfig(quick=True, **config)
    return Surrogate.pretrain(problem, seed, cfg, hypotheses=hypotheses)


def _expected_p_true_oracle(observer, route: Trajectory, goal: int, lo=0.4, hi=0.6, n=4001) -> float:
    """E_α[P(goal | ζ)] by the observer's own posterior and a midpoint grid over α."""
    post = observer.posterior(route)[:, goal]
    alphas = lo + (hi - lo) * (np.arange(n) + 0.5) / n
    return float(np.mean([post[prefix_index(len(route), a)] for a in alphas]))


# -- prefix weights and batched scoring ------------------------------------------------------------
@pytest.mark.parametrize("t,rng", [(10, (0.4, 0.6)), (37, (0.4, 0.6)), (7, (0.0, 1.0)), (13, (0.5, 0.5)), (0, (0.4, 0.6))])
def test_prefix_weights_match_monte_carlo(t, rng):
    w = prefix_weights(t, rng)
    assert w.shape == (t + 1,) and w.sum() == pytest.approx(1.0)
    alphas = np.linspace(rng[0], rng[1], 20001) if rng[1] > rng[0] else np.array([rng[0]])
    counts = np.bincount([prefix_index(t, a) for a in alphas], minlength=t + 1) / alphas.size
    np.testing.assert_allclose(w, counts, atol=2e-4)


def test_prefix_weights_reject_a_bad_range():
    with pytest.raises(DPPError, match="prefix_range"):
        prefix_weights(10, (0.7, 0.2))


def test_batched_scores_equal_per_route_posteriors(tiny, real_observer):
    lib = RouteLibrary.build(tiny)
    batch = RouteBatch(real_observer, lib.routes, tiny.true_goal)
    got = batch.expected_p_true(real_observer.net)
    want = [_expected_p_true_oracle(real_observer, r, tiny.true_goal) for r in lib.routes]
    np.testing.assert_allclose(got, want, atol=5e-4)  # the oracle's α grid is finite
    both = RouteBatch.concat([batch.subset([0, 3]), batch.subset([5])])
    np.testing.assert_allclose(both.expected_p_true(real_observer.net), got[[0, 3, 5]], atol=1e-6)


# -- the route library -----------------------------------------------------------------------------
def test_route_library_is_legal_distinct_and_within_budget(tiny):
    from planners import am_path

    lib = RouteLibrary.build(tiny)
    opt = 6 + 3 * 1.414  # (0,3) -> (9,0): three diagonal moves up, six along the top row
    assert lib.names[0] == "honest" and lib.cost_ratios[0] == pytest.approx(1.0)
    assert lib.budget == pytest.approx(am_path(tiny).cost(1.414) / opt, rel=1e-3) == pytest.approx(lib.am_cost_ratio)
    assert "am" in lib.names and any(n.startswith("am/g") for n in lib.names) and any(n.startswith("via/") for n in lib.names)
    assert len({r.cells.tobytes() for r in lib.routes}) == len(lib)
    for r, c in zip(lib.routes, lib.cost_ratios):
        assert r.start == tiny.start and r.end == tiny.real_goal and r.is_valid(tiny.grid)
        assert c <= lib.budget + 1e-9
    tight = RouteLibrary.build(tiny, budget=1.0)
    assert set(np.round(tight.cost_ratios, 9)) == {1.0}
    with pytest.raises(DPPError, match="budget"):
        RouteLibrary.build(tiny, budget=0.9)


def test_route_library_is_still_importable_from_anticipate():
    import learners
    import learners.anticipate

    assert learners.anticipate.RouteLibrary is RouteLibrary is learners.RouteLibrary


# -- the surrogate ---------------------------------------------------------------------------------
def test_surrogate_seed_is_the_agents_own():
    from observers.cache import observer_configs

    assert surrogate_seed(0) == surrogate_seed(0) != surrogate_seed(1)
    assert surrogate_seed(0) not in (0, observer_configs(0)[0].seed)


def test_simulated_observer_updates_exactly_like_a_copy(tiny, real_observer):
    obs = real_observer.clone()
    lib = RouteLibrary.build(tiny)
    for r in lib.routes[:3]:  # give the optimiser some state to copy
        obs.update(r, 0)
    sim = SimulatedObserver(obs)
    for _ in range(2):  # a reset after a simulated future restores everything
        sim.reset(obs)
        copy = obs.clone()
        for r in (lib.routes[4], lib.routes[1]):
            sim.update(r, 0)
            copy.update(r, 0)
        for a, b in zip(sim.net.parameters(), copy.net.parameters()):
            assert torch.equal(a, b)
    assert all(not torch.equal(a, b) for a, b in zip(sim.net.parameters(), obs.net.parameters()) if a.numel() > 8)


def test_surrogate_with_the_real_settings_reproduces_the_real_observer(tiny):
    from dpp.game.observers import make_observer

    fast = {"update_lr": 0.03, "rehearsal_ratio": 4.0}  # a fast learner, so that the agent changes routes
    real = make_observer("lstm-quick", tiny, 11, update={"update_lr": 0.03})
    sur = _surrogate(tiny, 11, [fast], calibrate="none")
    agent = AnticipatingAgent(AnticipateConfig(horizon=1, candidates=2, pool=3, dynamics="exact"), seed=5, surrogate=sur)
    recs = run_rdpp(tiny, agent, real, 15, seed=2)
    err = [abs(r.info["surrogate_p_true"] - r.p_true) for r in recs]
    assert max(err) < 1e-6
    assert len({r.info["route"] for r in recs}) > 1  # the run is not one route repeated

    # an observer model of its own (another seed) does not: the check above can fail
    own = AnticipatingAgent(AnticipateConfig(horizon=0), seed=5, surrogate=_surrogate(tiny, surrogate_seed(5), [REAL]))
    recs = run_rdpp(tiny, own, make_observer("lstm-quick", tiny, 11, update={"update_lr": 0.03}), 4, seed=2)
    assert max(abs(r.info["surrogate_p_true"] - r.p_true) for r in recs) > 1e-3


def test_calibration_picks_the_hypothesis_that_tracks_the_feedback(tiny, real_observer):
    lrs = (3e-4, 1e-3, 1e-2)
    sur = _surrogate(tiny, 11, [{"update_lr": lr, "rehearsal_ratio": 4.0} for lr in lrs])
    obs = real_observer.clone()
    lib = RouteLibrary.build(tiny)
    for k in range(12):
        r = lib.routes[(3 * k) % len(lib)]
        steps = prefix_index(len(r), 0.5)
        sur.observe(r, steps, obs.posterior(r)[steps], 0)
        obs.update(r, 0)
    assert sur.best == 1 and sur.settings()["update_lr"] == 1e-3
    real = np.array([r["p_real"] for r in sur.records])
    assert np.abs(np.array(sur.hypotheses[1].history) - real).max() < 1e-6 and abs(sur.offset) < 1e-6
    assert sur.records[-1]["hypothesis"] == 1 and sur.tracking_error(4, calibrated=False)[-1] < 1e-6
    assert [h.sq_error for h in sur.hypotheses][0] > 0 and [h.sq_error for h in sur.hypotheses][2] > 0


def test_logit_offsets_correct_level_errors_per_route(tiny):
    lib = RouteLibrary.build(tiny)
    a, b, unseen = lib.routes[0], lib.routes[1], lib.routes[2]
    ema = sum(0.5 ** i * (-1) ** (i + 1) for i in range(6)) / sum(0.5 ** i for i in range(6))  # +1, -1, ... last -1
    for mode, want in (("route", (1.0, -1.0, ema)), ("overall", (ema,) * 3), ("none", (0.0,) * 3)):
        sur = _surrogate(tiny, 11, [REAL], error_decay=0.5, calibrate=mode)
        for _ in range(3):
            for r, shift in ((a, 1.0), (b, -1.0)):  # the "real" observer: the model's logit of G* ± 1
                steps = prefix_index(len(r), 0.5)
                p = sur.observer.posterior(r)[steps].copy()
                q = p.copy()
                q[0] = 1 / (1 + np.exp(-(np.log(p[0] / (1 - p[0])) + shift)))
                sur.observe(r, steps, q, 0)
        off = sur.offsets(RouteBatch(sur.observer, [a, b, unseen], 0))
        np.testing.assert_allclose(off, want, atol=1e-4)
        if mode == "route":  # the calibrated predictions then track the feedback
            assert abs(sur.records[-1]["p_calibrated"] - sur.records[-1]["p_real"]) < 0.02
            assert abs(sur.records[-1]["p_model"] - sur.records[-1]["p_real"]) > 0.05


def test_distillation_pulls_the_model_towards_the_feedback(tiny, real_observer):
    lib = RouteLibrary.build(tiny)
    routes = lib.routes[:4]

    def error_after(distill_lr):
        sur = _surrogate(tiny, surrogate_seed(2), [REAL], calibrate="none", distill_lr=distill_lr)
        for _ in range(5):
            for r in routes:  # the real observer does not learn here: a fixed target
                steps = prefix_index(len(r), 0.5)
                sur.observe(r, steps, real_observer.posterior(r)[steps], 0)
        return np.mean([np.abs(sur.observer.posterior(r)[prefix_index(len(r), 0.5)]
                               - real_observer.posterior(r)[prefix_index(len(r), 0.5)]).sum() for r in routes])

    assert error_after(1e-2) < 0.7 * error_after(0.0)


# -- the look-ahead --------------------------------------------------------------------------------
def _simple_paths_within_budget(problem: Problem, budget: float) -> list[Trajectory]:
    g = problem.grid
    nbr = g.neighbours(8, False)
    G = nx.DiGraph()
    for i in range(g.n_cells):
        for a in range(8):
            if nbr[i, a] >= 0:
                G.add_edge(i, int(nbr[i, a]))
    from planners.fields import problem_fields

    opt = problem_fields(problem).optimal_cost(problem.start, problem.true_goal)
    cutoff = int(np.floor(budget * opt))
    out = []
    for p in nx.all_simple_paths(G, g.index(problem.start), g.index(problem.real_goal), cutoff=cutoff):
        t = Trajectory.from_flat(g, p)
        if t.cost(problem.diagonal_cost) <= budget * opt + 1e-9:
            out.append(t)
    return out


def test_horizon_zero_picks_the_least_revealing_route_brute_force(tiny):
    small = Problem(GridMap.from_string("......\n.T....\n......\n......"), (0, 1), [(4, 1), (4, 0)], 0, 1.414)
    routes = _simple_paths_within_budget(small, 1.4)
    assert len(routes) == 139  # every simple path from the start to the true goal within the budget
    sur = _surrogate(small, 3, [REAL])
    agent = AnticipatingAgent(AnticipateConfig(horizon=0), seed=0, surrogate=sur)
    lib = RouteLibrary(small, routes, [f"p{i}" for i in range(len(routes))], 1.4)
    agent._libraries[(id(small.grid), small.start, small.goals, 0, small.diagonal_cost)] = (
        lib, RouteBatch(sur.observer, lib.routes, 0))
    choice = agent.plan(small, np.random.default_rng(0))
    scores = np.array([_expected_p_true_oracle(sur.observer, r, 0) for r in routes])
    best = int(np.argmin(scores))
    chosen = next(i for i, r in enumerate(routes) if np.array_equal(r.cells, choice.cells))
    assert scores[chosen] <= scores[best] + 1e-3  # the oracle's α grid is finite; a near-tie is allowed
    assert choice.info["route_model_p_true"] == pytest.approx(scores[chosen], abs=1e-3)


def test_route_sources_join_the_candidates(tiny):
    """The hook for samples of a learned policy: fresh routes every episode, filtered like the library."""
    from planners import honest_path

    def sampler(problem, rng):  # a noisy-rational walker stands in for a learned policy
        return honest_path(problem, beta=2.0, rng=rng)

    def wanderer(problem, rng):  # never reaches the goal: always dropped
        return Trajectory.from_cells([problem.start, (1, 3)])

    sur = _surrogate(tiny, 6, [REAL])
    agent = AnticipatingAgent(AnticipateConfig(horizon=0), seed=0, surrogate=sur, route_sources=[sampler, wanderer],
                              samples_per_source=5)
    lib, _ = agent.library(tiny)
    rng = np.random.default_rng(3)
    choice = agent.plan(tiny, rng)
    rng = np.random.default_rng(3)  # the same draws again, for the oracle
    drawn = [sampler(tiny, rng) for _ in range(5)]
    kept = [r for r in drawn if r.cost(1.414) <= lib.budget * (6 + 3 * 1.414) + 1e-9]
    assert 1 <= len(kept) and choice.info["library_size"] == len(lib) + len(kept)
    pool = lib.routes + kept
    scores = [_expected_p_true_oracle(sur.observer, r, 0, n=2001) for r in pool]
    assert choice.info["route_model_p_true"] == pytest.approx(min(scores), abs=2e-3)


@pytest.mark.parametrize("future", ["greedy", "repeat"])
def test_lookahead_totals_equal_simulation_with_copies(tiny, future):
    sur = _surrogate(tiny, 4, [REAL])
    lib = RouteLibrary.build(tiny)
    batch = RouteBatch(sur.observer, lib.routes, 0)
    res = lookahead(sur, batch, horizon=2, future=future, candidates=3, pool=5)
    now = batch.expected_p_true(sur.observer.net)
    order = np.argsort(now, kind="stable")
    pool = order[:5] if future == "greedy" else order[:3]
    for c in order[:3]:
        obs, route, total = sur.observer.clone(), int(c), float(now[c])
        for _ in range(2):
            obs.update(lib.routes[route], 0)
            s = {int(i): _expected_p_true_oracle(obs, lib.routes[int(i)], 0, n=2001) for i in pool}
            route = min(s, key=s.get) if future == "greedy" else int(c)
            total += s[route]
        assert res.total[c] == pytest.approx(total, abs=2e-3)
    assert res.choice == int(order[:3][np.argmin(res.total[order[:3]])])
    assert np.isinf(res.total[order[3:]]).all()
    # the surrogate itself is untouched by the look-ahead
    np.testing.assert_array_equal(batch.expected_p_true(sur.observer.net), now)


def test_linear_lookahead_equals_rollouts_of_one_step_sensitivities(tiny):
    sur = _surrogate(tiny, 4, [REAL])
    lib = RouteLibrary.build(tiny)
    batch = RouteBatch(sur.observer, lib.routes, 0)
    res = lookahead(sur, batch, horizon=6, candidates=4, dynamics="linear")
    now = batch.expected_p_true(sur.observer.net)
    cand = [int(i) for i in np.argsort(now, kind="stable")[:4]]
    logit = lambda p: np.log(p / (1 - p))  # noqa: E731
    base = logit(now[cand])
    shift = []
    for c in cand:
        obs = sur.observer.clone()
        obs.update(lib.routes[c], 0)
        shift.append(logit(np.array([_expected_p_true_oracle(obs, lib.routes[b], 0, n=2001) for b in cand])) - base)
    shift = np.array(shift)
    for a, c in enumerate(cand):
        state, total = base + shift[a], now[c]
        for _ in range(6):
            k = int(np.argmin(state))
            total += 1 / (1 + np.exp(-state[k]))
            state = state + shift[k]
        assert res.total[c] == pytest.approx(total, abs=1e-2)
    assert res.choice in cand and len(res.future) == 6


def test_config_rejects_bad_settings():
    for kw, word in (({"horizon": -1}, "horizon"), ({"budget": 0.5}, "budget"), ({"future": "x"}, "future"),
                     ({"candidates": 0}, "candidates"), ({"discount": 0.0}, "discount"), ({"dynamics": "x"}, "dynamics")):
        with pytest.raises(DPPError, match=word):
            AnticipateConfig(**kw)


# -- what the agent may know -----------------------------------------------------------------------
class _Spy:
    """Wraps an observer; fails when anything is called from the agent's modules."""

    AGENT_FILES = ("learners/anticipate.py", "learners/surrogate.py")

    def __init__(self, inner):
        self._inner = inner

    def _check(self):
        for frame in inspect.stack()[2:]:
            if frame.filename.replace("\\", "/").endswith(self.AGENT_FILES):
                raise AssertionError(f"the agent called the real observer from {frame.filename}:{frame.lineno}")

    def posterior(self, t):
        self._check()
        return self._inner.posterior(t)

    def predict(self, t):
        self._check()
        return self._inner.predict(t)

    def update(self, t, g):
        self._check()
        return self._inner.update(t, g)


class _Replay:
    """An observer that only repeats recorded predictions (row ⌊αT⌋), uniform elsewhere."""

    def __init__(self, records, n_goals):
        self.records, self.n_goals, self.k = records, n_goals, 0

    def posterior(self, t):
        rec = self.records[self.k]
        post = np.full((len(t) + 1, self.n_goals), 1.0 / self.n_goals)
        post[rec.prefix_steps] = rec.prediction
        return post

    def predict(self, t):
        raise AssertionError("not used by the protocol")

    def update(self, t, g):
        self.k += 1


def _reachable(root, target) -> bool:
    seen, stack = set(), [root]
    while stack:
        o = stack.pop()
        if o is target:
            return True
        if id(o) in seen or isinstance(o, (str, bytes, int, float, np.ndarray, torch.Tensor, type)):
            continue
        seen.add(id(o))
        stack.extend(gc.get_referents(o))
    return False


def test_the_agent_never_reads_the_real_observer(tiny, real_observer):
    def fresh():
        return AnticipatingAgent(AnticipateConfig(horizon=3, candidates=2, dynamics="linear"), seed=8,
                                 surrogate=_surrogate(tiny, surrogate_seed(8), distill_lr=1e-3))

    real = real_observer.clone()
    agent = fresh()
    recs = run_rdpp(tiny, agent, _Spy(real), 6, seed=4)
    assert not _reachable(agent, real)
    assert all(p.data_ptr() != q.data_ptr() for h in agent.surrogate.hypotheses
               for p in h.observer.net.parameters() for q in real.net.parameters())
    # the same feedback from an observer that is nothing but the feedback gives the same walks
    again = run_rdpp(tiny, fresh(), _Replay(recs, tiny.n_goals), 6, seed=4)
    assert [r.trajectory.to_list() for r in again] == [r.trajectory.to_list() for r in recs]


def test_same_seed_same_run_and_header_records_the_assumptions(tiny, real_observer, tmp_path):
    def run(out):
        agent = AnticipatingAgent(AnticipateConfig(horizon=1, candidates=2, pool=3), seed=1,
                                  surrogate=_surrogate(tiny, surrogate_seed(1)))
        return run_rdpp(tiny, agent, real_observer.clone(), 6, seed=9, out_path=out)

    a, b = run(tmp_path / "a.jsonl"), run(tmp_path / "b.jsonl")
    assert [r.to_dict()["cells"] for r in a] == [r.to_dict()["cells"] for r in b]
    assert [r.info["surrogate_p_true"] for r in a] == [r.info["surrogate_p_true"] for r in b]
    header = json.loads((tmp_path / "a.jsonl").read_text().splitlines()[0])
    s = header["agent_settings"]
    assert s["config"]["horizon"] == 1 and "not_known" in s["assumed"] and "update" in s["assumed"]


def test_cli_method_anticipate(tmp_path, capsys):
    from dpp.cli import main
    from dpp.game.protocol import read_records

    (tmp_path / "tiny.map").write_text(f"type octile\nheight 6\nwidth 10\nmap\n{TINY}\n")
    out = tmp_path / "ant.jsonl"
    args = ["rdpp", "--map", str(tmp_path / "tiny.map"), "--start", "0,3", "--goals", "9,0", "9,5", "5,0",
            "--observer", "lstm-quick", "--surrogate", "quick", "--episodes", "4", "--out", str(out), "--json",
            "--no-progress", "--diagonal-cost", "1.414"]
    assert main(args + ["--method", "anticipate", "--horizon", "1", "--dynamics", "exact", "--budget", "1.2",
                        "--candidates", "2"]) == 0
    s = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    header, recs = read_records(out)
    assert s["episodes"] == 4 and header["agent"] == "anticipate-h1-exact"
    assert header["agent_settings"]["config"]["budget"] == 1.2
    assert all(r.cost_ratio <= 1.2 + 1e-9 and "surrogate_p_true" in r.info for r in recs)
    assert main(args + ["--method", "anticipate", "--horizon", "-1", "--fresh"]) == 2
    assert "--horizon" in capsys.readouterr().err
    from dpp.cli.anticipate_args import HELP_DEFAULTS
    from dpp.cli.rdpp import agent_methods

    from learners.anticipate import agent_name

    assert {"anticipate", "anticipate-h0", "anticipate-h2", "anticipate-h10"} <= set(agent_methods())
    # the default is the greedy agent since the look-ahead study (results/lookahead/): it is named as such
    assert (agent_name(10), agent_name(0), agent_name(0, "exact"), agent_name(2, "exact"), agent_name(2)) == (
        "anticipate-h10", "anticipate-h0", "anticipate-h0", "anticipate-h2", "anticipate-h2-linear")
    assert AnticipateConfig().horizon == 0
    assert all(getattr(AnticipateConfig(), k) == v for k, v in HELP_DEFAULTS.items())


def test_route_reference_is_the_alpha_average_of_each_routes_revealed_probability():
    """RouteLibrary.expected_p_true against a brute-force average over a fine grid of α."""
    from dpp.metrics import prefix_index
    from dpp.builtin_problems import builtin_problem
    from observers.cost_based import AMObserver

    p = builtin_problem("drl-21")
    lib = RouteLibrary.build(p, budget=1.5)
    obs = AMObserver(p)
    d = lib.expected_p_true(obs, (0.4, 0.6))
    alphas = np.linspace(0.4, 0.6, 20001)[:-1] + 0.5e-5  # midpoints of a fine grid
    for i in (0, 1, len(lib) - 1):
        r = lib.routes[i]
        post = obs.posterior(r)[:, p.true_goal]
        brute = np.mean([post[prefix_index(len(r), a)] for a in alphas])
        assert d[i] == pytest.approx(brute, abs=2e-4)
    best = lib.best_route(obs)
    assert best["p_true"] == pytest.approx(d.min()) and best["cost_ratio"] <= 1.5 + 1e-9
    assert best["p_true"] < best["am_p_true"] and best["p_true"] < best["honest_p_true"]


def test_an_anticipating_method_name_carries_its_settings_through_the_registry():
    """``anticipate-h0:budget=1.5:surrogate=quick`` reaches the agent through the one route (make_agent):
    the name's horizon stays, the settings apply; an unknown key or a bad value is refused by name."""
    from dpp.game.registry import MethodSpec, UnknownMethodError, make_agent

    agent = make_agent("anticipate-h0:budget=1.5:surrogate=quick")
    assert agent.config.horizon == 0 and agent.config.budget == 1.5 and agent.config.surrogate.quick
    assert make_agent("anticipate", overrides={"horizon": 3, "dynamics": "exact"}).config.horizon == 3
    assert make_agent("anticipate-h2").config.dynamics == "exact"
    with pytest.raises(UnknownMethodError, match="takes horizon, budget"):
        MethodSpec.parse("anticipate:depth=3")
    with pytest.raises(UnknownMethodError, match="not an integer"):
        MethodSpec.parse("anticipate:horizon=two")
    with pytest.raises(UnknownMethodError, match="full or quick"):
        MethodSpec.parse("anticipate:surrogate=huge")
