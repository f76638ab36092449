"""Shared fixtures: the benchmark shipped with the package (``dpp/data/drl``) and small hand-made problems."""

from __future__ import annotations

import json
import os
import tempfile
import warnings
from pathlib import Path

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")
# Pretrained observers are cached on disk; the tests use a cache of their own, never the user's.
os.environ["DPP_CACHE_DIR"] = tempfile.mkdtemp(prefix="dpp-test-cache-")

from dpp.drl import benchmark_dir

DRL = benchmark_dir()


@pytest.fixture(scope="session")
def drl_dir() -> Path:
    assert (DRL / "drl.GR").exists(), f"the packaged benchmark is missing from {DRL}"
    return DRL


@pytest.fixture(scope="session")
def drl_records(drl_dir):
    from dpp import read_problems

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return read_problems(drl_dir / "drl.GR", diagonal_cost=1.414)


@pytest.fixture(scope="session")
def reference_sample(drl_dir) -> list[dict]:
    return json.loads((drl_dir / "reference_sample.json").read_text())["problems"]


@pytest.fixture(scope="module")
def one_torch_thread():
    """Tiny LSTMs run fastest on one thread (and very slowly on two busy cores)."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
