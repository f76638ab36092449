"""Settings in a method name (``demp:M=4``): parsing, validation, picklable factories, file names, and
their use by the experiment runner and the ``rdpp`` command."""

from __future__ import annotations

import functools
import json
import pickle

import pytest

from dpp.cli import main
from dpp.game.experiment import ExperimentConfig, ExperimentError, RunSpec, plan_runs, run_experiment, run_file
from dpp.game.protocol import read_records
from dpp.game.registry import (UnknownMethodError, agent_factory, make_agent, method_file_name, method_settings,
                               parse_method)
from dpp.builtin_problems import builtin_problem

@pytest.fixture(autouse=True)
def default_learners():
    """The registry's own learned agents (a command-line test before may have replaced them in-process)."""
    from dpp.game.registry import register_default_agents

    register_default_agents()
    yield
    register_default_agents()


#: Settings that make a learned agent's initialisation take a fraction of a second (tiny networks, no
#: imitation data beyond the start, few steps).
CHEAP = "hidden=8:bc_steps=2:bc_starts=0:bc_start_copies=1:warm_episodes=1:warm_steps=1:critic_updates=1"


def test_parse_method_splits_name_and_settings():
    assert parse_method("demp:M=4") == ("demp", {"M": "4"})
    assert parse_method(" demp:meta_episodes=8:beta=1e-3 ") == ("demp", {"meta_episodes": "8", "beta": "1e-3"})
    assert parse_method("honest") == ("honest", {})
    for bad, msg in [("demp:M", "KEY=VALUE"), ("demp:=4", "KEY=VALUE"), ("demp:M=", "KEY=VALUE"), (":M=4", "no name"),
                     ("demp:M=1:M=2", "twice")]:
        with pytest.raises(UnknownMethodError, match=msg):
            parse_method(bad)


def test_settings_are_typed_validated_and_named_in_errors():
    assert method_settings("demp:M=4") == ("demp", {"meta_episodes": 4})
    assert method_settings("demp:beta=1e-3:first_order=true") == ("demp", {"beta": 1e-3, "first_order": True})
    assert method_settings("naive:alpha=0.01:init=honest") == ("naive", {"alpha": 0.01, "init": "honest"})
    assert method_settings("am") == ("am", {})
    cases = [
        ("demp:X=4", "unknown learner setting 'X'"),
        ("demp:M=0", "meta_episodes=0 is invalid"),
        ("demp:M=2.5", "must be an integer"),
        ("demp:beta=fast", "must be a number"),
        ("demp:first_order=maybe", "true or false"),
        ("demp:init=ds4", "init"),
        ("demp:M=4:meta_episodes=4", "twice"),
        ("naive:M=4", "no meta level"),
        ("demp-fo:first_order=false", "first-order by definition"),
        ("am:M=1", "'am' takes no settings"),
        ("nope:M=1", "unknown method 'nope'"),
        ("demp:warm_prefix=0.4", "cannot be given in a method name"),
    ]
    for method, msg in cases:
        with pytest.raises(UnknownMethodError, match=msg) as info:
            agent_factory(method)
        assert repr(method) in str(info.value) or method.startswith("nope")


def test_a_parametrised_factory_is_picklable_and_builds_the_configured_agent():
    factory = agent_factory(f"demp:M=4:{CHEAP}")
    assert isinstance(factory, functools.partial)
    assert factory.func.__module__ == "dpp.game.registry" and factory.args == ("learners.factories:make_demp",)
    assert factory.keywords["meta_episodes"] == 4 and factory.keywords["hidden"] == 8
    copy = pickle.loads(pickle.dumps(factory))
    agent = copy(builtin_problem("drl-13"), 0)
    assert type(agent).__name__ == "DeMPAgent" and agent.config.meta_episodes == 4 and agent.config.hidden == 8
    assert agent.config.beta == 1e-4  # the defaults elsewhere
    fo = make_agent(f"demp-fo:M=3:{CHEAP}", builtin_problem("drl-13"), 0)
    assert fo.config.first_order and fo.config.meta_episodes == 3
    # the learners' module-level factories take the same overrides
    from learners.factories import make_naive

    naive = make_naive(builtin_problem("drl-13"), 0, **method_settings(f"naive:{CHEAP}")[1])
    assert naive.config.hidden == 8 and type(naive).__name__ == "NaiveAgent"


