"""The core's one copy of the file helpers: plain values, strict JSON, atomic writes, random states."""

import json
import math

import numpy as np
import pytest

from dpp.fileio import (as_read_back, atomic_path, json_text, plain_rng_state, restore_rng_state, to_plain,
                        torch_save_atomic, write_atomic)


def test_to_plain_turns_numpy_and_tuples_into_python_and_keeps_what_is_plain():
    got = to_plain({"f": np.float32(0.25), "i": np.int16(-3), "b": np.bool_(False), "t": (1, "x", None),
                    2: np.array([[1.5, 2.0]]), "ok": True})
    assert got == {"f": 0.25, "i": -3, "b": False, "t": [1, "x", None], "2": [[1.5, 2.0]], "ok": True}
    assert type(got["b"]) is bool and type(got["i"]) is int and type(got["f"]) is float
    assert math.isnan(to_plain(float("nan"))) and to_plain(np.float64("inf"), nan_as_none=True) is None
    assert to_plain([np.float32("nan")], nan_as_none=True) == [None]


def test_unknown_objects_are_stringified_or_refused():
    class Thing:
        def __str__(self):
            return "thing"

    assert to_plain({"a": Thing()}) == {"a": "thing"}
    with pytest.raises(TypeError, match="Thing"):
        to_plain({"a": Thing()}, unknown=None)
    with pytest.raises(TypeError):
        json_text({"a": object()})


def test_json_text_is_strict_json_that_reads_back():
    text = json_text({"p": float("nan"), "q": (np.float64(1.0), float("-inf")), "n": np.int64(3)})
    assert text.endswith("}\n") and "NaN" not in text and "Infinity" not in text
    assert json.loads(text) == {"p": None, "q": [1.0, None], "n": 3}
    assert as_read_back({"r": (0.4, 0.6), 1: "x"}) == {"r": [0.4, 0.6], "1": "x"}


def test_a_failed_writer_leaves_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "index.json"
    write_atomic(target, "old")
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_text("half")
            raise RuntimeError("killed mid-write")
    assert target.read_text() == "old" and sorted(p.name for p in tmp_path.iterdir()) == ["index.json"]
    write_atomic(target, b"new")
    assert target.read_bytes() == b"new" and sorted(p.name for p in tmp_path.iterdir()) == ["index.json"]


def test_a_torch_payload_is_written_whole_and_reads_back(tmp_path):
    torch = pytest.importorskip("torch")
    target = tmp_path / "agent.pt"
    torch_save_atomic({"w": torch.arange(3.0), "n": 2}, target)
    back = torch.load(target, weights_only=True)
    assert back["n"] == 2 and torch.equal(back["w"], torch.arange(3.0))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["agent.pt"]


@pytest.mark.parametrize("bit_generator", [np.random.PCG64, np.random.Philox, np.random.MT19937])
def test_a_random_state_survives_json_and_restores_the_stream(bit_generator):
    rng = np.random.Generator(bit_generator(11))
    rng.random(5)
    state = json.loads(json.dumps(plain_rng_state(rng.bit_generator.state)))
    other = np.random.Generator(bit_generator(0))
    other.bit_generator.state = restore_rng_state(state)
    assert np.array_equal(other.random(8), rng.random(8))
