"""Record files of the learned agents replay bit for bit: every agent kind (frozen, naive, DeMP, first-order
DeMP, DeMP of the ``adaptive`` profile) on every action space (grid moves, 16 headings, Gaussian steps).

The small files under ``tests/data/agent_records/`` were written by the code of the time before the agents
were rebuilt around one SAC agent with strategies (issue 27), with tiny settings (the method strings below),
4 episodes of seed 0 on ``drl-13`` / ``drl-13-c`` against AM.  A replay is the protocol's resume: every
episode's path and prediction must equal the file's (:func:`dpp.game.protocol.run_rdpp` raises
``ResumeError`` otherwise), and the run header (the agent's class and every setting) must be the same.

The only committed per-episode records of learned agents against a cost-based observer,
``results/continuous/gaussian-drl-13-c/*.jsonl`` (commit 8365a34), do not replay here with the code from
before the rebuild, nor with that commit's own code (episode 0 differs already in the behaviour-cloning
loss: another machine's floating point; checked with the README's ``python -m dpp rdpp`` command), so they
are not the reference; the files under ``tests/data/agent_records/`` are.
"""

from __future__ import annotations

import json
from dataclasses import fields
from pathlib import Path

import pytest

from dpp.builtin_problems import builtin_problem
from dpp.environment import environment
from dpp.game.protocol import ResumeError, read_records, run_rdpp
from dpp.game.registry import make_cost_observer
from learners import factories
from learners.config import LearnerConfig

pytestmark = pytest.mark.usefixtures("one_torch_thread")

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data" / "agent_records"

_MAKE = {"frozen": factories.make_frozen, "naive": factories.make_naive, "demp": factories.make_demp,
         "demp-fo": factories.make_demp_fo}
_FIELDS = {f.name for f in fields(LearnerConfig)}


def _agent_of_header(header: dict, problem):
    """The fresh agent a record's header describes: its method's factory with every setting it records."""
    settings = {k: v for k, v in header["agent_settings"].items() if k in _FIELDS}
    settings = {k: tuple(v) if isinstance(v, list) else v for k, v in settings.items()}
    return _MAKE[header["agent"]](problem, header["seed"], **settings)


def _replay(path: Path, tmp_path: Path, episodes: int) -> None:
    """Replay the first ``episodes`` episodes of the record ``path`` (a copy cut there) with a fresh agent."""
    header = json.loads(path.read_text().splitlines()[0])
    copy = tmp_path / path.name
    with path.open() as src, copy.open("w") as dst:
        for _ in range(episodes + 1):
            dst.write(src.readline())
    problem = builtin_problem(header["problem"]["name"])
    agent = _agent_of_header(header, problem)
    assert agent.describe()["class"] == header["agent_settings"]["class"]
    observer = make_cost_observer(header["observer"], problem)
    run_rdpp(problem, agent, observer, episodes, seed=header["seed"], out_path=copy, resume=True,
             prefix_range=tuple(header["prefix_range"]), step_cap_factor=header["step_cap_factor"])
    assert copy.read_bytes() == b"".join(path.open("rb").readlines()[: episodes + 1])  # nothing rewritten


_SMALL = sorted(p.name for p in DATA.glob("*.jsonl"))


def test_every_agent_kind_and_action_space_has_a_golden_record():
    want = {f"{a}-{k}.jsonl" for a in ("grid", "headings", "gaussian")
            for k in ("frozen", "naive", "demp", "demp-fo", "demp-adaptive")}
    assert set(_SMALL) == want


def _machine_differs() -> list[str]:
    """The software and machine facts on which this process differs from the one that wrote the goldens
    (``ENVIRONMENT.json``): torch's CPU kernels give other floats on other CPUs (issue 31)."""
    recorded = json.loads((DATA / "ENVIRONMENT.json").read_text())
    here = environment(load_torch=True)
    differs = [f"{k} {recorded[k]!r} there, {here.get(k)!r} here" for k in recorded
               if k != "note" and here.get(k) != recorded[k]]
    # a fact the goldens did not record (the CPU generation, recorded since) cannot vouch for the same machine
    return differs + [f"{k} unrecorded there, {here[k]!r} here" for k in ("cpu_generation",)
                      if k not in recorded and here.get(k) is not None]


@pytest.mark.parametrize("name", _SMALL)
def test_a_golden_record_replays_bit_for_bit(name, tmp_path):
    header, records = read_records(DATA / name)
    assert len(records) == 4
    try:
        _replay(DATA / name, tmp_path, 4)
    except ResumeError:
        differs = _machine_differs()
        if differs:  # bit for bit holds on the recording machine only; elsewhere a mismatch is expected
            pytest.xfail(f"another machine than the goldens' ({'; '.join(differs)}): not bit for bit here")
        raise