def test_run_files_are_named_safely_and_never_shared():
    assert method_file_name("demp:M=4") == "demp_M=4"
    assert method_file_name("demp:beta=1e-3:M=2") == "demp_beta=1e-3_M=2"
    assert RunSpec("drl-13/g2", "demp:M=4", 1).relpath() == "runs/drl-13_g2/demp_M=4-seed1.jsonl"
    assert RunSpec("drl-13", "am", 0).relpath() == "runs/drl-13/am-seed0.jsonl"  # unchanged for plain names
    _, methods, _, runs = plan_runs("drl-13", ["demp:M=1", "demp:M=8"], 1)
    assert methods == ["demp:M=1", "demp:M=8"] and len({r.relpath() for r in runs}) == 2
    from dpp.game import registry

    # an agent whose settings take any text: two values that differ only in characters a file name
    # cannot hold would share a file
    registry.register_agent("toy-test-agent", "learners.factories:make_demp", settings=lambda pairs: {})
    try:
        assert method_file_name("toy-test-agent:a=x+y") == method_file_name("toy-test-agent:a=x/y")
        with pytest.raises(ExperimentError, match="share the run file name"):
            plan_runs("drl-13", ["toy-test-agent:a=x+y", "toy-test-agent:a=x/y"], 1)
    finally:
        registry._AGENT_FACTORIES.pop("toy-test-agent")
        registry._AGENT_SETTINGS.pop("toy-test-agent")
    with pytest.raises(Exception, match="must be non-empty without"):
        registry.register_agent("bad:name", "x:y")


def test_an_ablation_runs_as_methods_of_one_experiment(tmp_path):
    methods = [f"demp:M={m}:{CHEAP}" for m in (1, 2)]
    out = tmp_path / "exp"
    r = run_experiment("drl-13", methods, 1, 3, out, config=ExperimentConfig(observer="am"), workers=0)
    assert (r.runs, r.runs_failed) == (2, [])
    for m, M in zip(methods, (1, 2)):
        path = run_file(out, RunSpec("drl-13", m, 0))
        assert path.name.startswith(f"demp_M={M}_hidden=8") and ":" not in path.name
        header, recs = read_records(path)
        assert header["agent_settings"]["meta_episodes"] == M and len(recs) == 3
        assert header["experiment"]["method"] == m
    assert list(r.summary["methods"]) == methods


def test_rdpp_command_takes_settings_in_the_method_name(tmp_path, capsys):
    out = tmp_path / "d.jsonl"
    argv = ["rdpp", "--scenario", "drl-13", "--method", f"demp:M=3:{CHEAP}", "--beta", "1e-3", "--episodes", "2",
            "--observer", "am", "--out", str(out), "--json", "--quiet"]
    assert main(argv) == 0
    assert json.loads(capsys.readouterr().out)["episodes"] == 2
    settings = read_records(out)[0]["agent_settings"]
    assert (settings["meta_episodes"], settings["beta"], settings["hidden"]) == (3, 1e-3, 8)
    # the same setting given both ways must agree; bad settings are one line, exit 2
    for method, extra, msg in [(f"demp:beta=0.001:{CHEAP}", ["--beta", "1e-3"], None),
                               ("demp:M=3", ["--meta-episodes", "2"], "given both"),
                               ("demp:M=zero", [], "must be an integer"),
                               ("honest:M=2", [], "takes no settings")]:
        argv = ["rdpp", "--scenario", "drl-13", "--method", method, *extra, "--episodes", "1", "--observer", "am",
                "--out", str(tmp_path / "e.jsonl"), "--fresh", "--quiet"]
        code = main(argv)
        err = capsys.readouterr().err
        if msg is None:
            assert code == 0, err
        else:
            assert code == 2 and msg in err and len(err.strip().splitlines()) == 1
