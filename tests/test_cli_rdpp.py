"""``python -m dpp rdpp`` and ``python -m dpp pirate``: summaries, record files, resumption, errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dpp.cli import main
from dpp.game.protocol import read_records
from dpp.builtin_problems import builtin_problem


def _json(capsys) -> dict:
    out = capsys.readouterr().out.strip().splitlines()
    return json.loads(out[-1])


def test_rdpp_json_summary_matches_the_record_file(tmp_path, capsys):
    out = tmp_path / "am.jsonl"
    rc = main(["rdpp", "--scenario", "standard-49", "--method", "am", "--episodes", "6", "--observer", "am",
               "--out", str(out), "--json", "--seed", "3"])
    assert rc == 0
    s = _json(capsys)
    for key in ("episodes", "p_true_first50", "p_true_last50", "cost_ratio_mean", "steps_after_ldp_mean"):
        assert key in s
    header, recs = read_records(out)
    assert header["seed"] == 3 and header["agent"] == "am" and len(recs) == 6 == s["episodes"]
    assert s["p_true_first50"] == pytest.approx(np.mean([r.p_true for r in recs]))
    assert s["cost_ratio_mean"] == pytest.approx(np.mean([r.cost_ratio for r in recs]))
    assert s["steps_after_ldp_mean"] == pytest.approx(np.mean([r.steps_after_ldp for r in recs]))


def test_rdpp_text_summary_progress_bar_prefix_and_resume(tmp_path, capsys):
    out = tmp_path / "h.jsonl"
    base = ["rdpp", "--scenario", "standard-49", "--method", "honest", "--observer", "am", "--out", str(out),
            "--prefix", "0.2,0.3"]
    assert main(base + ["--episodes", "3"]) == 0
    cap = capsys.readouterr()
    assert "P(G*|ζ)" in cap.out and "cost ratio 1.000" in cap.out
    assert "rdpp honest" in cap.err  # the progress bar
    assert main(base + ["--episodes", "5", "--no-progress"]) == 0  # resumes: 3 replayed, 2 appended
    assert capsys.readouterr().err == ""
    _, recs = read_records(out)
    assert len(recs) == 5 and all(0.2 <= r.alpha <= 0.3 for r in recs)
    assert len(out.read_text().splitlines()) == 6
    assert main(base + ["--episodes", "2", "--fresh", "--no-progress"]) == 0
    assert len(read_records(out)[1]) == 2


def test_rdpp_with_a_saved_learned_observer(tmp_path, capsys):
    from dpp.cli.rdpp import pretrained_lstm
    from dpp.builtin_problems import builtin_problem

    p = builtin_problem("standard-49")
    obs_file = tmp_path / "obs.pt"
    pretrained_lstm(p, seed=0, quick=True).save(obs_file)
    out = tmp_path / "l.jsonl"
    rc = main(["rdpp", "--scenario", "standard-49", "--method", "am", "--episodes", "4", "--observer", str(obs_file),
               "--update-lr", "0.01", "--out", str(out), "--json", "--no-progress"])
    assert rc == 0
    s = _json(capsys)
    assert s["episodes"] == 4 and s["observer"] == str(obs_file)
    p_true = [r.p_true for r in read_records(out)[1]]
    assert p_true[-1] > p_true[0]  # the same AM path each time: the observer learned it


def test_pirate_json(capsys):
    rc = main(["pirate", "--method", "honest", "--observer", "am", "--interactions", "0,3", "--trials", "20",
               "--pirates", "2", "--json", "--no-progress"])
    assert rc == 0
    s = _json(capsys)
    assert set(s["capture_probability"]) == {"0", "3"}
    assert all(0.0 <= v <= 1.0 for v in s["capture_probability"].values())
    assert s["problem"] == "pirate-49" and s["episodes"] == 3 and s["pirates"] == 2
    assert set(s["capture_ci"]) == {"0", "3"} and s["pirate_rule"] == "anywhere"  # the default
    for n, (lo, hi) in s["capture_ci"].items():
        assert 0.0 <= lo <= s["capture_probability"][n] <= hi <= 1.0
    # the contract of issue 16: the reference pirates per number of interactions, beside the capture
    assert set(s["reference_capture"]) == {"omniscient", "blind"}
    for name, by_n in s["reference_capture"].items():
        assert set(by_n) == {"0", "3"} and all(0.0 <= v <= 1.0 for v in by_n.values())
        for n, (lo, hi) in s["reference_ci"][name].items():
            assert lo <= by_n[n] <= hi


def test_pirate_guards_take_no_pirate_count(capsys):
    rc = main(["pirate", "--method", "honest", "--observer", "am", "--interactions", "1", "--trials", "4",
               "--pirate-rule", "guards", "--json", "--no-progress"])
    assert rc == 0 and _json(capsys)["pirates"] == 4  # one on every wrong goal of pirate-49
    assert main(["pirate", "--method", "honest", "--observer", "am", "--pirate-rule", "guards", "--pirates", "2"]) == 2
    assert "leave out --pirates" in capsys.readouterr().err


def test_pirate_rule_option(capsys):
    rc = main(["pirate", "--method", "honest", "--observer", "am", "--interactions", "2", "--trials", "10",
               "--pirate-rule", "anywhere", "--json", "--no-progress"])
    assert rc == 0
    s = _json(capsys)
    assert s["pirate_rule"] == "anywhere" and set(s["capture_ci"]) == {"2"}


@pytest.mark.parametrize(
    "args",
    [
        ["rdpp", "--scenario", "standard-49", "--method", "nope", "--episodes", "2", "--observer", "am"],
        ["rdpp", "--scenario", "standard-49", "--method", "am", "--episodes", "2", "--observer", "am", "--prefix", "0.7,0.2"],
        ["rdpp", "--scenario", "standard-49", "--method", "am", "--episodes", "2", "--observer", "missing.pt"],
        ["rdpp", "--scenario", "standard-49", "--method", "am", "--episodes", "0", "--observer", "am"],
        ["rdpp", "--scenario", "standard-49", "--method", "am", "--episodes", "2", "--observer", "am", "--update-lr", "0.1"],
        ["pirate", "--method", "am", "--observer", "am", "--interactions", "x"],
        ["pirate", "--method", "am", "--observer", "am", "--trials", "0"],
        ["pirate", "--method", "am", "--observer", "am", "--pirate-rule", "nowhere"],
    ],
)
def test_bad_input_exits_2_with_one_line(tmp_path, capsys, args):
    if args[0] == "rdpp":
        args = args + ["--out", str(tmp_path / "x.jsonl")]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:")


def test_resuming_another_run_exits_2(tmp_path, capsys):
    out = tmp_path / "r.jsonl"
    base = ["rdpp", "--scenario", "standard-49", "--episodes", "2", "--observer", "am", "--out", str(out), "--no-progress"]
    assert main(base + ["--method", "am"]) == 0
    capsys.readouterr()
    assert main(base + ["--method", "honest"]) == 2
    assert "another run" in capsys.readouterr().err


def test_a_run_with_a_freshly_pretrained_observer_resumes_by_replay(tmp_path, capsys):
    """``--observer lstm-quick`` pretrains the same observer from the seed each time, so a second call
    replays the finished episodes exactly (a mismatch would exit 2) and appends the rest."""
    out = tmp_path / "q.jsonl"
    base = ["rdpp", "--scenario", "standard-49", "--method", "ds4", "--observer", "lstm-quick", "--out", str(out),
            "--no-progress", "--json", "--seed", "4"]
    assert main(base + ["--episodes", "3"]) == 0
    first = read_records(out)[1]
    assert main(base + ["--episodes", "5"]) == 0
    s = _json(capsys)
    recs = read_records(out)[1]
    assert s["episodes"] == 5 and len(recs) == 5
    assert [r.to_dict()["prediction"] for r in recs[:3]] == [r.to_dict()["prediction"] for r in first]


# -- long work: progress on stderr, the observer cache, output paths ------------------------------------
def test_json_stays_alone_on_stdout_while_progress_goes_to_stderr(tmp_path, capsys):
    out = tmp_path / "q.jsonl"
    cache = tmp_path / "cache"
    args = ["rdpp", "--scenario", "standard-49", "--method", "honest", "--observer", "lstm-quick", "--episodes", "3",
            "--out", str(out), "--json", "--cache-dir", str(cache), "--fresh"]
    assert main(args) == 0
    cap = capsys.readouterr()
    s = json.loads(cap.out)  # exactly one JSON object on stdout, nothing else
    assert "pretrained the LSTM observer" in cap.err and "rdpp honest" in cap.err
    assert main(args + ["--quiet"]) == 0
    cap = capsys.readouterr()
    assert cap.err == "" and json.loads(cap.out)["episodes"] == 3
    assert s["observer_hash"] == read_records(out)[0]["observer_hash"]
    assert s["observer_weights_sha256"] == read_records(out)[0]["observer_weights_sha256"]  # the starting weights


@pytest.mark.slow
def test_a_second_run_loads_the_cached_observer_and_gives_identical_records(tmp_path, capsys):
    cache = tmp_path / "cache"
    outs = [tmp_path / f"r{i}.jsonl" for i in range(3)]
    base = ["rdpp", "--scenario", "standard-49", "--method", "am", "--observer", "lstm-quick", "--episodes", "4",
            "--seed", "7", "--cache-dir", str(cache)]
    assert main(base + ["--out", str(outs[0])]) == 0
    assert "pretrained the LSTM observer" in capsys.readouterr().err
    entries = list((cache / "observers").glob("*.pt"))
    assert len(entries) == 1
    assert main(base + ["--out", str(outs[1])]) == 0
    err = capsys.readouterr().err
    assert "loaded the pretrained LSTM observer" in err and "pretrained the LSTM observer on" not in err
    assert main(base + ["--out", str(outs[2]), "--no-cache"]) == 0  # trained afresh: the same network
    capsys.readouterr()
    (h0, r0), (h1, r1), (h2, r2) = (read_records(o) for o in outs)
    assert h0["observer_hash"] == h1["observer_hash"] == entries[0].stem
    assert h0["observer_weights_sha256"] == h1["observer_weights_sha256"] == h2["observer_weights_sha256"]
    strip = lambda recs: [{k: v for k, v in r.to_dict().items() if k != "timings"} for r in recs]  # noqa: E731
    assert strip(r0) == strip(r1) == strip(r2)
    # another seed is another observer, another cache entry
    assert main(base[:-4] + ["--seed", "8", "--cache-dir", str(cache), "--out", str(tmp_path / "s8.jsonl")]) == 0
    assert len(list((cache / "observers").glob("*.pt"))) == 2
    # a damaged entry is retrained, not trusted
    entries[0].write_bytes(b"garbage")
    assert main(base + ["--out", str(tmp_path / "r3.jsonl")]) == 0
    assert "damaged cached observer" in capsys.readouterr().err
    assert strip(read_records(tmp_path / "r3.jsonl")[1]) == strip(r0)


def test_resuming_with_other_settings_names_the_fresh_flag(tmp_path, capsys):
    out = tmp_path / "a.jsonl"
    base = ["rdpp", "--scenario", "standard-49", "--observer", "am", "--episodes", "2", "--out", str(out), "--quiet"]
    assert main(base + ["--method", "am"]) == 0
    assert main(base + ["--method", "honest"]) == 2
    err = capsys.readouterr().err
    assert "--fresh" in err and "resume=False" not in err.split("(")[0]


def test_short_runs_say_what_was_averaged(tmp_path, capsys):
    base = ["rdpp", "--scenario", "standard-49", "--method", "honest", "--observer", "am", "--quiet"]
    assert main(base + ["--episodes", "7", "--out", str(tmp_path / "a.jsonl")]) == 0
    text = capsys.readouterr().out
    assert "over all 7 episodes" in text and "first 50" not in text and "last 50" not in text
    assert main(base + ["--episodes", "60", "--out", str(tmp_path / "b.jsonl"), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["window"] == 50 and s["episodes"] == 60 and s["p_true_windows"] == {"1-50": s["p_true_first"]}


@pytest.mark.parametrize("command", [
    ["rdpp", "--scenario", "standard-49", "--method", "am", "--observer", "am", "--episodes", "1", "--out"],
    ["plan", "--scenario", "standard-49", "--method", "am", "--plot"],
    ["observer", "train", "--scenario", "standard-49", "--epochs", "1", "--out"],
])
def test_every_output_file_needs_an_existing_folder(tmp_path, capsys, command):
    target = tmp_path / "missing" / "x.out"
    assert main(command + [str(target)]) == 2
    err = capsys.readouterr().err
    assert f"folder {str(target.parent)!r} does not exist" in err and "mkdir -p" in err
    assert not target.parent.exists()  # nothing was created


def test_rdpp_resample_goal_draws_the_true_goal_each_episode(tmp_path, capsys):
    base = ["rdpp", "--scenario", "standard-49", "--method", "honest", "--episodes", "12", "--observer", "am",
            "--no-progress", "--json", "--seed", "1"]
    fixed, drawn = tmp_path / "fixed.jsonl", tmp_path / "drawn.jsonl"
    assert main(base + ["--out", str(fixed)]) == 0
    assert main(base + ["--out", str(drawn), "--resample-goal"]) == 0
    capsys.readouterr()
    h_fixed, r_fixed = read_records(fixed)
    h_drawn, r_drawn = read_records(drawn)
    assert not h_fixed["resample_true_goal"] and h_drawn["resample_true_goal"]
    p = builtin_problem("standard-49")
    assert {r.true_goal for r in r_fixed} == {p.true_goal}
    goals = [r.true_goal for r in r_drawn]
    assert len(set(goals)) > 1, goals  # 12 seeded draws among the candidates
    goal_cells = p.goals
    for r in r_drawn:  # every episode's honest path ends at its own true goal, optimally
        assert r.trajectory.end == goal_cells[r.true_goal] and r.cost_ratio == pytest.approx(1.0)
