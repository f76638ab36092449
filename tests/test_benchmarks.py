"""Every benchmark script runs, from the repository root as ``benchmarks/README.md`` says, with its
smallest options (``--smoke``).

The scripts are not collected by pytest and time nothing here; this only keeps them working (a record
field renamed under them once made two of them die with a ``KeyError`` after 20 s).  The observer cache
is the tests' own (``DPP_CACHE_DIR``, set in ``conftest.py``).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = sorted((ROOT / "benchmarks").glob("bench_*.py"))


def test_every_benchmark_is_found_and_documented():
    assert len(SCRIPTS) >= 7, SCRIPTS
    readme = (ROOT / "benchmarks" / "README.md").read_text()
    for script in SCRIPTS:
        assert f"`{script.name}`" in readme, f"{script.name} has no section in benchmarks/README.md"
        assert "--smoke" in script.read_text(), f"{script.name} has no --smoke option"


@pytest.mark.slow
@pytest.mark.parametrize("script", SCRIPTS, ids=[s.stem for s in SCRIPTS])
def test_benchmark_runs_with_its_smallest_options(script):
    env = {**os.environ, "MPLBACKEND": "Agg", "OMP_NUM_THREADS": "1"}
    cp = subprocess.run([sys.executable, str(script.relative_to(ROOT)), "--smoke"], cwd=ROOT, env=env,
                        capture_output=True, text=True, timeout=240)
    assert cp.returncode == 0, f"{script.name} --smoke failed:\n{cp.stdout[-2000:]}\n{cp.stderr[-4000:]}"
    assert cp.stdout.strip(), f"{script.name} --smoke printed nothing"
    assert "Traceback" not in cp.stderr
