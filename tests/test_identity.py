"""Which observer and which machine a run was made with: the weights' content hash, the environment
block of run headers, resuming files written before either was recorded, and ``--version --verbose``.

Oracles: hand-made arrays whose bytes differ only in layout or byte order, a saved and reloaded
observer, an online update that changes the weights, and record files edited to look like old ones.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from dpp.fileio import arrays_sha256
from dpp.game.protocol import PlannerAgent, ResumeError, read_records, run_header, run_rdpp

from conftest import RandomOptimalPlanner, without_timings

ROOT = Path(__file__).resolve().parents[1]


def _lstm(problem, seed: int = 1):
    from observers.lstm import LSTMObserver, LSTMObserverConfig

    return LSTMObserver(problem, LSTMObserverConfig(hidden=8, head_hidden=8, update_lr=1e-2, seed=seed))


# -- the content hash ------------------------------------------------------------------------------
def test_arrays_sha256_is_by_content_not_layout_or_byte_order_and_sees_names_dtypes_and_shapes():
    a = np.arange(12, dtype=np.float32).reshape(3, 4)
    h = arrays_sha256({"w": a, "b": np.ones(2)})
    assert len(h) == 64 and h == arrays_sha256({"b": np.ones(2), "w": np.asfortranarray(a)})
    assert h == arrays_sha256({"w": a.astype(">f4"), "b": np.ones(2)})
    assert h != arrays_sha256({"w": a.reshape(4, 3), "b": np.ones(2)})
    assert h != arrays_sha256({"w": a.astype(np.float64), "b": np.ones(2)})
    assert h != arrays_sha256({"v": a, "b": np.ones(2)})
    assert arrays_sha256({"x": np.zeros(0)}) != arrays_sha256({})


def test_weights_hash_survives_save_and_load_and_changes_with_an_update(small, tmp_path):
    from observers.lstm import LSTMObserver
    from planners import honest_path

    obs = _lstm(small)
    h = obs.weights_sha256()
    assert h == _lstm(small).weights_sha256() != _lstm(small, seed=2).weights_sha256()
    obs.save(tmp_path / "o.pt")
    assert LSTMObserver.load(tmp_path / "o.pt", small).weights_sha256() == h == obs.clone().weights_sha256()
    obs.update(honest_path(small), 0)
    assert obs.weights_sha256() != h
    assert obs.pretraining_data_sha256() is None  # never pretrained: no data


def test_pretrained_observer_has_a_data_hash_and_the_cache_gives_back_the_same_weights(tmp_path):
    from dpp.builtin_problems import builtin_problem
    from observers.cache import pretrained_observer

    p = builtin_problem("standard-49")
    first, key = pretrained_observer(p, 0, quick=True, cache_dir=tmp_path)
    again, key2 = pretrained_observer(p, 0, quick=True, cache_dir=tmp_path)
    assert key == key2 and first.weights_sha256() == again.weights_sha256()
    data = first.pretraining_data_sha256()
    assert data is not None and len(data) == 64 and data == again.pretraining_data_sha256()


# -- the run header --------------------------------------------------------------------------------
def test_headers_name_a_learned_observer_by_its_starting_weights_and_a_cost_based_one_not(small, tmp_path):
    from dpp.game.observers import make_cost_observer
    from observers.base import FixedObserver

    obs = _lstm(small)
    start = obs.weights_sha256()
    run_rdpp(small, PlannerAgent(RandomOptimalPlanner()), obs, 3, seed=2, out_path=tmp_path / "r.jsonl")
    header, _ = read_records(tmp_path / "r.jsonl")
    assert header["observer_weights_sha256"] == start != obs.weights_sha256()  # before the run, not after
    assert "observer_data_sha256" in header
    fixed = run_header(small, PlannerAgent(RandomOptimalPlanner()), FixedObserver(_lstm(small)), 2)
    assert fixed["observer_weights_sha256"] == start
    am = run_header(small, PlannerAgent(RandomOptimalPlanner()), make_cost_observer("am", small), 2)
    assert "observer_weights_sha256" not in am and "observer_data_sha256" not in am


def test_headers_record_the_environment(small):
    from dpp.environment import ENVIRONMENT_VARIABLES, environment

    env = run_header(small, PlannerAgent(RandomOptimalPlanner()), _lstm(small), 2)["environment"]
    assert json.loads(json.dumps(env)) == env
    for key in ("python", "numpy", "scipy", "numba", "torch", "torch_cpu_capability", "torch_threads",
                "torch_interop_threads", "machine", "system", "cpu_model", "env"):
        assert key in env
    assert env["torch_loaded"] and env["torch_cpu_capability"] and env["torch_threads"] >= 1
    assert set(env["env"]) <= set(ENVIRONMENT_VARIABLES)
    assert environment()["numpy"] == np.__version__


def test_environment_reads_torch_only_when_loaded():
    code = ("import sys; from dpp.environment import environment; e = environment(); "
            "print('torch' in sys.modules, e['torch_loaded'], e['torch_cpu_capability'])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={**__import__("os").environ, "MKL_CBWR": "AVX2"}).stdout.split()
    assert out == ["False", "False", "None"]


def test_version_verbose_prints_the_environment():
    import os

    run = subprocess.run([sys.executable, "-m", "dpp", "--version", "--verbose"], capture_output=True, text=True,
                         env={**os.environ, "MKL_CBWR": "AVX2"}, cwd=ROOT)
    assert run.returncode == 0, run.stderr
    lines = run.stdout.splitlines()
    assert lines[0].startswith("dpp ")
    fields = dict(line.split(": ", 1) for line in lines[1:])
    for key in ("python", "numpy", "torch", "torch_cpu_capability", "torch_threads", "machine", "env MKL_CBWR"):
        assert key in fields
    assert fields["env MKL_CBWR"] == "AVX2" and fields["torch_cpu_capability"] != "-"


# -- resuming files of before ----------------------------------------------------------------------
def _edit_header(path: Path, change) -> None:
    lines = path.read_text().splitlines(keepends=True)
    header = json.loads(lines[0])
    change(header)
    path.write_text(json.dumps(header) + "\n" + "".join(lines[1:]))


def test_a_file_written_without_the_identity_and_environment_resumes(small, tmp_path):
    out = tmp_path / "r.jsonl"
    ref = run_rdpp(small, PlannerAgent(RandomOptimalPlanner()), _lstm(small), 5, seed=2)
    run_rdpp(small, PlannerAgent(RandomOptimalPlanner()), _lstm(small), 3, seed=2, out_path=out)

    def strip(h):
        for key in ("observer_weights_sha256", "observer_data_sha256", "environment"):
            del h[key]

    _edit_header(out, strip)
    resumed = run_rdpp(small, PlannerAgent(RandomOptimalPlanner()), _lstm(small), 5, seed=2, out_path=out)
    assert without_timings(resumed) == without_timings(ref)
    header, records = read_records(out)
    assert "observer_weights_sha256" not in header and len(records) == 5  # the file's own header stays


def test_a_file_whose_observer_had_other_weights_is_refused_and_another_environment_is_not(small, tmp_path):
    out = tmp_path / "r.jsonl"
    run_rdpp(small, PlannerAgent(RandomOptimalPlanner()), _lstm(small), 3, seed=2, out_path=out)
    _edit_header(out, lambda h: h["environment"].update(machine="elsewhere", torch="0.0"))
    run_rdpp(small, PlannerAgent(RandomOptimalPlanner()), _lstm(small), 4, seed=2, out_path=out)
    _edit_header(out, lambda h: h.update(observer_weights_sha256="0" * 64))
    with pytest.raises(ResumeError, match="observer_weights_sha256"):
        run_rdpp(small, PlannerAgent(RandomOptimalPlanner()), _lstm(small), 5, seed=2, out_path=out)


# -- rerunning against the exact observers -----------------------------------------------------------
def test_an_experiment_reruns_against_the_observers_of_another_folder(tmp_path, capsys):
    from dpp.cli import main
    from dpp.errors import ObserverFileError
    from dpp.game.experiment import ExperimentConfig, RunSpec, read_experiment, run_experiment, run_file

    quick = ExperimentConfig(observer="lstm-quick")
    first = run_experiment("drl-13", ["honest"], [0], 2, tmp_path / "a", config=quick, workers=0)
    weights = first.index[RunSpec("drl-13", "honest", 0).run_id]["observer_weights_sha256"]
    assert weights and read_experiment(tmp_path / "a")["pretrainings"]  # pretrained there
    again = run_experiment("drl-13", ["am"], [0], 2, tmp_path / "b", config=quick, workers=0,
                           observers_from=tmp_path / "a")
    assert read_experiment(tmp_path / "b")["pretrainings"] == {}  # none pretrained here
    header, _ = read_records(run_file(tmp_path / "b", RunSpec("drl-13", "am", 0)))
    assert header["observer_weights_sha256"] == weights == again.summary["observer_weights"]["by_run"]["drl-13|am|0"]
    with pytest.raises(ObserverFileError, match="seed 1"):  # seed 1 was never pretrained in a
        run_experiment("drl-13", ["am"], [1], 2, tmp_path / "c", config=quick, workers=0, observers_from=tmp_path / "a")
    assert main(["experiment", "--suite", "drl-13", "--methods", "honest", "--seeds", "1", "--episodes", "2",
                 "--observer", "am", "--observers-from", str(tmp_path / "a"), "--out", str(tmp_path / "d")]) == 2
    assert "--observers-from" in capsys.readouterr().err and not (tmp_path / "d").exists()
