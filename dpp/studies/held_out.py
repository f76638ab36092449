"""The matrix's best agent and DeMP on two maps no tuning or design step used (issue 30 item 5).

The plan, its maps, its agent rule and its claim's rule were written before the matrix ran:
``results/families/HELD-OUT.md``.  This module implements it in three subcommands::

    python -m dpp study held_out best --matrix results/families/matrix.json
    python -m dpp study held_out run --out OUT --matrix results/families/matrix.json --seeds 3 --episodes 400 --workers 2
    python -m dpp study held_out report --out OUT

``best`` applies the plan's agent rule to a matrix report (``matrix.json`` of
``python -m dpp study family_matrix report``): among the agents other than ``frozen`` and adaptive DeMP
(:data:`CANDIDATES`), those whose mean cost ratio over all episodes is at most DeMP's + 0.05 in every
observer family, the one of the lowest mean over the four families of its P(G*|ζ) over episodes
351–400; if no agent meets the cost condition, the lowest regardless of cost, said so (:func:`best_agent`).

``run`` runs (or resumes) that agent, ``demp:profile=adaptive:meta_query=next`` and their ``frozen``
control on the held-out maps (:data:`MAPS`: ``empty``, problems ``drl-5`` … ``drl-8``; ``island``,
``100_island``, ``drl-29`` … ``drl-32``) against each observer family in the plan's order
(:data:`FAMILY_ORDER`: lstm, gru, memory, transformer), one experiment folder ``OUT/MAP-FAMILY/`` per
(map, family), so that the three agents of a (problem, seed) face one pretrained observer; maps first,
then families (``empty`` before ``100_island``), as the plan orders them if compute runs out.  ``--runs
MAP-FAMILY=CSV`` skips the problems a committed ``runs-MAP-FAMILY.csv`` finished (a grid cut short over
sessions goes on from its committed files).

``report`` reads ``OUT/MAP-FAMILY/`` (and ``--runs``) and writes ``OUT/held-out.md``, ``held-out.json``,
``held-out.png`` and ``runs-MAP-FAMILY.csv``: per (map, family) the three agents' mean P(G*) over
351–400 and cost ratio, Δ = agent − DeMP paired by run with its 95 % Student-t interval (and by problem,
reported), ΔC for the cost ratio over all episodes, each learner − frozen, the cell's verdict by the rule
below, and per map the verdict over the cells that finished.

The rule (:data:`RULE`, HELD-OUT.md's words): a (map, family) passes when mean Δ ≤ −0.1, Δ's interval's
upper end < 0, and ΔC's upper end ≤ +0.05; it is judged only when its 12 pairs (4 problems × seeds 0–2)
all finished, else listed as not run.  A map's claim is **held** when every family judged on it
passes (the families judged are named; one not run is not judged), **not held** when one fails.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from dpp.errors import DPPError

from . import family_matrix as fm
from .compare import compare_pair, window_cost_ratio
from .learning_claims import add_pairing_arg, pair_by_observer, runs_from_csv, runs_from_experiment, write_runs_csv

__all__ = ["MAPS", "MAP_NAMES", "FAMILY_ORDER", "CANDIDATES", "RULE", "best_agent", "run_held_out",
           "load_cells", "held_out", "markdown", "draw_held_out", "main"]

#: The held-out maps by short name: their benchmark problems (five candidate goals each).
MAPS: dict[str, tuple[str, ...]] = {"empty": ("drl-5", "drl-6", "drl-7", "drl-8"),
                                    "island": ("drl-29", "drl-30", "drl-31", "drl-32")}
#: The benchmark map of each short name.
MAP_NAMES: dict[str, str] = {"empty": "empty", "island": "100_island"}
#: The observer families in the plan's order (the family the ensemble does not share second).
FAMILY_ORDER: tuple[str, ...] = ("lstm", "gru", "memory", "transformer")
#: The matrix's rows that may be the best agent (every row but frozen and DeMP).
CANDIDATES: tuple[str, ...] = tuple(r for r in fm.ROWS if r not in ("frozen", "demp"))
#: The evaluation seeds of the plan.
SEEDS: tuple[int, ...] = (0, 1, 2)
FROZEN, DEMP = fm.method_of("frozen"), fm.method_of("demp")
WINDOW = fm.RULE_WINDOW
RULE = ("A (map, family) passes when mean Δ ≤ −0.1, Δ's interval's upper end < 0, and ΔC's upper end ≤ +0.05. "
        "Held on a map when every family run on it passes; not held when one fails; a verdict is given only for "
        "the (map, family) cells whose 12 pairs all finished; the others are listed as not run.")


def _cell_name(map_name: str, fam: str) -> str:
    return f"{map_name}-{fam}"


def _parse_cell(text: str) -> tuple[str, str]:
    m, sep, fam = text.partition("-")
    if not sep or m not in MAPS or fam not in FAMILY_ORDER:
        raise DPPError(f"{text!r} is not a held-out cell: give MAP-FAMILY, MAP of {', '.join(MAPS)}, FAMILY of "
                       f"{', '.join(FAMILY_ORDER)} (e.g. empty-lstm)")
    return m, fam


# -- the agent rule -------------------------------------------------------------------------------------
def best_agent(matrix_res: dict, require_complete: bool = True) -> dict:
    """The matrix's best agent by HELD-OUT.md's rule (module docstring).

    Parameters
    ----------
    matrix_res : dict
        :func:`dpp.studies.family_matrix.matrix`'s result, or the ``matrix.json`` its report wrote.
    require_complete : bool
        Refuse a matrix whose verdict is ``incomplete`` (the rule is applied to the finished matrix).

    Returns
    -------
    dict
        ``row`` and ``method`` (the agent as the runner spells it), ``mean_p_true``, ``cost_condition_met``
        (False: no agent met it, the lowest regardless of cost was taken), ``candidates`` (per row its
        ``mean_p_true``, ``cost_ok``, ``by_family`` ``{family: {p_true, cost_ratio, demp_cost_ratio}}``),
        ``families``.

    Raises
    ------
    DPPError
        The matrix is incomplete (with ``require_complete``), or a candidate or DeMP lacks a cell.
    """
    if require_complete and matrix_res.get("verdict") == "incomplete":
        raise DPPError("the matrix is incomplete (a family has fewer than 3 seeds per problem for the ensemble or "
                       "DeMP): the plan's agent rule is applied to the finished matrix; finish it with "
                       "'python -m dpp study family_matrix run' first")
    fams, cells = list(matrix_res["families"]), matrix_res["cells"]
    missing = [f"{fm.row_label(r)} × {f}" for r in (*CANDIDATES, "demp") for f in fams if not cells[r][f]["n"]]
    if missing:
        raise DPPError("the agent rule needs every candidate's cell in every family; missing: " + "; ".join(missing))
    cands = {}
    for row in CANDIDATES:
        by_family = {f: {"p_true": cells[row][f]["p_true"], "cost_ratio": cells[row][f]["cost_ratio"],
                         "demp_cost_ratio": cells["demp"][f]["cost_ratio"]} for f in fams}
        cands[row] = {"mean_p_true": float(np.mean([v["p_true"] for v in by_family.values()])),
                      "cost_ok": all(v["cost_ratio"] <= v["demp_cost_ratio"] + fm.COST_MARGIN
                                     for v in by_family.values()),
                      "by_family": by_family}
    eligible = [r for r in CANDIDATES if cands[r]["cost_ok"]]
    pool = eligible or list(CANDIDATES)
    best = min(pool, key=lambda r: (cands[r]["mean_p_true"], CANDIDATES.index(r)))  # ties: the matrix's row order
    return {"row": best, "method": fm.method_of(best), "mean_p_true": cands[best]["mean_p_true"],
            "cost_condition_met": bool(eligible), "candidates": cands, "families": fams}


def _agent_from(matrix_path: Path | None, agent: str | None, quick: bool = False) -> str:
    """The agent's method: ``agent`` (a row of the matrix or a method) or the best of ``matrix_path``
    (``quick``: a row's small recipe)."""
    if (matrix_path is None) == (agent is None):
        raise DPPError("give either --matrix (the agent by the plan's rule) or --agent (a row of the matrix)")
    if agent is not None:
        return fm.method_of(agent, quick) if agent in fm.ROWS else agent
    return fm.method_of(best_agent(json.loads(Path(matrix_path).read_text(encoding="utf-8")))["row"], quick)


# -- run --------------------------------------------------------------------------------------------------
def run_held_out(out: Path, agent: str, maps: list[str], families: list[str], seeds, episodes: int,
                 workers: int | None = None, quick: bool = False, log=None, progress: bool = False,
                 reuse: dict[str, dict] | None = None, problems: list[str] | None = None) -> dict:
    """Run (or resume) the grid of every (map, family) into ``out/MAP-FAMILY/``, maps first.

    Parameters
    ----------
    out : Path
        The held-out folder (created; its parent must exist).
    agent : str
        The agent beside DeMP and frozen, as the runner spells it (``best_agent(...)["method"]``).
    maps, families : list of str
        Of :data:`MAPS` and :data:`FAMILY_ORDER`, run in these orders (maps outer).
    seeds : int or list of int
        A count (``0 .. N-1``) or the seeds.
    episodes : int
        Episodes per run.
    workers, log, progress
        As :func:`dpp.game.experiment.run_experiment`.
    quick : bool
        The ``-quick`` observers (smoke runs; not the plan's grid).
    reuse : dict, optional
        ``{"MAP-FAMILY": {(method, problem, seed): run}}``: a problem whose every run of the three agents
        and the seeds is there, each naming its observer's weights, is not run again.
    problems : list of str, optional
        Only these problems of each map (smoke runs; the plan runs all four).

    Returns
    -------
    dict
        ``{"MAP-FAMILY": ExperimentResult.to_dict() without the summary, with problems_reused}``.
    """
    from dpp.game.experiment import ExperimentConfig, run_experiment

    methods = [FROZEN, DEMP, agent]
    if len(set(methods)) != 3:
        raise DPPError(f"the agent {agent!r} is one of the baselines; give an anticipating agent or the naive adapter")
    seed_list = list(range(int(seeds))) if isinstance(seeds, int) else [int(s) for s in seeds]
    unknown = sorted(set(problems or ()) - {p for m in maps for p in MAPS[m]})
    if unknown:
        raise DPPError(f"problems {', '.join(unknown)} are not on the held-out maps asked "
                       f"({'; '.join(f'{m}: ' + ', '.join(MAPS[m]) for m in maps)})")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    done = {}
    for map_name in maps:
        for fam in families:
            name = _cell_name(map_name, fam)
            have = (reuse or {}).get(name, {})
            names = [p for p in MAPS[map_name] if not problems or p in problems]
            if not names:
                continue
            reused = [p for p in names if all(have.get((m, p, s), {}).get("observer_weights_sha256")
                                                       for m in methods for s in seed_list)]
            todo = [p for p in names if p not in reused]
            observer = f"{fam}-quick" if quick else fam
            if log is not None:
                log(f"held_out: {MAP_NAMES[map_name]} × observer {observer}: {', '.join(methods)} into {out / name}"
                    + (f" (reused: {', '.join(reused)})" if reused else ""))
            if not todo:
                done[name] = {"out": str(out / name), "runs": 0, "runs_skipped": 0, "runs_failed": [],
                              "wall_s": 0.0, "problems_reused": reused}
                continue
            res = run_experiment("drl-all", methods, seed_list, episodes, out / name, problems=todo,
                                 config=ExperimentConfig(observer=observer), workers=workers, log=log,
                                 progress=progress)
            d = res.to_dict()
            d.pop("summary")
            d["problems_reused"] = reused
            done[name] = d
    return done


# -- report -----------------------------------------------------------------------------------------------
def load_cells(out: Path | None, csvs: dict[str, list[Path]] | None = None) -> dict[str, dict]:
    """``{"MAP-FAMILY": {(method, problem, seed): run}}`` from ``out/MAP-FAMILY/`` and ``csvs`` (a CSV's run
    is replaced by the folder's where both hold it); only the cell's map's problems."""
    res: dict[str, dict] = {}
    for map_name in MAPS:
        for fam in FAMILY_ORDER:
            name = _cell_name(map_name, fam)
            runs: dict = {}
            for path in (csvs or {}).get(name, []):
                runs.update(runs_from_csv(Path(path)))
            folder = Path(out) / name if out is not None else None
            if folder is not None and (folder / "index.json").is_file():
                fm._check_observer(folder, fam)
                runs.update(runs_from_experiment(folder))
            runs = {k: v for k, v in runs.items() if k[1] in MAPS[map_name]}
            if runs:
                res[name] = runs
    return res


def _agent_in(runs: dict, agent: str | None) -> str | None:
    others = sorted({m for m, _, _ in runs} - {FROZEN, DEMP})
    if agent is not None:
        return agent if agent in others else None
    if len(others) > 1:
        raise DPPError(f"one held-out cell holds several agents beside DeMP and frozen ({', '.join(others)}): "
                       "name the one to judge with --agent")
    return others[0] if others else None


def _mean_of(runs: dict, method: str | None, value) -> float | None:
    return fm._mean(value(r) for (m, _, _), r in runs.items() if m == method)  # None-skipping mean


def held_out(cells: dict[str, dict], agent: str | None = None, allow_mixed: bool = False) -> dict:
    """Every (map, family) cell's numbers and verdict, and each map's (module docstring).

    Parameters
    ----------
    cells : dict
        :func:`load_cells`'s result.
    agent : str, optional
        The agent judged (default: the one agent beside DeMP and frozen in each cell).
    allow_mixed : bool
        Of :func:`dpp.studies.learning_claims.pair_by_observer`.

    Returns
    -------
    dict
        ``cells`` ``{"MAP-FAMILY": {map, family, agent, n_pairs, complete, means, agent_vs_demp,
        agent_vs_frozen, demp_vs_frozen, rule, pairing}}`` (``rule``: ``p_true_part``, ``cost_part``,
        ``holds``, None when the cell is not judged), ``maps`` ``{map: {verdict, judged, not_run, failing}}``,
        ``agent``, ``rule_text``.
    """
    out_cells, maps = {}, {}
    agents = set()
    for map_name, problems in MAPS.items():
        judged, not_run, failing = [], [], []
        for fam in FAMILY_ORDER:
            name = _cell_name(map_name, fam)
            runs = cells.get(name)
            if not runs:
                not_run.append(fam)
                continue
            try:
                runs, pairing = pair_by_observer(runs, allow_mixed=allow_mixed)
            except SystemExit as exc:
                raise SystemExit(f"held-out cell {name}: {exc}") from None
            a = _agent_in(runs, agent)
            if a is not None:
                agents.add(a)
            seeds = fm._seeds_by_problem(runs, a, DEMP, WINDOW, problems) if a else {p: [] for p in problems}
            frozen_seeds = fm._seeds_by_problem(runs, a, FROZEN, WINDOW, problems) if a else {p: [] for p in problems}
            complete = all(set(SEEDS) <= set(seeds[p]) and set(SEEDS) <= set(frozen_seeds[p]) for p in problems)
            has = lambda m: a is not None and any(k[0] == m for k in runs)  # noqa: E731
            vs_demp = compare_pair(runs, a, DEMP, (WINDOW,)) if has(DEMP) and any(seeds.values()) else None
            vs_frozen = compare_pair(runs, a, FROZEN, (WINDOW,)) if has(FROZEN) and any(frozen_seeds.values()) else None
            demp_frozen = (compare_pair(runs, DEMP, FROZEN, (WINDOW,))
                           if any(k[0] == DEMP for k in runs) and any(k[0] == FROZEN for k in runs) else None)
            rule = fm._judge(vs_demp, WINDOW) if complete else {"p_true_part": None, "cost_part": None, "holds": None}
            means = {m: {"p_true": _mean_of(runs, m, lambda r: r["p_true"].get(WINDOW)),
                         "cost_ratio": _mean_of(runs, m, lambda r: r.get("cost_ratio")),
                         "cost_ratio_window": _mean_of(runs, m, lambda r: window_cost_ratio(r, WINDOW)),
                         "n": sum(1 for k in runs if k[0] == m)}
                     for m in (FROZEN, DEMP, a) if m is not None}
            out_cells[name] = {"map": map_name, "map_name": MAP_NAMES[map_name], "family": fam, "agent": a,
                               "n_pairs": sum(len(s) for s in seeds.values()), "complete": complete, "means": means,
                               "agent_vs_demp": vs_demp, "agent_vs_frozen": vs_frozen, "demp_vs_frozen": demp_frozen,
                               "rule": rule, "pairing": pairing}
            if complete:
                judged.append(fam)
                if not rule["holds"]:
                    failing.append(fam)
            else:
                not_run.append(fam)
        verdict = "not run" if not judged else ("not held" if failing else "held")
        maps[map_name] = {"map_name": MAP_NAMES[map_name], "problems": list(problems), "verdict": verdict,
                          "judged": judged, "not_run": not_run, "failing": failing}
    if len(agents) > 1:
        raise DPPError(f"the held-out cells judge different agents ({', '.join(sorted(agents))}): one plan, one agent; "
                       "name it with --agent")
    return {"cells": out_cells, "maps": maps, "agent": next(iter(agents), agent), "window": WINDOW,
            "families": list(FAMILY_ORDER), "rule_text": RULE}


def markdown(res: dict) -> str:
    """The held-out page (``held-out.md``)."""
    w = res["window"]
    lines = ["# Held out: the matrix's best agent and DeMP on two new maps (issue 30 item 5)", "",
             f"Agent judged: `{res['agent']}`, beside `{DEMP}` and its `{FROZEN}` control. P(G*|ζ) is each run's mean "
             f"over episodes {w}, the cost ratio each run's mean over all its episodes; a cell's agent columns are "
             "means over its runs. Made by `python -m dpp study held_out report`; the plan: "
             "`results/families/HELD-OUT.md`.", "",
             f"## P(G*|ζ) over episodes {w} · cost ratio (n runs)", "",
             "| map | observer | frozen | DeMP (adaptive) | agent | pairs (of 12) |", "|---|---|---|---|---|---|"]
    for name, c in res["cells"].items():
        def cell(m):
            v = c["means"].get(m)
            return "–" if not v or v["p_true"] is None else f"{fm._f(v['p_true'])} · {fm._f(v['cost_ratio'])} ({v['n']})"
        lines.append(f"| {c['map_name']} | {c['family']} | {cell(FROZEN)} | {cell(DEMP)} | {cell(c['agent'])} | "
                     f"{c['n_pairs']}{'' if c['complete'] else ' (incomplete)'} |")
    lines += ["", f"## Paired by run, episodes {w}", "",
              "Δ = agent − DeMP; mean with its 95 % Student-t interval (n); by problem over the problems' means "
              "(reported, not judged); each learner − frozen beside it (a learner that did not move holds nothing).",
              "", "| map | observer | Δ P(G*) by run | Δ P(G*) by problem | Δ cost ratio (all) by run | agent − frozen "
              "P(G*) | DeMP − frozen P(G*) | P(G*) part | cost part |", "|---|---|---|---|---|---|---|---|---|"]
    for name, c in res["cells"].items():
        d, r = c["agent_vs_demp"], c["rule"]
        e = d["windows"][w]["p_true"] if d else None
        af = c["agent_vs_frozen"]["windows"][w]["p_true"]["by_run"] if c["agent_vs_frozen"] else None
        df = c["demp_vs_frozen"]["windows"][w]["p_true"]["by_run"] if c["demp_vs_frozen"] else None
        lines.append(f"| {c['map_name']} | {c['family']} | {fm._iv(e['by_run'] if e else None)} | "
                     f"{fm._iv(e['by_problem'] if e else None)} | {fm._iv(d['cost_ratio_all']['by_run'] if d else None)} | "
                     f"{fm._iv(af)} | {fm._iv(df)} | {fm._part(r['p_true_part'])} | {fm._part(r['cost_part'])} |")
    lines += ["", "## The claim and its verdict", "",
              "The claim (the matrix's, on new maps): \"the best agent is at least 0.1 below adaptive DeMP over episodes "
              "351–400, at no higher cost\".", "", f"The rule (fixed before the runs): {res['rule_text']}", ""]
    for map_name, m in res["maps"].items():
        judged = ", ".join(m["judged"]) or "none"
        of = f" on {len(m['judged'])} of {len(FAMILY_ORDER)} families" if m["judged"] else ""
        lines.append(f"- **{m['map_name']}: {m['verdict']}**{of} (families judged: {judged}"
                     + (f"; failing: {', '.join(m['failing'])}" if m["failing"] else "")
                     + (f"; not run or incomplete: {', '.join(m['not_run'])}" if m["not_run"] else "") + ").")
    lines += ["", "## Pairing by observer", ""]
    for name, c in res["cells"].items():
        pg = c["pairing"]
        lines.append(f"- {name}: {pg['n_by_weights']} (problem, seed) by the observer's weights, "
                     f"{pg['n_by_configuration_only']} by configuration only, {pg['n_mixed']} left out.")
    return "\n".join(lines) + "\n"


def draw_held_out(res: dict, path: Path) -> Path:
    """Bars of mean P(G*|ζ) over the window: per (map, family) cell frozen, DeMP and the agent, each bar
    labelled with its mean cost ratio; one panel per map."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    maps = list(MAPS)
    fig, axes = plt.subplots(1, len(maps), figsize=(5.2 * len(maps), 3.6), layout="constrained", squeeze=False)
    labels = (("frozen", FROZEN, "#999999"), ("DeMP (adaptive)", DEMP, "#1f77b4"), ("agent", None, "#d62728"))
    for ax, map_name in zip(axes[0], maps):
        for j, fam in enumerate(FAMILY_ORDER):
            c = res["cells"].get(_cell_name(map_name, fam))
            for i, (_, method, colour) in enumerate(labels):
                m = (c or {}).get("means", {}).get(method or (c or {}).get("agent"))
                if not m or m["p_true"] is None:
                    continue
                x = j + (i - 1) * 0.27
                ax.bar(x, m["p_true"], width=0.25, color=colour, alpha=1.0 if c["complete"] else 0.4)
                ax.text(x, m["p_true"] + 0.01, fm._f(m["cost_ratio"], 2), ha="center", va="bottom", fontsize=6)
        ax.set_xticks(range(len(FAMILY_ORDER)), [f"observer {f}" for f in FAMILY_ORDER], fontsize=8)
        ax.set_xlim(-0.6, len(FAMILY_ORDER) - 0.4)  # every family's slot, run or not
        ax.set_ylim(0, 1.08)
        ax.set_ylabel(f"mean P(G*|ζ), episodes {res['window']}")
        ax.set_title(f"{MAP_NAMES[map_name]}: {res['maps'][map_name]['verdict']}", fontsize=9)
    from matplotlib.patches import Patch

    axes[0][0].legend(handles=[Patch(color=colour, label=name) for name, _, colour in labels], fontsize=7,
                      loc="upper right")
    fig.suptitle(f"held out: {res['agent']} (labels: cost ratio; pale: incomplete)", fontsize=9)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return Path(path)


def report(out: Path, csvs: dict | None = None, agent: str | None = None, allow_mixed: bool = False) -> dict:
    """Read the cells, write ``out/held-out.md``, ``held-out.json``, ``held-out.png`` and ``runs-MAP-FAMILY.csv``;
    :func:`held_out`'s result."""
    cells = load_cells(out, csvs)
    if not cells:
        raise DPPError(f"no held-out run in {out}/MAP-FAMILY/ or the CSVs given; run "
                       f"'python -m dpp study held_out run --out {out}' first")
    res = held_out(cells, agent, allow_mixed)
    out.mkdir(parents=True, exist_ok=True)
    (out / "held-out.md").write_text(markdown(res), encoding="utf-8")
    (out / "held-out.json").write_text(json.dumps(fm._plain(res), indent=1, ensure_ascii=False) + "\n",
                                       encoding="utf-8")
    draw_held_out(res, out / "held-out.png")
    for name, runs in cells.items():
        for r in runs.values():
            cv = window_cost_ratio(r, WINDOW)
            if cv is not None:
                r.setdefault("cost_ratio_window", {})[WINDOW] = cv
        write_runs_csv(runs, out / f"runs-{name}.csv")
    return res


def _csvs(items: list[str]) -> dict[str, list[Path]]:
    return fm.key_paths(items, "--runs", key=lambda name: _cell_name(*_parse_cell(name)), form="MAP-FAMILY=CSV",
                        example="empty-lstm=results/families/held-out/runs-empty-lstm.csv")


def main(argv=None) -> int:
    from dpp.cli.common import parse_seeds

    from . import study_parser

    ap, sub = study_parser("held_out", __doc__)
    b = sub.add_parser("best", help="the matrix's best agent by the plan's rule")
    b.add_argument("--matrix", type=Path, required=True, help="a matrix.json of 'family_matrix report'")
    b.add_argument("--json", action="store_true", help="print the whole result as JSON")
    r = sub.add_parser("run", help="run (or resume) the held-out grid into OUT/MAP-FAMILY/")
    r.add_argument("--out", type=Path, required=True, help="the held-out folder")
    r.add_argument("--matrix", type=Path, help="a matrix.json: the agent is its best by the plan's rule")
    r.add_argument("--agent", help=f"or the agent: a row of the matrix ({', '.join(CANDIDATES)}) or a method name")
    r.add_argument("--maps", default=",".join(MAPS), help="held-out maps, run in this order")
    r.add_argument("--families", default=",".join(FAMILY_ORDER), help="observer families, run in this order")
    r.add_argument("--seeds", default="3", help="a count N (0..N-1), a list or a range (as the experiment's)")
    r.add_argument("--episodes", type=int, default=400)
    r.add_argument("--problems", help="only these problems of the maps, comma-separated (smoke runs)")
    r.add_argument("--workers", type=int, help="local worker processes (0: in this process)")
    r.add_argument("--quick", action="store_true", help="the -quick observers (smoke runs only)")
    r.add_argument("--runs", action="append", default=[], metavar="MAP-FAMILY=CSV",
                   help="runs made before (a runs-MAP-FAMILY.csv a report wrote): a problem they finished is not run again")
    r.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p = sub.add_parser("report", help="write OUT/held-out.md, held-out.json and held-out.png")
    p.add_argument("--out", type=Path, required=True, help="the held-out folder (reads OUT/MAP-FAMILY/)")
    p.add_argument("--runs", action="append", default=[], metavar="MAP-FAMILY=CSV",
                   help="more runs of one cell from a runs.csv (repeatable)")
    p.add_argument("--agent", help="the agent judged, where a cell holds several")
    add_pairing_arg(p)
    args = ap.parse_args(argv)
    try:
        if args.what == "best":
            res = best_agent(json.loads(args.matrix.read_text(encoding="utf-8")))
            if args.json:
                print(json.dumps(fm._plain(res), indent=1, ensure_ascii=False))
                return 0
            for row in CANDIDATES:
                c = res["candidates"][row]
                print(f"{fm.row_label(row):36s} mean P(G*) {c['mean_p_true']:.3f}  cost within DeMP + "
                      f"{fm.COST_MARGIN} in every family: {'yes' if c['cost_ok'] else 'no'}")
            print(f"best: {res['method']}" + ("" if res["cost_condition_met"] else
                                               " (no agent met the cost condition: the lowest regardless of cost)"))
            return 0
        if args.what == "run":
            say = None if args.quiet else (lambda m: print(m, file=sys.stderr, flush=True))
            agent = _agent_from(args.matrix, args.agent, args.quick)
            maps = fm._parse_list(args.maps, tuple(MAPS), "maps")
            fams = fm._parse_list(args.families, FAMILY_ORDER, "families")
            reuse = load_cells(None, _csvs(args.runs)) if args.runs else None
            done = run_held_out(args.out, agent, maps, fams, parse_seeds(args.seeds), args.episodes, args.workers,
                                args.quick, log=say, progress=not args.quiet, reuse=reuse,
                                problems=args.problems.split(",") if args.problems else None)
            for name, d in done.items():
                print(f"{name}: {d['runs']} run(s) done, {d['runs_skipped']} skipped, {len(d['runs_failed'])} failed; "
                      f"{d['wall_s']:.1f} s; {d['out']}")
            return 1 if any(d["runs_failed"] for d in done.values()) else 0
        res = report(args.out, _csvs(args.runs), args.agent, args.allow_mixed_observers)
    except DPPError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print((args.out / "held-out.md").read_text(encoding="utf-8"), end="")
    print("; ".join(f"{m['map_name']}: {m['verdict']}" for m in res["maps"].values()) + f"; {args.out / 'held-out.png'}")
    return 0
