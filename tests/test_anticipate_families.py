"""The anticipating agent with a surrogate of any observer family, and the ensemble of families.

Oracles: the real observer itself (a surrogate of the real family, seed and update settings predicts the
feedback exactly; a scratch copy of the memory updates exactly like a clone); the ensemble's weights
recomputed by hand from the recorded losses (Hedge on the binary KL of each family's prediction).
"""

from __future__ import annotations

import math

import networkx as nx
import numpy as np
import pytest

from dpp import GridMap, Problem
from dpp.errors import DPPError, TrainingError
from dpp.game.observers import make_observer
from dpp.game.protocol import run_rdpp
from learners.anticipate import AnticipateConfig, AnticipatingAgent, surrogate_choice
from learners.routes import RouteLibrary
from learners.surrogate import (EnsembleSurrogate, RouteBatch, SimulatedMemory, Surrogate, SurrogateConfig, binary_kl,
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
SMALL = AnticipateConfig(horizon=1, candidates=2, pool=3, dynamics="exact")


@pytest.fixture(scope="module")
def tiny() -> Problem:
    return Problem(GridMap.from_string(TINY, "tiny"), (0, 3), [(9, 0), (9, 5), (5, 0)], 0, 1.414, "tiny")


def _member(problem, family, seed, hypotheses=None, **config) -> Surrogate:
    config.setdefault("distill_lr", 0.0)  # exact comparisons
    return Surrogate.pretrain(problem, seed, SurrogateConfig(quick=True, family=family, **config), hypotheses=hypotheses)


# -- names ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("value,family,quick", [("gru", "gru", False), ("transformer-quick", "transformer", True),
                                                ("memory-quick", "memory", True), ("ensemble", "ensemble", False),
                                                ("lstm-quick", "lstm", True)])
def test_method_names_with_a_family_parse_and_build(value, family, quick):
    from dpp.game.registry import make_agent

    agent = make_agent(f"anticipate-h0:budget=1.5:surrogate={value}")
    sc = agent.config.surrogate
    assert (sc.family, sc.quick, agent.config.horizon, agent.config.budget) == (family, quick, 0, 1.5)
    assert agent.surrogate is None  # no problem: pretrained on first use
    d = agent.describe()
    assert d["config"]["surrogate"]["family"] == family if family != "lstm" else "family" not in d["config"]["surrogate"]
    if family != "lstm":
        assert d["assumed"]["family"] == family and "its family" in d["assumed"]["not_known"]


def test_an_ensemble_name_may_list_its_members():
    from dpp.game.registry import MethodSpec, UnknownMethodError, make_agent

    assert SurrogateConfig(family="ensemble").ensemble_families == ("lstm", "transformer", "memory")
    sc = make_agent("anticipate:surrogate=ensemble-quick:members=lstm+gru+transformer+memory").config.surrogate
    assert sc.ensemble_families == ("lstm", "gru", "transformer", "memory") and sc.quick
    assert sc.to_dict()["ensemble_families"] == ["lstm", "gru", "transformer", "memory"]
    with pytest.raises(UnknownMethodError, match="give surrogate=ensemble"):
        MethodSpec.parse("anticipate:surrogate=gru:members=lstm+gru")
    with pytest.raises(UnknownMethodError, match="observer families .*joined by"):
        MethodSpec.parse("anticipate:surrogate=ensemble:members=lstm+tcn")


def test_the_lstm_names_keep_their_old_meaning():
    from dpp.game.registry import make_agent

    old = make_agent("anticipate-h0:surrogate=quick").config
    assert old == make_agent("anticipate-h0:surrogate=lstm-quick").config
    assert old.surrogate == SurrogateConfig(quick=True) and "family" not in old.surrogate.to_dict()


def test_bad_family_names_are_refused_naming_the_known_ones():
    from dpp.game.registry import MethodSpec, UnknownMethodError

    with pytest.raises(UnknownMethodError, match="lstm, gru, transformer, memory.*ensemble"):
        MethodSpec.parse("anticipate:surrogate=cnn")
    with pytest.raises(DPPError, match="full or quick"):
        surrogate_choice("ensemble-huge")
    with pytest.raises(TrainingError, match="lstm, gru, transformer, memory, ensemble"):
        SurrogateConfig(family="tcn")
    with pytest.raises(TrainingError, match="distinct observer families"):
        SurrogateConfig(family="ensemble", ensemble_families=("lstm", "lstm"))


def test_every_cli_choice_is_a_surrogate_choice():
    from dpp.cli.anticipate_args import SURROGATE_CHOICES

    for c in SURROGATE_CHOICES:
        surrogate_choice(c)  # raises on a choice the agent would not know
    assert {"gru", "memory-quick", "ensemble", "ensemble-quick"} <= set(SURROGATE_CHOICES)


