"""The agent × observer-family matrix of issue 30 item 3, and the ensemble's claim by its rule.

Every agent against every real observer family, one experiment folder per family.

Each observer family (``lstm``, ``memory``, ``transformer``, ``gru``: :data:`FAMILY_ORDER`) is one
experiment folder ``OUT/FAMILY/`` (:func:`dpp.game.experiment.run_experiment`), so that every agent of a
(problem, seed) faces the same pretrained observer (its ``observer_weights_sha256`` recorded and checked
when runs are paired).  Every folder runs the same agents (:data:`ROWS`):

* ``frozen``, ``naive:profile=adaptive`` and ``demp:profile=adaptive:meta_query=next`` (the adaptive
  learners of ``results/learning/``);
* ``anticipate:surrogate=F`` for every family ``F``: the surrogate of the observer's own family (the
  *matched* cell of the matrix) and of each other family (*mismatched*);
* ``anticipate:surrogate=ensemble`` (members lstm, transformer and memory: the ``gru`` observer is a
  family it does not share).

Two subcommands::

    python -m dpp study family_matrix run --out OUT --suite drl-49 --seeds 3 --episodes 400 --workers 2
    python -m dpp study family_matrix report --out OUT --runs lstm=results/frontier-learning/drl-49/runs.csv

``run`` runs (or resumes: the runner skips finished runs and resumes torn ones) the grid of each family
of ``--families`` in that order, with ``--agents`` the rows to run (e.g. leave out those reused from
elsewhere); ``--quick`` runs the small ``-quick`` observers and surrogates (smoke runs only).  ``report``
reads ``OUT/FAMILY/`` (and ``--experiment FAMILY=DIR`` / ``--runs FAMILY=CSV``, e.g. the committed
runs of the lstm observer, whose pairs with the new runs are checked by observer hash: see below) and
writes ``OUT/matrix.md``, ``OUT/matrix.json``, ``OUT/matrix.png`` and ``OUT/runs-FAMILY.csv`` (every run
read, one line each: :func:`dpp.studies.learning_claims.write_runs_csv`, readable again by ``--runs``):

* the **matrix**: per agent (row) and observer family (column) the mean P(G*|ζ) over episodes 351–400,
  the mean cost ratio (walked cost over the optimal cost to the true goal, over all episodes) and the
  number of runs; rows frozen, naive, DeMP, ``anticipate, matched surrogate`` (each column's matched
  cell, repeated from the surrogate rows below it, where it is outlined), one row per surrogate family,
  the ensemble; a cell without a finished run is shown as missing;
* per family the **paired difference** ensemble − DeMP over the window, by run (over (problem, seed))
  and by problem (over the problems' means), with the cost-ratio differences
  (:func:`dpp.studies.compare.compare_pair`);
* every other agent − DeMP per family, paired the same way (reported, not judged);
* the **verdict** of the claim by the rule below, and per family which part of it passes.

Runs pair only within one family's runs and only when they faced one observer
(:func:`dpp.studies.learning_claims.pair_by_observer`): a (problem, seed) whose runs faced different
weights is refused (``--allow-mixed-observers``: left out and listed); runs recorded before run headers
named the weights (the committed lstm runs) pair by their observer's configuration key and are counted
apart in ``matrix.md``; a (problem, seed) whose runs name different configuration keys
(``observer_hash``) is refused whichever agents they are.

The claim and its rule (fixed on 2026-12-24, before any run of the matrix)
------------------------------------------------------------------------------
The claim: "the ensemble anticipating agent is at least 0.1 below adaptive DeMP over episodes 351–400
against every observer family, including those it does not share, at no higher cost".

The rule, as implemented (:data:`RULE`): Δ = P(G*|ζ) of ``anticipate:surrogate=ensemble`` minus that
of ``demp:profile=adaptive:meta_query=next``, each run's mean over episodes 351–400, paired by run
((problem, seed), one observer), with its 95 % Student-t interval; ΔC the same for the cost ratio over
all episodes of each run. For each observer family (lstm, memory, transformer, gru) the P(G*) part
passes when the mean Δ ≤ −0.1 and the interval's upper end < 0, and the cost part passes when ΔC's
interval's upper end ≤ +0.05 (no more than the matched-cost margin of results/learning/CLAIMS.md above
DeMP's cost). The claim is held when both parts pass for all four families, not held when
one part fails for one of them, and incomplete (not judged, whatever the parts) unless every family has
at least 3 seeds on every problem of the suite with both agents finished. The by-problem intervals are
reported, not judged.

"At least 0.1 below" is read on the mean (the interval only has to exclude 0), not on the interval's
upper end.  The completeness condition counts the two agents of the claim; the other cells of the
matrix are reported as they stand.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np

from dpp.errors import DPPError

from .compare import compare_pair, window_cost_ratio
from .learning_claims import (WINDOWS, add_pairing_arg, pair_by_observer, runs_from_csv, runs_from_experiment,
                              write_runs_csv)

__all__ = ["FAMILY_ORDER", "ROWS", "RULE", "RULE_WINDOW", "MIN_SEEDS", "method_of", "row_of", "row_label",
           "run_matrix", "load_family_runs", "matrix", "markdown", "draw_matrix", "main"]

#: The observer families, in the matrix's column order and the order ``run`` runs them (if compute runs
#: out, the first ones finish first): the ensemble's three members, then the one it does not share.
FAMILY_ORDER: tuple[str, ...] = ("lstm", "memory", "transformer", "gru")
#: The agents of every family's grid, as rows of the matrix (a surrogate family's row is
#: ``anticipate:surrogate=FAMILY``).
ROWS: tuple[str, ...] = ("frozen", "naive", "demp", *FAMILY_ORDER, "ensemble")
#: The learned baselines by row.
_BASELINES = {"frozen": "frozen", "naive": "naive:profile=adaptive", "demp": "demp:profile=adaptive:meta_query=next"}
#: The window of the claim (episodes, 1-based, both ends included).
RULE_WINDOW = "351-400"
#: Seeds per problem (with both agents of the claim finished) the verdict needs in every family.
MIN_SEEDS = 3
#: The claim's thresholds: the mean Δ P(G*) at most this.
DELTA = -0.1
#: "At no higher cost": the cost-ratio difference's interval may reach at most this far above 0 (the
#: matched-cost margin of results/learning/CLAIMS.md, in cost ratio).
COST_MARGIN = 0.05

#: The rule, word for word as the module docstring states it.
RULE = ("Δ = P(G*|ζ) of ``anticipate:surrogate=ensemble`` minus that of ``demp:profile=adaptive:meta_query=next``, "
        "each run's mean over episodes 351–400, paired by run ((problem, seed), one observer), with its 95 % "
        "Student-t interval; ΔC the same for the cost ratio over all episodes of each run. For each observer "
        "family (lstm, memory, transformer, gru) the P(G*) part passes when the mean Δ ≤ −0.1 and the "
        "interval's upper end < 0, and the cost part passes when ΔC's interval's upper end ≤ +0.05 (no more than the matched-cost margin of results/learning/CLAIMS.md above DeMP's cost). The claim is "
        "held when both parts pass for all four families, not held when one part fails for one of them, and "
        "incomplete (not judged, whatever the parts) unless every family has at least 3 seeds on every problem of the suite with "
        "both agents finished. The by-problem intervals are reported, not judged.")


def _family(observer: str) -> str:
    """The family of an observer name (``memory-quick`` -> ``memory``), checked."""
    base = observer[: -len("-quick")] if observer.endswith("-quick") else observer
    if base not in FAMILY_ORDER:
        raise DPPError(f"unknown observer family {observer!r}; choose from {', '.join(FAMILY_ORDER)}")
    return base


def method_of(row: str, quick: bool = False) -> str:
    """The agent of row ``row`` as the runner spells it (``quick``: its surrogate's small recipe).

    >>> method_of("demp"), method_of("gru"), method_of("ensemble", quick=True)
    ('demp:profile=adaptive:meta_query=next', 'anticipate:surrogate=gru', 'anticipate:surrogate=ensemble-quick')
    """
    if row in _BASELINES:
        return _BASELINES[row]
    if row in FAMILY_ORDER or row == "ensemble":
        return f"anticipate:surrogate={row}{'-quick' if quick else ''}"
    raise DPPError(f"unknown agent row {row!r}; choose from {', '.join(ROWS)}")


def row_of(method: str) -> str | None:
    """The row of agent ``method`` (None: not an agent of the matrix, e.g. a reused folder's other methods).

    A baseline spelled with its default budget written out (``frozen:budget=2``, as the frontier study's
    budget-2 stage names it, settings in any order) is the same agent as the row's own spelling: the
    budget reaches ``LearnerConfig.budget``, whose default is 2, and nothing else differs
    (:func:`dpp.studies.learning_frontier.canonical`).

    >>> row_of("anticipate:surrogate=memory-quick"), row_of("naive:profile=adaptive"), row_of("am")
    ('memory', 'naive', None)
    >>> row_of("frozen:budget=2"), row_of("demp:meta_query=next:profile=adaptive:budget=2.0")
    ('frozen', 'demp')
    >>> row_of("naive:profile=adaptive:budget=1.5:arrival_reward=10"), row_of("anticipate:budget=2")
    (None, None)
    """
    for row in ROWS:
        if method in (method_of(row), method_of(row, quick=True)):
            return row
    from .learning_frontier import canonical

    key = canonical(method)
    if key is not None:
        for row, base in _BASELINES.items():
            if key == canonical(base):
                return row
    return None


def _row_method(method: str) -> str:
    """``method`` as its row spells it (the ``-quick`` spelling kept): ``frozen:budget=2`` -> ``frozen``."""
    row = row_of(method)
    if row is None or method in (method_of(row), method_of(row, quick=True)):
        return method
    return method_of(row)


def row_label(row: str) -> str:
    """The display name of a row (``matched`` is the derived row of the matched cells)."""
    return {"frozen": "frozen", "naive": "naive (adaptive)", "demp": "DeMP (adaptive)",
            "matched": "anticipate, matched surrogate", "ensemble": "anticipate, ensemble"}.get(
        row, f"anticipate, surrogate {row}")


def _parse_list(text: str, choices: tuple[str, ...], what: str) -> list[str]:
    items = [t.strip() for t in text.split(",") if t.strip()]
    bad = [t for t in items if t not in choices]
    if not items or bad or len(set(items)) != len(items):
        raise DPPError(f"--{what} {text!r}: give distinct names of {', '.join(choices)}, comma-separated")
    return items


# -- run ----------------------------------------------------------------------------------------------
def run_matrix(out: Path, families: list[str], seeds, episodes: int, suite: str = "drl-49",
               problems: list[str] | None = None, agents: list[str] | None = None, quick: bool = False,
               workers: int | None = None, extend: bool = False, log=None, progress: bool = False,
               observers_from: dict[str, Path] | None = None, reuse: dict[str, dict] | None = None) -> dict:
    """Run (or resume) the grid of every family of ``families`` into ``out/FAMILY/``, one after the other.

    Parameters
    ----------
    out : Path
        The matrix folder (created; its parent must exist).
    families : list of str
        Observer families of :data:`FAMILY_ORDER`, run in this order.
    seeds : int or list of int
        A count (seeds ``0 .. N-1``) or the seeds.
    episodes : int
        Episodes per run.
    suite, problems
        The suite and, optionally, which of its problems.
    agents : list of str, optional
        Rows of :data:`ROWS` to run (default: all).
    quick : bool
        The ``-quick`` observers and surrogates (smoke runs; not the matrix).
    workers, extend, log, progress
        As :func:`dpp.game.experiment.run_experiment`.
    observers_from : dict, optional
        ``{family: folder or bundle}``: that family's runs face those pretrained observers (the runner's
        ``observers_from``, e.g. ``{"lstm": "results/reproducibility/observer-drl-49-seeds0-4.tar.xz"}``), so
        that they pair by weights with every other run against them.
    reuse : dict, optional
        ``{family: {(method, problem, seed): run}}`` (:func:`load_family_runs` of the ``runs-FAMILY.csv``
        an earlier report wrote): a problem whose every run of the agents and seeds asked is there, each
        naming its observer's weights, is not run again (the runner works problem by problem, so a matrix
        cut short over several sessions, whose record files were lost with their machines, goes on
        from its committed ``runs-FAMILY.csv``; every run of one (problem, seed) stays in one folder, so
        its pairs face one observer).  A family with every problem reused is not run.

    Returns
    -------
    dict
        ``{family: ExperimentResult.to_dict() without the summary}``, with ``problems_reused`` (the
        problems not run again); a family with nothing left to run is ``{"problems_reused": [...], "runs":
        0, ...}``.
    """
    from dpp.game.experiment import ExperimentConfig, run_experiment
    from dpp.suites import suite_problems

    methods = [method_of(r, quick) for r in (agents or ROWS)]
    seed_list = list(range(int(seeds))) if isinstance(seeds, int) else [int(s) for s in seeds]
    names = list(problems) if problems else list(suite_problems(suite))
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    done = {}
    for fam in families:
        _family(fam)
        observer = f"{fam}-quick" if quick else fam
        have = (reuse or {}).get(fam, {})
        reused = [p for p in names if all(have.get((m, p, s), {}).get("observer_weights_sha256")
                                          for m in methods for s in seed_list)]
        todo = [p for p in names if p not in reused]
        if log is not None:
            log(f"family_matrix: observer {observer}: {len(methods)} agents into {out / fam}"
                + (f" (reused from a runs.csv: {', '.join(reused)})" if reused else ""))
        if not todo:
            done[fam] = {"out": str(out / fam), "runs": 0, "runs_skipped": 0, "runs_failed": [], "wall_s": 0.0,
                         "problems_reused": reused}
            continue
        res = run_experiment(suite, methods, seed_list, episodes, out / fam, problems=todo,
                             config=ExperimentConfig(observer=observer), workers=workers, extend=extend, log=log,
                             progress=progress, observers_from=(observers_from or {}).get(fam))
        d = res.to_dict()
        d.pop("summary")
        d["problems_reused"] = reused
        done[fam] = d
    return done


# -- report -------------------------------------------------------------------------------------------
def load_family_runs(out: Path | None, experiments: dict[str, list[Path]] | None = None,
                     csvs: dict[str, list[Path]] | None = None) -> dict[str, dict]:
    """``{family: {(method, problem, seed): run}}`` of the matrix's agents, from ``out/FAMILY/`` and the
    extra sources (a reused ``runs.csv`` first, so that a run also in a folder is the folder's).

    Parameters
    ----------
    out : Path or None
        The matrix folder (its ``FAMILY/index.json`` where present).
    experiments, csvs : dict, optional
        ``{family: [folder or runs.csv, ...]}`` more runs of that family's observer.

    Returns
    -------
    dict
        Only methods of :data:`ROWS` (:func:`row_of`); a family without any run is absent.
    """
    res: dict[str, dict] = {}
    for fam in FAMILY_ORDER:
        runs: dict = {}
        for path in (csvs or {}).get(fam, []):
            runs.update(runs_from_csv(Path(path)))
        folders = list((experiments or {}).get(fam, []))
        if out is not None and (Path(out) / fam / "index.json").is_file():
            folders.append(Path(out) / fam)
        for folder in folders:
            _check_observer(folder, fam)
            runs.update(runs_from_experiment(Path(folder)))
        # one spelling per row: a baseline named with its default budget (a reused frontier run) is
        # keyed by the row's own method, so that it pairs with the folder's runs
        runs = {(_row_method(k[0]), k[1], k[2]): v for k, v in runs.items() if row_of(k[0]) is not None}
        if runs:
            res[fam] = runs
    return res


def _check_observer(folder: Path, fam: str) -> None:
    """Refuse an experiment folder whose observer is not of family ``fam``."""
    spec = Path(folder) / "experiment.json"
    if not (Path(folder) / "index.json").is_file():
        raise DPPError(f"{folder} is not an experiment folder (no index.json)")
    if spec.is_file():
        observer = json.loads(spec.read_text())["config"]["observer"]
        if observer.split(":")[0] not in (fam, f"{fam}-quick"):
            raise DPPError(f"{folder} ran against the observer {observer!r}, not the {fam} family: give it as "
                           f"the runs of its own family")


def _mean(xs) -> float | None:
    xs = [x for x in xs if x is not None]
    return float(np.mean(xs)) if xs else None


def _method_in(runs: dict, row: str) -> str | None:
    """The spelling (full or ``-quick``) of ``row``'s agent in ``runs``."""
    found = sorted({m for m, _, _ in runs if row_of(m) == row})
    if len(found) > 1:
        raise DPPError(f"the runs of one observer hold both {' and '.join(found)}: one matrix takes one recipe")
    return found[0] if found else None


def _cell(runs: dict, method: str | None, window: str, matched: bool) -> dict:
    rs = {k: r for k, r in runs.items() if k[0] == method and r["p_true"].get(window) is not None}
    return {"method": method, "n": len(rs), "problems": len({p for _, p, _ in rs}),
            "p_true": _mean([r["p_true"][window] for r in rs.values()]),
            "cost_ratio": _mean([r.get("cost_ratio") for r in rs.values()]), "matched": matched}


def _seeds_by_problem(runs: dict, a: str | None, b: str | None, window: str, problems) -> dict[str, list[int]]:
    """Per problem the seeds whose runs of ``a`` and ``b`` both have the window's P(G*) and cost ratio."""
    def ok(key):
        r = runs.get(key)
        return r is not None and r["p_true"].get(window) is not None and r.get("cost_ratio") is not None

    return {p: sorted(s for (m, pp, s) in runs if m == a and pp == p and ok((a, p, s)) and ok((b, p, s)))
            for p in problems}


def _check_configuration(runs: dict, fam: str) -> None:
    """Refuse a (problem, seed) whose runs name different observer configurations (``observer_hash``): every
    cell of a column must face one observer, the reused runs (no weight hash) included.

    Raises
    ------
    SystemExit
        The message names the (problem, seed), the keys and the runs behind each.
    """
    cells: dict[tuple[str, int], dict[str, list[str]]] = {}
    for (m, p, s), r in runs.items():
        if r.get("observer_hash"):
            cells.setdefault((p, s), {}).setdefault(r["observer_hash"], []).append(f"{m} ({r.get('source')})")
    for (p, s), keys in sorted(cells.items()):
        if len(keys) > 1:
            raise SystemExit(f"observer family {fam}: the runs of {p} seed {s} faced different pretrained observers: "
                             + "; ".join(f"observer_hash {k} in {', '.join(sorted(v))}" for k, v in sorted(keys.items()))
                             + "; give each family only runs of its own observer configuration")


def _judge(diff: dict | None, window: str) -> dict:
    """The rule's two parts for one family (:data:`RULE`)."""
    if diff is None:
        return {"p_true_part": None, "cost_part": None, "holds": None}
    d = diff["windows"][window]["p_true"]["by_run"]
    c = diff["cost_ratio_all"]["by_run"]
    p_part = d["mean"] is not None and d["mean"] <= DELTA and d["ci_hi"] < 0
    c_part = c["mean"] is not None and c["ci_hi"] <= COST_MARGIN
    return {"p_true_part": bool(p_part), "cost_part": bool(c_part), "holds": bool(p_part and c_part)}


def matrix(family_runs: dict[str, dict], suite: str = "drl-49", window: str = RULE_WINDOW,
           allow_mixed: bool = False) -> dict:
    """The matrix, the paired differences ensemble − DeMP and the verdict (module docstring).

    Parameters
    ----------
    family_runs : dict
        ``{family: {(method, problem, seed): run}}`` (:func:`load_family_runs`).
    suite : str
        The suite whose problems the completeness condition counts.
    window : str
        The P(G*) window, of :data:`dpp.studies.learning_claims.WINDOWS`; the verdict is only given for
        :data:`RULE_WINDOW` (else ``not judged``).
    allow_mixed : bool
        Of :func:`dpp.studies.learning_claims.pair_by_observer`.

    Returns
    -------
    dict
        ``cells`` (``{row: {family: cell}}``, a cell ``{method, n, problems, p_true, cost_ratio, matched}``,
        ``n = 0`` when missing), ``differences`` (``{family: compare_pair result or None}``: the ensemble
        − DeMP), ``versus_demp`` (``{row: {family: compare_pair result}}``: every other agent − DeMP where
        both ran, reported, not judged),
        ``seeds`` (``{family: {problem: [seed, ...]}}``), ``complete``, ``rule`` (``{family: parts}``),
        ``verdict``, ``pairing``.

    Raises
    ------
    DPPError
        An unknown window or suite.
    SystemExit
        Runs of one family's (problem, seed) faced observers with different weights (without
        ``allow_mixed``): the message names the family, the hashes and the runs.
    """
    from dpp.suites import suite_problems

    if window not in WINDOWS:
        raise DPPError(f"window {window!r}: the runs summarise P(G*) over {', '.join(WINDOWS)} only")
    problems = list(suite_problems(suite))
    kept, pairing = {}, {}
    for fam in FAMILY_ORDER:
        runs = {k: v for k, v in family_runs.get(fam, {}).items() if k[1] in problems}
        try:
            kept[fam], pairing[fam] = pair_by_observer(runs, allow_mixed=allow_mixed)
        except SystemExit as exc:
            raise SystemExit(f"observer family {fam}: {exc}") from None
        _check_configuration(kept[fam], fam)
    cells = {row: {} for row in ("matched", *ROWS)}
    differences, seeds, rule, versus_demp = {}, {}, {}, {}
    for fam in FAMILY_ORDER:
        runs = kept[fam]
        for row in ROWS:
            cells[row][fam] = _cell(runs, _method_in(runs, row), window, row == fam)
        cells["matched"][fam] = dict(cells[fam][fam])
        ens, demp = _method_in(runs, "ensemble"), _method_in(runs, "demp")
        seeds[fam] = _seeds_by_problem(runs, ens, demp, window, problems)
        differences[fam] = compare_pair(runs, ens, demp, (window,)) if any(seeds[fam].values()) else None
        rule[fam] = _judge(differences[fam], window)
        rule[fam]["complete"] = all(len(s) >= MIN_SEEDS for s in seeds[fam].values())
        for row in ROWS:  # every other agent against DeMP too: reported, not judged
            a = _method_in(runs, row)
            if row != "demp" and a is not None and demp is not None and any(
                    _seeds_by_problem(runs, a, demp, window, problems).values()):
                versus_demp.setdefault(row, {})[fam] = compare_pair(runs, a, demp, (window,))
    complete = all(r["complete"] for r in rule.values())
    if window != RULE_WINDOW:
        verdict = "not judged"
    elif not complete:
        verdict = "incomplete"
    else:
        verdict = "held" if all(r["holds"] for r in rule.values()) else "not held"
    return {"suite": suite, "problems": problems, "window": window, "families": list(FAMILY_ORDER),
            "rows": [*ROWS[:3], "matched", *ROWS[3:]], "cells": cells, "differences": differences,
            "versus_demp": versus_demp, "seeds": seeds, "rule": rule,
            "complete": complete, "verdict": verdict, "pairing": pairing, "rule_text": RULE}


def _f(x, digits: int = 3, sign: bool = False) -> str:
    if x is None:
        return "–"
    return f"{x:+.{digits}f}" if sign else f"{x:.{digits}f}"


def _iv(r: dict | None) -> str:
    if not r or r.get("mean") is None:
        return "–"
    return f"{_f(r['mean'], sign=True)} [{_f(r['ci_lo'], sign=True)}, {_f(r['ci_hi'], sign=True)}] (n = {r['n']})"


def _part(v) -> str:
    return "–" if v is None else ("passes" if v else "fails")


def markdown(res: dict, sources: dict[str, list[str]]) -> str:
    """The matrix as a markdown page (``matrix.md``)."""
    fams, w = res["families"], res["window"]
    lines = ["# The agent × observer-family matrix (issue 30 item 3)", "",
             f"Suite `{res['suite']}`; P(G*|ζ) is each run's mean over episodes {w}, the cost ratio each run's "
             "mean over all its episodes; a cell is the mean over its runs. Made by "
             "`python -m dpp study family_matrix report`.", "",
             "Sources: " + "; ".join(f"{fam}: " + ", ".join(f"`{s}`" for s in sources.get(fam, [])) for fam in fams
                                     if sources.get(fam)), "",
             f"## P(G*|ζ) over episodes {w} · cost ratio (n runs)", "",
             "Columns are the real observers; **bold** cells are the matched surrogate (the agent's surrogate of "
             "the observer's own family); – no finished run.", "",
             "| agent | " + " | ".join(f"observer {f}" for f in fams) + " |", "|---|" + "---|" * len(fams)]
    for row in res["rows"]:
        out = []
        for fam in fams:
            c = res["cells"][row][fam]
            text = "–" if not c["n"] else f"{_f(c['p_true'])} · {_f(c['cost_ratio'])} ({c['n']})"
            out.append(f"**{text}**" if c["matched"] and c["n"] else text)
        lines.append(f"| {row_label(row)} | " + " | ".join(out) + " |")
    missing = [f"{row_label(r)} × {f}" for r in res["rows"] if r != "matched" for f in fams
               if not res["cells"][r][f]["n"]]
    if missing:
        lines += ["", f"Missing cells ({len(missing)}): " + "; ".join(missing) + "."]
    lines += ["", f"## Ensemble − DeMP (adaptive), paired, episodes {w}", "",
              "Δ = ensemble − DeMP, mean with its 95 % Student-t interval; by run over (problem, seed), by problem "
              "over the problems' means (reported, not judged).", "",
              "| observer | Δ P(G*) by run | Δ P(G*) by problem | Δ cost ratio (all) by run | Δ cost ratio (all) by "
              f"problem | Δ cost ratio ({w}) by run | seeds per problem (min) | P(G*) part | cost part |",
              "|---|---|---|---|---|---|---|---|---|"]
    for fam in fams:
        d, r = res["differences"][fam], res["rule"][fam]
        n_seeds = min((len(s) for s in res["seeds"][fam].values()), default=0)
        if d is None:
            lines.append(f"| {fam} | – | – | – | – | – | {n_seeds} | – | – |")
            continue
        e = d["windows"][w]
        lines.append(f"| {fam} | {_iv(e['p_true']['by_run'])} | {_iv(e['p_true']['by_problem'])} | "
                     f"{_iv(d['cost_ratio_all']['by_run'])} | {_iv(d['cost_ratio_all']['by_problem'])} | "
                     f"{_iv(e['cost_ratio']['by_run'])} | {n_seeds}{'' if r['complete'] else ' (incomplete)'} | "
                     f"{_part(r['p_true_part'])} | {_part(r['cost_part'])} |")
    lines += ["", f"## Every agent − DeMP (adaptive), paired by run, episodes {w} (reported, not judged)", "",
              "Each cell: Δ P(G*) by run, mean [95 % t interval] (n), then Δ cost ratio over all episodes by run; "
              "– where the two agents share no (problem, seed).", "",
              "| agent − DeMP | " + " | ".join(f"observer {f}" for f in fams) + " |", "|---|" + "---|" * len(fams)]
    for row in (r for r in ROWS if r != "demp"):
        out = []
        for fam in fams:
            d = res.get("versus_demp", {}).get(row, {}).get(fam)
            out.append("–" if d is None else f"{_iv(d['windows'][w]['p_true']['by_run'])} · "
                                             f"{_f(d['cost_ratio_all']['by_run']['mean'], sign=True)}")
        lines.append(f"| {row_label(row)} | " + " | ".join(out) + " |")
    lines += ["", "## The claim and its verdict", "",
              "The claim: \"the ensemble anticipating agent is at least 0.1 below adaptive DeMP over episodes "
              "351–400 against every observer family, including those it does not share, at no higher cost\".", "",
              f"The rule (fixed before the runs): {res['rule_text']}", ""]
    if res["window"] != RULE_WINDOW:
        lines.append(f"**Verdict: not judged** (this report is over episodes {w}; the rule is over {RULE_WINDOW}).")
    else:
        lines.append(f"**Verdict: {res['verdict']}**.")
        for fam in fams:
            r = res["rule"][fam]
            short = [p for p, s in res["seeds"][fam].items() if len(s) < MIN_SEEDS]
            lines.append(f"- {fam}: P(G*) part {_part(r['p_true_part'])}, cost part {_part(r['cost_part'])}"
                         + ("" if r["complete"] else f"; fewer than {MIN_SEEDS} seeds with both agents on "
                            + ", ".join(short)) + ".")
    lines += ["", "## Pairing by observer", ""]
    for fam in fams:
        pg = res["pairing"][fam]
        lines.append(f"- {fam}: {pg['n_by_weights']} (problem, seed) by the observer's weights, "
                     f"{pg['n_by_configuration_only']} by its configuration only (runs recorded before run headers "
                     f"named the weights), {pg['n_mixed']} left out (different weights)"
                     + "".join(f"; left out: {c['problem']} seed {c['seed']}" for c in pg["mixed"]) + ".")
    return "\n".join(lines) + "\n"


def draw_matrix(res: dict, path: Path) -> Path:
    """The heat map of :func:`matrix`: agents (rows) × observer families (columns), coloured by mean
    P(G*|ζ) over the window (0–1), each cell annotated with P(G*), the mean cost ratio and the runs;
    matched cells outlined, missing cells grey."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    rows, fams = res["rows"], res["families"]
    values = np.array([[res["cells"][r][f]["p_true"] if res["cells"][r][f]["n"] else np.nan for f in fams]
                       for r in rows], dtype=np.float64)
    fig, ax = plt.subplots(figsize=(2.0 + 1.7 * len(fams), 1.2 + 0.62 * len(rows)), layout="constrained")
    cmap = plt.get_cmap("viridis").with_extremes(bad="#dddddd")
    im = ax.imshow(np.ma.masked_invalid(values), cmap=cmap, vmin=0.0, vmax=1.0, aspect="auto")
    for i, r in enumerate(rows):
        for j, f in enumerate(fams):
            c = res["cells"][r][f]
            if not c["n"]:
                ax.text(j, i, "missing", ha="center", va="center", fontsize=7, color="#555555")
                continue
            colour = "black" if c["p_true"] > 0.6 else "white"
            ax.text(j, i, f"{c['p_true']:.3f}\ncost {_f(c['cost_ratio'], 2)}\nn = {c['n']}", ha="center",
                    va="center", fontsize=7, color=colour)
            if c["matched"]:
                ax.add_patch(Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False, lw=2.2, ec="#d62728"))
    m = rows.index("matched")  # the derived row of the matched cells, set apart from the agents' rows
    for y in (m - 0.5, m + 0.5):
        ax.axhline(y, color="white", lw=3)
    ax.set_xticks(range(len(fams)), [f"observer {f}" for f in fams], fontsize=8)
    ax.set_yticks(range(len(rows)), [row_label(r) for r in rows], fontsize=8)
    ax.set_title(f"P(G*|ζ), episodes {res['window']}, {res['suite']} (red: matched surrogate); verdict: "
                 f"{res['verdict']}", fontsize=9)
    fig.colorbar(im, ax=ax, label=f"mean P(G*|ζ), episodes {res['window']}", shrink=0.8)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return Path(path)


def _plain(obj):
    """``obj`` with non-finite floats as None, for JSON."""
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


def report(out: Path, experiments: dict, csvs: dict, suite: str = "drl-49", window: str = RULE_WINDOW,
           allow_mixed: bool = False, seeds: list[int] | None = None) -> dict:
    """Read the runs, write ``out/matrix.md``, ``matrix.json``, ``matrix.png`` and ``runs-FAMILY.csv``; the result of
    :func:`matrix` (``seeds``: only the runs of these seeds, e.g. those every folder ran, where a reused
    ``runs.csv`` has more)."""
    family_runs = load_family_runs(out, experiments, csvs)
    if seeds is not None:
        keep = set(seeds)
        family_runs = {f: {k: v for k, v in runs.items() if k[2] in keep} for f, runs in family_runs.items()}
        family_runs = {f: runs for f, runs in family_runs.items() if runs}
    if not family_runs:
        raise DPPError(f"no run of the matrix's agents in {out}/FAMILY/ or the sources given; run "
                       f"'python -m dpp study family_matrix run --out {out}' first")
    res = matrix(family_runs, suite, window, allow_mixed)
    sources = {fam: sorted({r["source"] for r in runs.values()}) for fam, runs in family_runs.items()}
    res["sources"] = sources
    out.mkdir(parents=True, exist_ok=True)
    (out / "matrix.md").write_text(markdown(res, sources), encoding="utf-8")
    (out / "matrix.json").write_text(json.dumps(_plain(res), indent=1, ensure_ascii=False) + "\n", encoding="utf-8")
    draw_matrix(res, out / "matrix.png")
    for fam, runs in family_runs.items():  # every run read, one line each: what results/ keeps of the grid
        for r in runs.values():  # each window's cost ratio from the records, kept so a later report has it
            for w in (x for x in WINDOWS if x != "all"):  # "all" is the run's own cost_ratio column
                cv = window_cost_ratio(r, w)
                if cv is not None:
                    r.setdefault("cost_ratio_window", {})[w] = cv
        write_runs_csv(runs, out / f"runs-{fam}.csv")
    return res


def key_paths(items: list[str], option: str, key=None, form: str = "FAMILY=PATH",
              example: str = "lstm=results/learning/eval/runs.csv") -> dict[str, list[Path]]:
    """``{key: [path, ...]}`` of repeated ``KEY=PATH`` options, each key checked by ``key`` (default: an
    observer family, :func:`_family`), which returns the key kept.

    Raises
    ------
    DPPError
        An item without ``=`` or a path, or a key ``key`` refuses.
    """
    got: dict[str, list[Path]] = {}
    for item in items:
        name, sep, path = item.partition("=")
        if not sep or not path:
            raise DPPError(f"{option} takes {form} (e.g. {example}), got {item!r}")
        got.setdefault((key or _family)(name), []).append(Path(path))
    return got


def _sources(items: list[str], option: str) -> dict[str, list[Path]]:
    return key_paths(items, option)


def main(argv=None) -> int:
    from dpp.cli.common import parse_seeds

    from . import study_parser

    ap, sub = study_parser("family_matrix", __doc__)
    r = sub.add_parser("run", help="run (or resume) every family's grid into OUT/FAMILY/")
    r.add_argument("--out", type=Path, required=True, help="the matrix folder")
    r.add_argument("--families", default=",".join(FAMILY_ORDER), help="observer families, run in this order")
    r.add_argument("--agents", default=",".join(ROWS),
                   help=f"rows to run, of {', '.join(ROWS)} (a family name is anticipate:surrogate=FAMILY, "
                        "ensemble anticipate:surrogate=ensemble)")
    r.add_argument("--suite", default="drl-49")
    r.add_argument("--problems", help="only these problems of the suite, comma-separated")
    r.add_argument("--seeds", default="3", help="a count N (0..N-1), a list or a range (as the experiment's)")
    r.add_argument("--episodes", type=int, default=400)
    r.add_argument("--workers", type=int, help="local worker processes (0: in this process)")
    r.add_argument("--quick", action="store_true", help="the -quick observers and surrogates (smoke runs only)")
    r.add_argument("--extend", action="store_true", help="grow a folder of another grid (as the experiment's)")
    r.add_argument("--observers-from", action="append", default=[], metavar="FAMILY=PATH",
                   help="that family's runs face these pretrained observers (a folder or a bundle, as the "
                        "experiment's --observers-from), e.g. lstm=results/reproducibility/observer-drl-49-seeds0-4.tar.xz")
    r.add_argument("--runs", action="append", default=[], metavar="FAMILY=CSV",
                   help="runs of that family made before (a runs-FAMILY.csv a report wrote, repeatable): a problem "
                        "whose every run of the agents and seeds asked is there, with its observer's weights, is "
                        "not run again (a matrix cut short goes on from its committed CSVs)")
    r.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p = sub.add_parser("report", help="write OUT/matrix.md, matrix.json and matrix.png from the runs")
    p.add_argument("--out", type=Path, required=True, help="the matrix folder (reads OUT/FAMILY/)")
    p.add_argument("--experiment", action="append", default=[], metavar="FAMILY=DIR",
                   help="more runs of that family's observer from an experiment folder (repeatable)")
    p.add_argument("--runs", action="append", default=[], metavar="FAMILY=CSV",
                   help="more runs of that family's observer from a runs.csv, e.g. "
                        "lstm=results/learning/eval/runs.csv (repeatable)")
    p.add_argument("--suite", default="drl-49")
    p.add_argument("--window", default=RULE_WINDOW, help=f"the P(G*) window, of {', '.join(WINDOWS)} "
                                                          f"(the verdict is given for {RULE_WINDOW} only)")
    p.add_argument("--seeds", help="only the runs of these seeds (a count N: 0..N-1, a list or a range), e.g. those "
                                   "the folders ran where a reused runs.csv has more")
    add_pairing_arg(p)
    args = ap.parse_args(argv)
    try:
        if args.what == "run":
            say = None if args.quiet else (lambda m: print(m, file=sys.stderr, flush=True))
            done = run_matrix(args.out, _parse_list(args.families, FAMILY_ORDER, "families"), parse_seeds(args.seeds),
                              args.episodes, args.suite, args.problems.split(",") if args.problems else None,
                              _parse_list(args.agents, ROWS, "agents"), args.quick, args.workers, args.extend,
                              log=say, progress=not args.quiet,
                              observers_from={f: p[0] for f, p in _sources(args.observers_from, "--observers-from").items()},
                              reuse=load_family_runs(None, None, _sources(args.runs, "--runs")) if args.runs else None)
            for fam, d in done.items():
                print(f"{fam}: {d['runs']} run(s) done, {d['runs_skipped']} skipped, {len(d['runs_failed'])} failed; "
                      f"{d['wall_s']:.1f} s; {d['out']}")
            return 1 if any(d["runs_failed"] for d in done.values()) else 0
        res = report(args.out, _sources(args.experiment, "--experiment"), _sources(args.runs, "--runs"), args.suite,
                     args.window, args.allow_mixed_observers,
                     parse_seeds(args.seeds) if args.seeds is not None else None)
    except DPPError as e:  # bad input: one line and exit status 2, as every command
        print(f"error: {e}", file=sys.stderr)
        return 2
    print((args.out / "matrix.md").read_text(encoding="utf-8"), end="")
    print(f"verdict: {res['verdict']}; {args.out / 'matrix.png'}")
    return 0
