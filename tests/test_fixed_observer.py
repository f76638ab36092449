"""observers.base.FixedObserver and the experiment's fixed_observer: a learned observer held fixed."""

import numpy as np
import pytest

from dpp.builtin_problems import builtin_problem
from dpp.game.experiment import ExperimentConfig, ExperimentError
from dpp.game.protocol import run_rdpp
from dpp.game.registry import make_agent
from observers.base import FixedObserver
from observers.lstm import LSTMObserver, LSTMObserverConfig
from planners.honest import honest_path


def _walk_predictions(observer, problem):
    return observer.posterior(honest_path(problem))


def test_the_protocol_fine_tunes_a_learned_observer_unless_it_is_held_fixed():
    p = builtin_problem("drl-13")
    cfg = LSTMObserverConfig(hidden=8, seed=3)
    learning, held = LSTMObserver(p, cfg), LSTMObserver(p, cfg)
    before = _walk_predictions(held, p)
    assert np.array_equal(before, _walk_predictions(learning, p))  # the same initial weights
    fixed = FixedObserver(held)
    run_rdpp(p, make_agent("am", p), learning, 3, seed=0)
    recs = run_rdpp(p, make_agent("am", p), fixed, 3, seed=0)
    assert np.array_equal(_walk_predictions(held, p), before)           # held fixed: not one weight moved
    assert not np.allclose(_walk_predictions(learning, p), before)      # the control: the same run learns
    # the wrapper names itself in the run header
    for r in recs:  # every episode was judged by the pretrained weights
        assert r.p_true == pytest.approx(float(held.posterior(r.trajectory)[r.prefix_steps, p.true_goal]), abs=1e-12)
    assert fixed.describe()["class"] == "FixedObserver" and fixed.describe()["observer.class"] == "LSTMObserver"
    assert fixed.name.endswith("(fixed)") and fixed.problem is p
    assert FixedObserver(fixed).observer is held  # no wrapper of a wrapper


def test_the_experiment_holds_only_a_learned_observer_fixed():
    assert ExperimentConfig(observer="lstm", fixed_observer=True).fixed_observer
    assert "fixed_observer" not in ExperimentConfig(observer="lstm").to_dict()  # old folders stay the same experiment
    assert ExperimentConfig(observer="lstm", fixed_observer=True).to_dict()["fixed_observer"] is True
    with pytest.raises(ExperimentError, match="never learns"):
        ExperimentConfig(observer="am", fixed_observer=True)
    with pytest.raises(ExperimentError, match="no online updates"):
        ExperimentConfig(observer="lstm", fixed_observer=True, update_lr=1e-3)
    with pytest.raises(ExperimentError, match="true or false"):
        ExperimentConfig(observer="lstm", fixed_observer="yes")