def test_the_memory_cannot_be_simulated_on_a_graph_and_says_so():
    from dpp.graphs import graph_problem

    g = nx.grid_2d_graph(4, 4)
    nx.set_edge_attributes(g, 1.0, "length")
    nx.set_node_attributes(g, {n: (float(n[0]), float(n[1])) for n in g}, "pos")
    p = graph_problem(g, (0, 0), [(3, 3), (3, 0)])
    with pytest.raises(DPPError, match="remembers grid cells.*surrogate=lstm"):
        Surrogate.pretrain(p, 0, SurrogateConfig(quick=True, family="memory"))


# -- one family ------------------------------------------------------------------------------------
def test_simulated_memory_updates_exactly_like_a_clone(tiny):
    sur = _member(tiny, "memory", 3)
    obs = sur.observer
    lib = RouteLibrary.build(tiny)
    sim = sur.simulator()
    sim.update(lib.routes[1], tiny.true_goal)
    copy = obs.clone()
    copy.update(lib.routes[1], tiny.true_goal)
    batch = RouteBatch(obs, lib.routes, tiny.true_goal)
    np.testing.assert_allclose(sim.expected(batch), batch.expected_p_true(copy), atol=1e-12)
    assert obs.n_updates == 0 and isinstance(sim, SimulatedMemory)  # the source stays as it was
    # the batched memory score is the per-route posterior averaged over α (the oracle: its own posterior)
    got = batch.expected_p_true(obs)
    for i, r in enumerate(lib.routes):
        post = obs.posterior(r)[:, tiny.true_goal]
        w = batch.weights[i].numpy()[: post.shape[0]]
        assert got[i] == pytest.approx(float(np.dot(w, post[: w.shape[0]])), abs=1e-12)


@pytest.mark.parametrize("family", ["gru", "transformer", "memory"])
def test_a_surrogate_of_the_real_family_seed_and_settings_is_the_real_observer(tiny, family):
    hyp = [{"feedback_weight": 1.0}] if family == "memory" else [REAL]
    sur = _member(tiny, family, 11, hyp, calibrate="none")
    agent = AnticipatingAgent(SMALL, seed=5, surrogate=sur)
    recs = run_rdpp(tiny, agent, make_observer(f"{family}-quick", tiny, 11), 4, seed=2)
    assert max(abs(r.info["surrogate_p_true"] - r.p_true) for r in recs) < 1e-6
    key = "surrogate_feedback_weight" if family == "memory" else "surrogate_update_lr"
    assert key in recs[-1].info


@pytest.mark.parametrize("family", ["gru", "transformer", "memory"])
def test_each_family_runs_against_a_cost_based_and_a_learned_observer(tiny, family):
    sur = _member(tiny, family, surrogate_seed(5), distill_lr=3e-3)  # its own seed, default bank, distillation
    for observer in ("am", "lstm-quick"):
        agent = AnticipatingAgent(AnticipateConfig(horizon=2, candidates=3, pool=4), seed=5, surrogate=sur)
        recs = run_rdpp(tiny, agent, make_observer(observer, tiny, 11), 3, seed=1)
        assert len(recs) == 3 and all(0.0 <= r.info["surrogate_p_calibrated"] <= 1.0 for r in recs)
        assert all(math.isfinite(r.info["route_score"]) for r in recs)
    assert len(sur.records) == 6 and sur.family == family


def test_the_agent_pretrains_a_surrogate_of_the_named_family(tiny):
    from dpp.game.registry import make_agent

    agent = make_agent("anticipate-h0:surrogate=transformer-quick", tiny, 4)
    assert type(agent.surrogate.observer).__name__ == "TransformerObserver"
    assert agent.surrogate.seed != make_observer("transformer-quick", tiny, 4).config.seed  # its own seed


