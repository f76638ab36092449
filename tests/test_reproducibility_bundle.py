"""Bundles of pretrained observers (:mod:`dpp.game.observer_bundle`): an experiment's observers packed
with the hashes of their files and weights, rerun against with ``--observers-from``, and every file that
is not the one its manifest (or its folder's runs) names refused before the cache is touched.

Oracles: hashlib over the folder's own files, the weight hashes the experiment's runs recorded, the
records of the original runs (a rerun against the bundle on this machine must give them bit for bit),
and observers changed on purpose (one online update, saved under the original's name).
"""

from __future__ import annotations

import hashlib
import io
import json
import shutil
import tarfile
from pathlib import Path

import pytest

from dpp.errors import ObserverFileError

QUICK_EPISODES = 2


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    """An experiment folder with one pretrained quick observer (drl-13, seed 0) and two runs against it."""
    from dpp.game.experiment import ExperimentConfig, run_experiment

    out = tmp_path_factory.mktemp("bundle") / "a"
    run_experiment("drl-13", ["honest", "am"], [0], QUICK_EPISODES, out, config=ExperimentConfig(observer="lstm-quick"),
                   workers=0)
    return out


def _key(folder: Path) -> str:
    (pt,) = (folder / "observers").glob("*.pt")
    return pt.stem


def _recorded_weights(folder: Path) -> set[str]:
    index = json.loads((folder / "index.json").read_text())
    return {r["observer_weights_sha256"] for r in index["runs"].values()}


def _replace_with_other_weights(path: Path) -> str:
    """Overwrite observer file ``path`` with the same observer after one online update (a valid observer
    of the same problem, other weights); returns the new weight hash."""
    from dpp.builtin_problems import builtin_problem
    from observers.lstm import LSTMObserver
    from planners import honest_path

    problem = builtin_problem("drl-13")
    obs = LSTMObserver.load(path, problem)
    obs.update(honest_path(problem), 0)
    obs.save(path)
    return obs.weights_sha256()


def _wanted():
    from dpp.builtin_problems import builtin_problem

    return [(builtin_problem("drl-13"), 0)]


def test_a_bundle_lists_the_recorded_weights_is_deterministic_and_verifies(folder, tmp_path):
    from dpp.game.observer_bundle import BUNDLE_FORMAT, MANIFEST, manifest_entry_keys, verify_bundle, write_bundle

    key = _key(folder)
    manifest = write_bundle(folder, tmp_path / "one.tar.xz")
    write_bundle(folder, tmp_path / "two.tar.xz")
    assert (tmp_path / "one.tar.xz").read_bytes() == (tmp_path / "two.tar.xz").read_bytes()  # no dates in it
    (entry,) = manifest["observers"]
    assert manifest["format"] == BUNDLE_FORMAT and manifest["observer"] == "lstm-quick"
    assert set(entry) == set(manifest_entry_keys())
    assert (entry["key"], entry["problem"], entry["seed"]) == (key, "drl-13", 0)
    assert {entry["observer_weights_sha256"]} == _recorded_weights(folder)  # what both runs faced
    pt = folder / "observers" / f"{key}.pt"
    assert entry["file_sha256"] == hashlib.sha256(pt.read_bytes()).hexdigest()
    with tarfile.open(tmp_path / "one.tar.xz") as tar:
        names = tar.getnames()
        assert tar.extractfile(f"observers/{key}.pt").read() == pt.read_bytes()
        assert all(m.mtime == 0 and m.uid == 0 for m in tar.getmembers())
    assert names == [MANIFEST, f"observers/{key}.pt", f"observers/{key}.check.json"]
    assert verify_bundle(tmp_path / "one.tar.xz") == json.loads(json.dumps(manifest))


def test_an_experiment_reruns_against_a_bundle_bit_for_bit(folder, tmp_path):
    from dpp.game.experiment import ExperimentConfig, RunSpec, read_experiment, run_experiment, run_file
    from dpp.game.observer_bundle import write_bundle
    from dpp.game.protocol import read_records

    write_bundle(folder, tmp_path / "obs.tar.xz")
    again = run_experiment("drl-13", ["am"], [0], QUICK_EPISODES, tmp_path / "b", config=ExperimentConfig(observer="lstm-quick"),
                           workers=0, observers_from=tmp_path / "obs.tar.xz")
    assert read_experiment(tmp_path / "b")["pretrainings"] == {}  # nothing pretrained here
    assert {again.summary["observer_weights"]["by_run"]["drl-13|am|0"]} == _recorded_weights(folder)
    _, before = read_records(run_file(folder, RunSpec("drl-13", "am", 0)))
    _, after = read_records(run_file(tmp_path / "b", RunSpec("drl-13", "am", 0)))
    assert [r.p_true for r in after] == [r.p_true for r in before]  # same machine, same weights: same records
    assert [r.prediction for r in after] == [r.prediction for r in before]
    assert [r.p_true_along for r in after] == [r.p_true_along for r in before]


