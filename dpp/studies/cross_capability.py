"""The cross-capability measurement of issue 31 item 4: one observer's weights rerun under several torch CPU capabilities.

One learned observer, ``drl-22`` seed 0 (the configuration of the committed ``drl-49`` grids), pretrained
once; AM, the frozen control and adaptive DeMP (:data:`METHODS`) for 400 episodes against those very
weights (``--observers-from``) under several torch CPU capabilities; the same observer pretrained under
each capability; the cost of the switches.  The findings are in ``docs/reproducibility.md`` ("What
reproduces"), the committed numbers in ``results/reproducibility/``.  Four subcommands, from the
repository root (about 20 CPU minutes in all, most of it DeMP)::

    python -m dpp study cross_capability pretrain out/repro
    python -m dpp study cross_capability measure out/repro
    python -m dpp study cross_capability cost out/repro
    python -m dpp study cross_capability summarize out/repro --write results/reproducibility

``pretrain``, ``measure`` and ``cost`` run one ``python -m dpp experiment`` per condition, one at a
time and niced (``nice -n 10``: a shared machine), each in a process of its own: the capability's
environment variables (:data:`SETTINGS`: ``ATEN_CPU_CAPABILITY``, ``MKL_CBWR``) act only before torch is
imported, so they cannot be set from this process.  A condition whose ``OUT/NAME/summary.json`` exists
is skipped ("done before"), so a killed measurement resumes; the ``--json`` summary of each run goes to
``OUT/NAME.json``; the first condition that fails stops the rest (its exit status is returned).
``--dry-run`` prints each command with the variables it sets instead of running it; ``--python`` is the
interpreter of the runs (default: this one).

* ``pretrain`` (:func:`pretrain_conditions`): the observer pretrained under the machine's own capability
  in ``OUT/pre`` (one AM episode: the observer ``measure`` reruns against) and under ``avx2`` and
  ``default`` (AM's 400 episodes: against one observer AM's window means hardly depend on the
  capability, so they tell the weights apart by their effect); prints each one's weight hash and
  pretraining CPU seconds;
* ``measure`` (:func:`measure_conditions`): the three methods for 400 episodes against ``--observers``
  (default ``OUT/pre``; or the committed bundle ``results/reproducibility/observer-drl-22-seed0.tar.xz``)
  as ``a1``, ``a2`` (the machine's own capability, twice), ``avx2``, ``default`` and ``deterministic``;
* ``cost`` (:func:`cost_conditions`): the 400-episode runs shared a loaded machine (their CPU times vary
  by 10-40 % between two identical runs), so the cost is measured apart: DeMP for 60 episodes under each
  setting, the settings interleaved, two rounds (``cost-SETTING-ROUND``);
* ``summarize`` (:func:`summarize`): per run the window means of P(G*|ζ), the cost ratio, the CPU and
  wall time, the torch capability its header records, and how its records compare with the first run
  under the machine's own capability, ``a1`` (bit for bit, or from which episode they differ); then the
  spread across capabilities (max - min per method and window), the cost benchmark and the pretrainings.
  It prints them; ``--write DIR`` writes ``runs.csv`` and ``summary.json`` there.  ``--methods``,
  ``--episodes`` (a run with fewer records is left out) and ``--windows`` default to the measurement's
  (:data:`METHODS`, 400, :data:`WINDOWS`).

The ``deterministic`` setting runs the experiment with ``torch.use_deterministic_algorithms(True)`` set
first: ``python -m dpp.studies.cross_capability --deterministic-entry experiment ...``
(:func:`deterministic_entry`), in its one process (``--workers 0``).
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
import os
import shlex
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from dpp.errors import DPPError

__all__ = ["CONDITIONS", "CAPABILITIES", "METHODS", "WINDOWS", "PRETRAININGS", "COST_SETTINGS", "COST_METHOD",
           "SETTINGS", "Condition", "pretrain_conditions", "measure_conditions", "cost_conditions",
           "run_conditions", "run_columns", "summarize", "deterministic_entry", "main"]

#: The folders of ``measure`` (the condition names of ``runs.csv``).
CONDITIONS = ("a1", "a2", "avx2", "default", "deterministic")
#: The capability runs whose spread is the cross-capability tolerance (a2 and deterministic are reruns
#: of a1's capability).
CAPABILITIES = ("a1", "avx2", "default")
METHODS = ("am", "frozen", "demp:profile=adaptive:meta_query=next")
#: The episode windows of P(G*|ζ) (first and last episode, 1-based, inclusive): the paper's.
WINDOWS = ((1, 50), (151, 200), (351, 400))
#: The folders of ``pretrain``: the observer pretrained under each capability.
PRETRAININGS = ("pre", "pre-avx2", "pre-default")
#: The settings of ``cost`` (folders ``cost-SETTING-ROUND``).
COST_SETTINGS = ("native", "avx2", "default", "deterministic")
#: The method whose cost ``cost`` measures (the dearest).
COST_METHOD = METHODS[-1]
#: Per setting, the environment variables its runs set on top of this process's environment; the
#: ``deterministic`` setting sets none and runs :func:`deterministic_entry` instead of ``python -m dpp``.
SETTINGS: dict[str, dict[str, str]] = {
    "native": {},
    "avx2": {"ATEN_CPU_CAPABILITY": "avx2", "MKL_CBWR": "AVX2"},
    "default": {"ATEN_CPU_CAPABILITY": "default"},
    "deterministic": {},
}
#: The niceness increment of every run (``nice -n 10``): the measurement shares its machine.
NICENESS = 10
#: The first argument of ``python -m dpp.studies.cross_capability`` that runs :func:`deterministic_entry`.
DETERMINISTIC_ENTRY = "--deterministic-entry"
_PROBLEM, _SEED, _EPISODES, _COST_EPISODES = "drl-22", 0, 400, 60


@dataclass(frozen=True)
class Condition:
    """One run of the measurement: one ``python -m dpp experiment`` into ``OUT/NAME``.

    Attributes
    ----------
    name : str
        The folder under ``OUT`` (and ``OUT/NAME.json``, the run's ``--json`` summary).
    setting : str
        A key of :data:`SETTINGS`: the environment variables, or the deterministic entry point.
    experiment : tuple of str
        The options of ``python -m dpp experiment`` (``--out OUT/NAME`` included).
    kind : str
        ``"pretrain"`` (the pretrained observer's weight hash is printed after the run) or ``"run"``
        (its wall seconds).
    """

    name: str
    setting: str
    experiment: tuple[str, ...]
    kind: str = "run"

    @property
    def env(self) -> dict[str, str]:
        """The environment variables the run sets (on top of this process's)."""
        return dict(SETTINGS[self.setting])

    def argv(self, python: str) -> list[str]:
        """The command: niced, ``python -m dpp experiment ...`` or the deterministic entry point."""
        entry = (["-m", "dpp.studies.cross_capability", DETERMINISTIC_ENTRY]
                 if self.setting == "deterministic" else ["-m", "dpp"])
        return ["nice", "-n", str(NICENESS), python, *entry, "experiment", *self.experiment]

    def command_line(self, out: str | os.PathLike, python: str) -> str:
        """The command as one shell line: its variables, the command, ``> OUT/NAME.json``."""
        env = [f"{k}={shlex.quote(v)}" for k, v in self.env.items()]
        return " ".join(env + [shlex.join(self.argv(python)), ">", shlex.quote(str(Path(out) / f"{self.name}.json"))])


def _experiment(out: Path, name: str, methods: str, episodes: int, observers: str | None) -> tuple[str, ...]:
    """The options of ``python -m dpp experiment`` of one condition (those of the former shell scripts)."""
    return ("--suite", "drl-49", "--problems", _PROBLEM, "--methods", methods, "--seeds", "1",
            "--episodes", str(episodes), "--workers", "0", "--quiet", "--json",
            *(("--observers-from", str(observers)) if observers is not None else ()), "--out", str(out / name))


def _observers(out: Path, observers: str | os.PathLike | None) -> str:
    return str(out / "pre") if observers is None else str(observers)


def pretrain_conditions(out: str | os.PathLike) -> list[Condition]:
    """The pretrainings: ``pre`` (own capability, one AM episode), ``pre-avx2``, ``pre-default`` (AM's 400).

    Parameters
    ----------
    out : path
        The measurement folder ``OUT``.

    Returns
    -------
    list of Condition
        In the order they run.
    """
    out = Path(out)
    return [Condition(name, setting, _experiment(out, name, "am", episodes, None), "pretrain")
            for name, episodes, setting in (("pre", 1, "native"), ("pre-avx2", _EPISODES, "avx2"),
                                            ("pre-default", _EPISODES, "default"))]


def measure_conditions(out: str | os.PathLike, observers: str | os.PathLike | None = None) -> list[Condition]:
    """The 400-episode runs of :data:`METHODS` against one observer: :data:`CONDITIONS`.

    Parameters
    ----------
    out : path
        The measurement folder ``OUT``.
    observers : path, optional
        What ``--observers-from`` reads (default ``OUT/pre``, made by :func:`pretrain_conditions`).

    Returns
    -------
    list of Condition
        ``a1``, ``a2`` (own capability), ``avx2``, ``default``, ``deterministic``.
    """
    out = Path(out)
    settings = {"a1": "native", "a2": "native", "avx2": "avx2", "default": "default", "deterministic": "deterministic"}
    return [Condition(name, settings[name], _experiment(out, name, ",".join(METHODS), _EPISODES,
                                                        _observers(out, observers))) for name in CONDITIONS]


def cost_conditions(out: str | os.PathLike, observers: str | os.PathLike | None = None,
                    rounds: int = 2) -> list[Condition]:
    """The cost benchmark: DeMP for 60 episodes per setting of :data:`COST_SETTINGS`, interleaved.

    Parameters
    ----------
    out : path
        The measurement folder ``OUT``.
    observers : path, optional
        What ``--observers-from`` reads (default ``OUT/pre``).
    rounds : int
        How many times the settings run, one after the other (2).

    Returns
    -------
    list of Condition
        ``cost-SETTING-ROUND``, round by round.
    """
    out = Path(out)
    return [Condition(f"cost-{s}-{r}", s, _experiment(out, f"cost-{s}-{r}", COST_METHOD, _COST_EPISODES,
                                                      _observers(out, observers)))
            for r in range(1, rounds + 1) for s in COST_SETTINGS]


def _pretrained(folder: Path) -> str:
    """The weight hash and pretraining CPU seconds of each observer of an experiment folder."""
    observers = json.loads((folder / "index.json").read_text())["observers"]
    return " ".join(f"{v['observer_weights_sha256']} cpu_s {v['cpu_s']:.1f}" for v in observers.values())


def run_conditions(conditions: Sequence[Condition], out: str | os.PathLike, python: str | None = None,
                   dry_run: bool = False, log=print) -> int:
    """Run each condition not done before, one at a time, each in a process of its own.

    Parameters
    ----------
    conditions : sequence of Condition
        What to run, in order.
    out : path
        The measurement folder ``OUT`` (made if missing).
    python : str, optional
        The interpreter of the runs (default :data:`sys.executable`).
    dry_run : bool
        Print each command line (:meth:`Condition.command_line`) instead of running it.
    log : callable
        Where the lines go (``print``).

    Returns
    -------
    int
        0, or the exit status of the first run that failed (the later ones are not run).
    """
    out = Path(out)
    python = python or sys.executable
    if not dry_run:
        out.mkdir(parents=True, exist_ok=True)
    for cond in conditions:
        if (out / cond.name / "summary.json").is_file():  # the resume rule: a finished condition is skipped
            log(f"{cond.name}: done before")
            continue
        if dry_run:
            log(cond.command_line(out, python))
            continue
        t0 = time.monotonic()
        with open(out / f"{cond.name}.json", "w") as fh:
            rc = subprocess.run(cond.argv(python), env={**os.environ, **cond.env}, stdout=fh).returncode
        if rc:
            print(f"error: {cond.name}: the run exited with status {rc} (command: {cond.command_line(out, python)}); "
                  f"fix it and run again: the conditions finished before are skipped", file=sys.stderr)
            return rc
        log(f"{cond.name}: {_pretrained(out / cond.name)}" if cond.kind == "pretrain"
            else f"{cond.name}: {int(time.monotonic() - t0)} s wall")
    return 0


def deterministic_entry(argv: Sequence[str]) -> int:
    """``python -m dpp ARGV`` in this process with ``torch.use_deterministic_algorithms(True)`` set first.

    Run as ``python -m dpp.studies.cross_capability --deterministic-entry experiment ...`` with
    ``--workers 0``, so that the runs are in this process (does the switch change anything, or cost
    anything, on CPU?).

    Parameters
    ----------
    argv : sequence of str
        The arguments of ``python -m dpp``.

    Returns
    -------
    int
        Its exit status.
    """
    import torch

    torch.use_deterministic_algorithms(True)
    from dpp.cli import main as dpp_main

    return dpp_main(list(argv))


# -- summarize -----------------------------------------------------------------------------------------
def _plain(record) -> dict:
    d = record.to_dict()
    d.pop("timings")  # wall-clock times: never equal
    return d


def _window_keys(windows) -> list[str]:
    return [f"p_true_{a}-{b}" for a, b in windows]


def run_columns(windows=WINDOWS) -> list[str]:
    """The columns of ``runs.csv`` (and the keys of each run of ``summary.json``), in order.

    Parameters
    ----------
    windows : sequence of (int, int)
        The episode windows (first, last; 1-based, inclusive).

    Returns
    -------
    list of str
    """
    return (["condition", "method", "torch_cpu_capability", "ATEN_CPU_CAPABILITY", "MKL_CBWR", "cpu_generation",
             "torch", "observer_weights_sha256"] + _window_keys(windows)
            + ["p_true_all", "cost_ratio", "records_sha256", "cpu_s", "wall_s", "bit_identical_to_a1",
               "first_differing_episode", "first_differing_path", "dp_true_episode1_vs_a1", "max_abs_dp_true_vs_a1"])


def summarize(out: str | os.PathLike, methods: Sequence[str] = METHODS, episodes: int = _EPISODES,
              windows=WINDOWS) -> dict:
    """The summary of a measurement folder (what ``summary.json`` holds).

    Parameters
    ----------
    out : path
        The folder ``OUT`` of ``measure`` (and of ``pretrain`` and ``cost``: their parts are read where
        their folders are there).
    methods : sequence of str
        The methods of the conditions (:data:`METHODS`).
    episodes : int
        A run with fewer records is not finished and is left out (400).
    windows : sequence of (int, int)
        The windows of P(G*|ζ) (:data:`WINDOWS`), within ``episodes``.

    Returns
    -------
    dict
        ``problem``, ``seed``, ``episodes``, ``methods``, ``runs`` (one dict per run, keys
        :func:`run_columns`), ``spread_across_capabilities`` (per method, max - min over the runs of
        :data:`CAPABILITIES` of each window mean, ``p_true_all`` and ``cost_ratio``),
        ``cost_of_the_400_episode_runs`` (per method and condition the CPU seconds, and their ratio to
        ``a1``'s), ``cost_benchmark`` (the runs of ``cost`` per setting, their mean CPU seconds and its
        ratio to the native setting's) and ``pretrainings`` (per folder of ``pretrain`` the observer's
        hashes, capability, environment variables, pretraining CPU seconds, and AM's windows where it
        ran ``episodes``).

    Raises
    ------
    DPPError
        No finished run, no finished ``a1`` run of a method that another condition finished (the
        comparisons are against it), a window outside ``1..episodes``, or a pretraining folder that
        does not hold exactly one pretrained observer.
    """
    from dpp.game.experiment import RunSpec, run_file
    from dpp.game.protocol import read_records

    out = Path(out)
    methods, windows = tuple(methods), tuple((int(a), int(b)) for a, b in windows)
    bad = [(a, b) for a, b in windows if not 1 <= a <= b <= episodes]
    if bad:
        raise DPPError(f"windows {bad} are not within episodes 1..{episodes}; give FIRST-LAST with "
                       f"1 <= FIRST <= LAST <= --episodes")
    rows, records = [], {}
    for cond in CONDITIONS:
        if not (out / cond / "index.json").is_file():
            continue
        index = json.loads((out / cond / "index.json").read_text())["runs"]
        for method in methods:
            spec = RunSpec(_PROBLEM, method, _SEED)
            path = run_file(out / cond, spec)
            if not path.is_file():
                continue
            header, recs = read_records(path)
            if len(recs) < episodes:
                continue
            records[cond, method] = recs
            p = np.array([r.p_true for r in recs])
            env = header["environment"]
            plain = [_plain(r) for r in recs]
            rows.append({
                "condition": cond, "method": method,
                "torch_cpu_capability": env["torch_cpu_capability"],
                "ATEN_CPU_CAPABILITY": env["env"].get("ATEN_CPU_CAPABILITY", ""), "MKL_CBWR": env["env"].get("MKL_CBWR", ""),
                "cpu_generation": env.get("cpu_generation"), "torch": env["torch"],
                # a cost-based observer has no weights: the key is absent from its header (empty here)
                "observer_weights_sha256": header.get("observer_weights_sha256", ""),
                **{f"p_true_{a}-{b}": float(p[a - 1:b].mean()) for a, b in windows},
                "p_true_all": float(p.mean()),
                "cost_ratio": float(np.mean([r.cost_ratio for r in recs])),
                "records_sha256": hashlib.sha256(json.dumps(plain, sort_keys=True).encode()).hexdigest(),
                "cpu_s": index[spec.run_id]["cpu_s"], "wall_s": index[spec.run_id]["wall_s"],
            })
    if not rows:
        raise DPPError(f"{out} holds no finished run ({episodes} episodes) of {', '.join(methods)} in any of "
                       f"{', '.join(CONDITIONS)}; run python -m dpp study cross_capability measure {out} first")
    for row in rows:  # against the first run under the machine's own capability
        base = records.get(("a1", row["method"]))
        if base is None:
            raise DPPError(f"{out / 'a1'} has no finished run of {row['method']}: every run is compared with a1's; "
                           f"run python -m dpp study cross_capability measure {out}")
        mine = records[row["condition"], row["method"]]
        diff = [i for i, (x, y) in enumerate(zip(base, mine)) if _plain(x) != _plain(y)]
        same_path = [i for i, (x, y) in enumerate(zip(base, mine)) if not np.array_equal(x.trajectory.cells, y.trajectory.cells)]
        row["bit_identical_to_a1"] = not diff
        row["first_differing_episode"] = diff[0] + 1 if diff else ""
        row["first_differing_path"] = same_path[0] + 1 if same_path else ""
        row["dp_true_episode1_vs_a1"] = float(abs(base[0].p_true - mine[0].p_true))  # the pretrained weights' forward
        row["max_abs_dp_true_vs_a1"] = float(max(abs(x.p_true - y.p_true) for x, y in zip(base, mine)))
    keys = _window_keys(windows) + ["p_true_all", "cost_ratio"]
    spread = {}
    for method in methods:
        sel = [r for r in rows if r["method"] == method and r["condition"] in CAPABILITIES]
        if len(sel) >= 2:
            spread[method] = {k: max(r[k] for r in sel) - min(r[k] for r in sel) for k in keys}
            spread[method]["runs"] = [r["condition"] for r in sel]
    cost = {}
    for method in methods:
        base = next((r for r in rows if r["condition"] == "a1" and r["method"] == method), None)
        if base:
            cost[method] = {r["condition"]: {"cpu_s": r["cpu_s"], "cpu_vs_a1": r["cpu_s"] / base["cpu_s"]}
                            for r in rows if r["method"] == method}
    bench: dict[str, list] = {}
    for setting in COST_SETTINGS:
        for d in sorted(out.glob(f"cost-{setting}-*/index.json")):
            ((run,),) = [json.loads(d.read_text())["runs"].values()]
            header, _ = read_records(run_file(d.parent, RunSpec(_PROBLEM, COST_METHOD, _SEED)))
            bench.setdefault(setting, []).append({"folder": d.parent.name, "cpu_s": run["cpu_s"], "wall_s": run["wall_s"],
                                                  "torch_cpu_capability": header["environment"]["torch_cpu_capability"]})
    base_cpu = np.mean([r["cpu_s"] for r in bench.get("native", [])]) if bench.get("native") else None
    cost_bench = {k: {"runs": v, "mean_cpu_s": float(np.mean([r["cpu_s"] for r in v])),
                      "cpu_vs_native": float(np.mean([r["cpu_s"] for r in v]) / base_cpu) if base_cpu else None}
                  for k, v in bench.items()}
    pretrainings = {}
    for name in PRETRAININGS:
        if not (out / name / "index.json").is_file():
            continue
        index = json.loads((out / name / "index.json").read_text())
        if len(index["observers"]) != 1:
            raise DPPError(f"{out / name / 'index.json'} names {len(index['observers'])} pretrained observers, not "
                           f"one: not a folder of python -m dpp study cross_capability pretrain; move it away")
        ((key, obs),) = index["observers"].items()
        header, recs = read_records(run_file(out / name, RunSpec(_PROBLEM, "am", _SEED)))
        entry = {"observer_hash": key, "observer_weights_sha256": obs["observer_weights_sha256"],
                 "torch_cpu_capability": header["environment"]["torch_cpu_capability"],
                 "env": header["environment"]["env"], "pretraining_cpu_s": obs["cpu_s"]}
        if len(recs) >= episodes:
            p = np.array([r.p_true for r in recs])
            entry["am"] = {**{f"p_true_{a}-{b}": float(p[a - 1:b].mean()) for a, b in windows},
                           "cost_ratio": float(np.mean([r.cost_ratio for r in recs]))}
        pretrainings[name] = entry
    # the key keeps its name whatever --episodes (the format of the committed summary.json)
    return {"problem": _PROBLEM, "seed": _SEED, "episodes": episodes, "methods": list(methods), "runs": rows,
            "spread_across_capabilities": spread, "cost_of_the_400_episode_runs": cost,
            "cost_benchmark": {"what": "DeMP (adaptive) 60 episodes per run, settings interleaved, 2 rounds",
                               "settings": cost_bench},
            "pretrainings": pretrainings}


def _print_summary(summary: dict, windows) -> None:
    """The summary on stdout: the cost benchmark, the pretrainings, one line per run, the spread."""
    cost_bench = summary["cost_benchmark"]["settings"]
    print(json.dumps({k: (round(v["mean_cpu_s"], 1), v["cpu_vs_native"]) for k, v in cost_bench.items()}))
    print(json.dumps(summary["pretrainings"], indent=1))
    keys = _window_keys(windows) + ["p_true_all", "cost_ratio"]
    w = csv.writer(sys.stdout, lineterminator="\n")
    cols = ["condition", "method", "torch_cpu_capability"] + keys + ["bit_identical_to_a1", "first_differing_episode",
                                                                     "first_differing_path", "dp_true_episode1_vs_a1",
                                                                     "max_abs_dp_true_vs_a1", "cpu_s"]
    w.writerow(cols)
    for r in summary["runs"]:
        w.writerow([f"{r[c]:.5f}" if isinstance(r[c], float) else r[c] for c in cols])
    print(json.dumps(summary["spread_across_capabilities"], indent=1))


def _write(summary: dict, folder: Path, windows) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / "runs.csv", "w", newline="") as fh:
        cw = csv.DictWriter(fh, fieldnames=run_columns(windows), lineterminator="\n")
        cw.writeheader()
        cw.writerows(summary["runs"])
    (folder / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")


def _parse_windows(text: str) -> tuple[tuple[int, int], ...]:
    try:
        return tuple((int(a), int(b)) for a, b in (w.split("-") for w in text.split(",")))
    except ValueError:
        raise DPPError(f"bad --windows {text!r}: give FIRST-LAST episode windows, comma-separated, e.g. 1-50,351-400")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m dpp study cross_capability", description=__doc__.split("\n", 1)[0],
                                 epilog=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="what", required=True)
    for what, text in (("pretrain", "pretrain the observer under each capability (OUT/pre, pre-avx2, pre-default)"),
                       ("measure", "the three methods, 400 episodes, against one observer under each condition"),
                       ("cost", "DeMP, 60 episodes per setting, interleaved, two rounds (OUT/cost-SETTING-ROUND)")):
        p = sub.add_parser(what, help=text)
        p.add_argument("out", nargs="?", default="out/repro", metavar="OUT", help="the measurement folder")
        if what != "pretrain":
            p.add_argument("--observers", metavar="PATH",
                           help="the observer to rerun against (--observers-from: a folder or bundle; default OUT/pre)")
        p.add_argument("--python", default=sys.executable, help="the interpreter of the runs (default: this one)")
        p.add_argument("--dry-run", action="store_true", help="print the commands and their variables, run nothing")
    s = sub.add_parser("summarize", help="summarise OUT's runs; --write DIR writes runs.csv and summary.json")
    s.add_argument("out", nargs="?", default="out/repro", metavar="OUT", help="the measurement folder")
    s.add_argument("--write", metavar="DIR", help="write runs.csv and summary.json there")
    s.add_argument("--methods", default=",".join(METHODS), help="the methods of the conditions, comma-separated")
    s.add_argument("--episodes", type=int, default=_EPISODES, help="a run with fewer records is left out")
    s.add_argument("--windows", default=",".join(f"{a}-{b}" for a, b in WINDOWS),
                   help="the windows of P(G*|ζ), FIRST-LAST, comma-separated")
    args = ap.parse_args(argv)
    try:
        if args.what == "summarize":
            windows = _parse_windows(args.windows)
            summary = summarize(args.out, args.methods.split(","), args.episodes, windows)
            _print_summary(summary, windows)
            if args.write:
                _write(summary, Path(args.write), windows)
            return 0
        conditions = {"pretrain": lambda: pretrain_conditions(args.out),
                      "measure": lambda: measure_conditions(args.out, args.observers),
                      "cost": lambda: cost_conditions(args.out, args.observers)}[args.what]()
        return run_conditions(conditions, args.out, args.python, args.dry_run)
    except DPPError as e:  # bad input: one line and exit status 2, as every command
        print(f"error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    if sys.argv[1:2] == [DETERMINISTIC_ENTRY]:
        sys.exit(deterministic_entry(sys.argv[2:]))
    sys.exit(main(sys.argv[1:]))
