"""One name for one thing: a method name parsed once (MethodSpec), one observer builder, and the
experiment's spec (ExperimentSpec), saved as its folder's experiment.json and rerun with --spec."""

from __future__ import annotations

import json
import pickle

import pytest

from dpp.cli import main
from dpp.game.experiment import ExperimentConfig, ExperimentError, ExperimentSpec, run_experiment
from dpp.game.registry import MethodSpec, UnknownMethodError

AM = ExperimentConfig(observer="am")


# -- MethodSpec ----------------------------------------------------------------------------------------
def test_a_method_spec_is_parsed_once_frozen_canonical_and_picklable():
    spec = MethodSpec.parse(" demp:M=4:beta=1e-3 ")
    assert (spec.name, dict(spec.options), spec.text) == ("demp", {"M": "4", "beta": "1e-3"}, "demp:M=4:beta=1e-3")
    assert dict(spec.settings) == {"meta_episodes": 4, "beta": 1e-3}
    assert MethodSpec.parse(spec) is spec and str(spec) == spec.text and spec.file_name == "demp_M=4_beta=1e-3"
    with pytest.raises(TypeError):
        spec.options["M"] = "8"  # an immutable mapping
    with pytest.raises(AttributeError):
        spec.name = "naive"
    copy = pickle.loads(pickle.dumps(spec))
    assert copy == spec and hash(copy) == hash(spec) and dict(copy.settings) == dict(spec.settings)
    assert MethodSpec.parse("am") == MethodSpec("am") and not MethodSpec("am").takes_settings


def test_a_bad_option_is_named_with_the_accepted_ones():
    with pytest.raises(UnknownMethodError, match=r"'X'.*known: .*meta_episodes"):
        MethodSpec.parse("demp:X=4")
    with pytest.raises(UnknownMethodError, match="'am' takes no settings .*those that do: .*demp"):
        MethodSpec.parse("am:M=1")
    with pytest.raises(UnknownMethodError, match="unknown method 'nope'; choose one of .*honest"):
        MethodSpec.parse("nope")


# -- ExperimentSpec ------------------------------------------------------------------------------------
def test_an_experiment_spec_round_trips_through_json_and_its_folder(tmp_path):
    spec = ExperimentSpec("drl-13", ["honest", "am"], 2, 3, config=AM)
    assert spec.problems == ("drl-13",) and spec.seeds == (0, 1) and len(spec.runs) == 4
    assert ExperimentSpec.load(spec.save(tmp_path / "s.json")) == spec
    run_experiment(spec, tmp_path / "exp", workers=0)
    # the folder's experiment.json is the spec (the format every folder made so far has)
    assert json.loads((tmp_path / "exp" / "experiment.json").read_text()) == spec.to_dict()
    assert ExperimentSpec.load(tmp_path / "exp") == spec
    with pytest.raises(ExperimentError, match="unknown key"):
        ExperimentSpec.from_dict({**spec.to_dict(), "config": {"observer": "am", "colour": 1}})
    with pytest.raises(ExperimentError, match="format"):
        ExperimentSpec.from_dict({**spec.to_dict(), "format": "dpp-experiment/9"})


def test_rerun_with_spec_from_its_folder_resumes_with_nothing_redone(tmp_path, capsys):
    out = tmp_path / "exp"
    argv = ["experiment", "--suite", "drl-13", "--methods", "honest,am", "--seeds", "2", "--episodes", "3",
            "--observer", "am", "--workers", "0", "--out", str(out), "--json", "--quiet"]
    assert main(argv) == 0
    first = json.loads(capsys.readouterr().out)
    assert first["runs"] == 4
    runs = {p: p.read_bytes() for p in (out / "runs").rglob("*.jsonl")}
    assert main(["experiment", "--spec", str(out / "experiment.json"), "--workers", "0", "--json", "--quiet"]) == 0
    again = json.loads(capsys.readouterr().out)
    assert (again["runs"], again["runs_skipped"], again["runs_failed"]) == (0, 4, [])
    assert {p: p.read_bytes() for p in (out / "runs").rglob("*.jsonl")} == runs
    assert again["summary"]["methods"] == first["summary"]["methods"]


@pytest.mark.parametrize("text, msg", [("{not json", "not a JSON spec"), ('{"format": "x"}', "format"),
                                       ("[1, 2]", "not a JSON object"),
                                       ('{"format": "dpp-experiment/1", "config": {}, "invocation": {"suite": '
                                        '"drl-13"}}', "lacks problems")])
def test_a_malformed_spec_file_is_one_line_exit_2(tmp_path, capsys, text, msg):
    path = tmp_path / "bad.json"
    path.write_text(text)
    assert main(["experiment", "--spec", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert msg in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_spec_and_grid_options_do_not_mix_and_the_grid_is_required_without_it(tmp_path, capsys):
    spec = ExperimentSpec("drl-13", ["honest"], 1, 2, config=AM).save(tmp_path / "s.json")
    for argv, msg in [(["--spec", str(spec), "--episodes", "4", "--out", str(tmp_path / "o")], "drop --episodes"),
                      (["--spec", str(spec)], "give --out DIR"),
                      (["--suite", "drl-13", "--out", str(tmp_path / "o")], "--methods, --seeds, --episodes are required")]:
        assert main(["experiment", *argv]) == 2
        err = capsys.readouterr().err
        assert msg in err and len(err.strip().splitlines()) == 1, err


def test_the_command_lines_learner_options_reach_the_agent_through_the_registrys_one_route():
    """``--hidden 8`` with ``--method demp:M=3``: the registered factory (learners.factories, which builds the
    continuous agents on a continuous problem) gets both, not a second route to the grid's factories."""
    from dpp.cli import build_parser
    from dpp.cli.learner_args import learner_overrides
    from dpp.cli.rdpp import check_options
    from dpp.game.registry import agent_factory

    args = build_parser().parse_args(["rdpp", "--scenario", "drl-13", "--method", "demp:M=3", "--hidden", "8",
                                      "--observer", "am", "--out", "unused.jsonl"])
    spec = check_options(args)
    assert spec == MethodSpec.parse("demp:M=3")
    factory = agent_factory(spec, overrides=learner_overrides(args, spec))
    assert factory.args == ("learners.factories:make_demp",) and factory.keywords == {"hidden": 8, "meta_episodes": 3}
    with pytest.raises(UnknownMethodError, match="takes no settings"):
        agent_factory("am", overrides={"hidden": 8})