# -- the ensemble ----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def ensemble_run(tiny):
    """The real observer is a GRU (seed 11, default update); the ensemble's GRU member is it exactly, the
    others (LSTM, transformer, memory) are of the agent's own seed."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # as the one_torch_thread fixture (function-scoped) does for the tests
    own = surrogate_seed(5)
    members = [_member(tiny, "lstm", own), _member(tiny, "gru", 11, [REAL]), _member(tiny, "transformer", own),
               _member(tiny, "memory", own)]
    cfg = SurrogateConfig(quick=True, family="ensemble", distill_lr=0.0, ensemble_lr=10.0)  # a clear signal in 16
    ens = EnsembleSurrogate(members, cfg)
    agent = AnticipatingAgent(AnticipateConfig(horizon=2, candidates=3, pool=4, surrogate=cfg), seed=5, surrogate=ens)
    recs = run_rdpp(tiny, agent, make_observer("gru-quick", tiny, 11), 16, seed=2)
    torch.set_num_threads(threads)
    return ens, recs


def test_ensemble_weights_sum_to_one_and_are_recorded(ensemble_run):
    ens, recs = ensemble_run
    for r in recs:
        w = [r.info[f"ensemble_weight_{f}"] for f in ens.families]
        after = [r.info[f"ensemble_weight_after_{f}"] for f in ens.families]
        assert sum(w) == pytest.approx(1.0, abs=1e-12) and sum(after) == pytest.approx(1.0, abs=1e-12)
        assert all(r.info[f"ensemble_error_{f}"] >= 0 for f in ens.families)
    assert recs[0].info["ensemble_weight_lstm"] == 0.25
    assert ens.describe()["families"] == ["lstm", "gru", "transformer", "memory"]


def test_ensemble_weights_follow_hedge_on_the_binary_kl(ensemble_run):
    ens, recs = ensemble_run
    eta = ens.config.ensemble_lr
    for r in recs:
        w = np.array([r.info[f"ensemble_weight_{f}"] for f in ens.families])
        loss = np.array([binary_kl(r.p_true, r.info[f"ensemble_p_{f}"]) for f in ens.families])
        want = w * np.exp(-eta * loss)
        np.testing.assert_allclose([r.info[f"ensemble_weight_after_{f}"] for f in ens.families], want / want.sum(),
                                   rtol=1e-9)
        # the mixture planned against is the weighted sum of the families' calibrated predictions
        assert r.info["surrogate_p_calibrated"] == pytest.approx(
            float(np.dot(w, [r.info[f"ensemble_p_{f}"] for f in ens.families])), abs=1e-12)


def test_ensemble_weight_moves_to_the_family_that_is_the_real_observer(ensemble_run):
    ens, recs = ensemble_run
    gru = [r.info["ensemble_weight_after_gru"] for r in recs]
    assert max(r.info["ensemble_error_gru"] for r in recs) < 1e-6  # it tracks the observer exactly
    assert all(b >= a - 1e-15 for a, b in zip(gru, gru[1:])) and gru[-1] > 0.4  # grows from 1/4
    assert max(ens.weight_of(), key=ens.weight_of().get) == "gru"
    errs = ens.family_errors()
    assert errs["gru"] < min(v for f, v in errs.items() if f != "gru")


def test_ensemble_needs_distinct_members(tiny):
    m = _member(tiny, "memory", 1)
    with pytest.raises(TrainingError, match="distinct families"):
        EnsembleSurrogate([m, m])
    with pytest.raises(TrainingError, match="distinct families"):
        EnsembleSurrogate([])


def test_binary_kl_is_scipys_relative_entropy():
    from scipy.special import rel_entr

    for p, q in [(0.3, 0.44), (0.0, 0.2), (1.0, 0.9), (0.55, 0.55), (0.01, 0.99)]:
        want = float(rel_entr(p, q) + rel_entr(1 - p, 1 - q))
        assert binary_kl(p, q) == pytest.approx(want, rel=1e-12, abs=1e-15)


def test_cli_surrogate_family_and_ensemble_reach_the_records(tmp_path, capsys):
    from dpp.cli import main
    from dpp.game.protocol import read_records

    (tmp_path / "tiny.map").write_text(f"type octile\nheight 6\nwidth 10\nmap\n{TINY}\n")
    base = ["rdpp", "--map", str(tmp_path / "tiny.map"), "--start", "0,3", "--goals", "9,0", "9,5", "5,0",
            "--observer", "memory-quick", "--episodes", "3", "--json", "--no-progress", "--diagonal-cost", "1.414",
            "--method", "anticipate-h0"]
    for choice, key in (("memory-quick", "surrogate_feedback_weight"), ("ensemble-quick", "ensemble_weight_memory")):
        out = tmp_path / f"{choice}.jsonl"
        assert main(base + ["--surrogate", choice, "--out", str(out)]) == 0
        header, recs = read_records(out)
        assert header["agent_settings"]["config"]["surrogate"]["family"] == choice[:-6]
        assert all(key in r.info for r in recs)
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        main(base + ["--surrogate", "cnn", "--out", str(tmp_path / "x.jsonl")])
    assert exc.value.code == 2
    assert "ensemble-quick" in capsys.readouterr().err  # argparse names the choices


@pytest.mark.slow
def test_the_default_ensemble_on_a_graph_leaves_the_memory_out():
    from dpp.game.registry import make_agent
    from dpp.graphs import graph_problem

    g = nx.grid_2d_graph(6, 5)
    nx.set_edge_attributes(g, 1.0, "length")
    nx.set_node_attributes(g, {n: (float(n[0]), float(n[1])) for n in g}, "pos")
    p = graph_problem(g, (0, 2), [(5, 0), (5, 4), (3, 0)])
    agent = make_agent("anticipate-h0:surrogate=ensemble-quick", p, 1)
    assert agent.surrogate.families == ("lstm", "transformer")
    assert "memory" not in agent.describe()["assumed"]["observer"]
    recs = run_rdpp(p, agent, make_observer("am", p, 0), 3, seed=0)
    assert all(r.info["ensemble_weight_lstm"] + r.info["ensemble_weight_transformer"] == pytest.approx(1.0)
               for r in recs)