def test_a_replaced_observer_file_is_refused_when_bundled_and_when_imported(folder, tmp_path):
    from dpp.game.observer_bundle import observers_from, write_bundle

    copy = tmp_path / "c"
    shutil.copytree(folder, copy)
    new = _replace_with_other_weights(copy / "observers" / f"{_key(folder)}.pt")
    (old,) = _recorded_weights(folder)
    with pytest.raises(ObserverFileError, match=f"holds weights {new} but its runs recorded {old}"):
        write_bundle(copy, tmp_path / "c.tar.xz")
    assert not (tmp_path / "c.tar.xz").exists()
    with pytest.raises(ObserverFileError, match="drl-13 seed 0.*the folder's runs recorded"):
        observers_from(copy, _wanted(), quick=True, cache_dir=tmp_path / "cache")
    assert not (tmp_path / "cache").exists()  # refused before the cache was touched


def test_a_tampered_bundle_is_refused_naming_the_observer(folder, tmp_path):
    from dpp.cli import main
    from dpp.game.observer_bundle import MANIFEST, observers_from, unpack_bundle, verify_bundle, write_bundle

    key = _key(folder)
    write_bundle(folder, tmp_path / "obs.tar.xz")
    manifest = unpack_bundle(tmp_path / "obs.tar.xz", tmp_path / "d")
    new = _replace_with_other_weights(tmp_path / "d" / "observers" / f"{key}.pt")
    with pytest.raises(ObserverFileError, match="drl-13 seed 0.*not the file its manifest lists"):
        verify_bundle(tmp_path / "d")
    # a manifest edited to the new file's bytes still names the old weights: caught by the weights
    manifest["observers"][0]["file_sha256"] = hashlib.sha256((tmp_path / "d" / "observers" / f"{key}.pt").read_bytes()).hexdigest()
    (tmp_path / "d" / MANIFEST).write_text(json.dumps(manifest))
    old = manifest["observers"][0]["observer_weights_sha256"]
    with pytest.raises(ObserverFileError, match=f"holds weights {new} but its manifest says {old}"):
        observers_from(tmp_path / "d", _wanted(), quick=True, cache_dir=tmp_path / "cache")
    assert not (tmp_path / "cache").exists()
    with pytest.raises(ObserverFileError, match="bundles 'lstm-quick' observers, the experiment needs 'lstm'"):
        observers_from(tmp_path / "obs.tar.xz", _wanted(), quick=False, cache_dir=tmp_path / "cache")
    assert main(["observer", "verify", str(tmp_path / "d")]) == 2
    assert main(["observer", "verify", str(tmp_path / "obs.tar.xz")]) == 0


def test_a_bundle_with_a_foreign_member_is_refused_and_nothing_lands_outside(tmp_path):
    from dpp.game.observer_bundle import unpack_bundle

    with tarfile.open(tmp_path / "evil.tar.xz", "w:xz") as tar:
        info = tarfile.TarInfo("../escaped.txt")
        info.size = 2
        tar.addfile(info, io.BytesIO(b"hi"))
    with pytest.raises(ObserverFileError, match="'../escaped.txt' is not part of an observer bundle"):
        unpack_bundle(tmp_path / "evil.tar.xz", tmp_path / "x")
    assert not (tmp_path / "escaped.txt").exists()
    (tmp_path / "junk.tar.xz").write_bytes(b"not an archive")
    with pytest.raises(ObserverFileError, match="not a readable observer bundle"):
        unpack_bundle(tmp_path / "junk.tar.xz", tmp_path / "y")


def test_the_cli_bundles_and_verifies_and_refuses_what_is_no_experiment(folder, tmp_path, capsys):
    from dpp.cli import main

    out = tmp_path / "obs.tar.xz"
    assert main(["observer", "bundle", str(folder), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert _key(folder) in text and next(iter(_recorded_weights(folder))) in text
    assert main(["observer", "verify", str(out), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["observers"][0]["key"] == _key(folder)
    assert main(["observer", "bundle", str(tmp_path), "--out", str(tmp_path / "x.tar.xz")]) == 2
    assert "not an experiment folder" in capsys.readouterr().err
    assert main(["observer", "bundle", str(folder), "--out", str(tmp_path / "x.zip")]) == 2
    assert ".tar.xz" in capsys.readouterr().err
