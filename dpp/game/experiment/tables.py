"""The tables of an experiment's summary: the CSV files written beside ``summary.json`` (``summary.csv``,
``runs.csv``, ``initial_condition.csv``) and the text tables the command line prints."""

from __future__ import annotations

import csv
import io
import textwrap

from dpp.text import table_width, text_table

from .config import RunSpec
from .summary import METRICS, _metric_table

__all__ = ["CHECK_COLUMNS", "format_tables", "format_method_table", "format_initial_condition", "observer_check_text"]


# -- CSV -------------------------------------------------------------------------------------------
def _summary_csv(summary: dict) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["method", "metric", "mean", "ci_lo", "ci_hi", "n"])
    for m, rows in summary["methods"].items():
        for name in METRICS:
            r = rows[name]
            w.writerow([m, name] + ["" if r[k] is None else repr(float(r[k])) for k in ("mean", "ci_lo", "ci_hi")] + [r["n"]])
    return buf.getvalue()


#: Columns of ``runs.csv`` from the observer check behind the run (empty: no check, a cost-based observer).
CHECK_COLUMNS = ("observer_check_passed", "observer_argmax_agreement", "observer_min_kind_agreement",
                 "observer_entropy_spearman", "observer_entropy_kendall", "observer_tv_distance", "observer_ece")


def _check_row(check: dict | None) -> list:
    if not check:
        return [""] * len(CHECK_COLUMNS)
    kinds = check.get("argmax_agreement_by_kind") or {}
    vals = [check.get("argmax_agreement"), min(kinds.values()) if kinds else None, check.get("entropy_spearman"),
            check.get("entropy_kendall"), check.get("tv_distance"), check.get("ece")]
    return [str(bool(check.get("passed"))).lower()] + ["" if v is None else repr(float(v)) for v in vals]


def _runs_csv(run_results: dict[RunSpec, dict], index: dict, checks: dict[RunSpec, dict | None] | None = None) -> str:
    table = _metric_table()
    checks = checks or {}
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["problem", "method", "seed", "file", "episodes"] + list(table)
               + ["observer_hash", "observer_weights_sha256", *CHECK_COLUMNS])
    for spec in sorted(run_results, key=lambda s: (s.problem, s.method, s.seed)):
        r = run_results[spec]
        vals = [get(r) for _, get in table.values()]
        entry = index.get(spec.run_id, {})
        check = checks.get(spec)
        w.writerow([spec.problem, spec.method, spec.seed, entry.get("file", spec.relpath()), r.get("episodes")]
                   + ["" if v is None else repr(float(v)) for v in vals]
                   + [entry.get("observer_hash") or (check or {}).get("observer_hash") or "",
                      entry.get("observer_weights_sha256") or ""] + _check_row(check))
    return buf.getvalue()


def _initial_csv(summary: dict) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    cols = ["seeds", "honest", "am", "am_matched", "am_minus_honest", "am_matched_minus_honest", "holds", "holds_matched"]
    w.writerow(["problem"] + cols)
    for p, r in summary["initial_condition"].get("per_problem", {}).items():
        w.writerow([p] + [r[c] for c in cols])
    return buf.getvalue()


# -- text --------------------------------------------------------------------------------------------
def _fmt(r: dict | None, digits: int = 3) -> str:
    if not r or r.get("mean") is None:
        return "-"
    return f"{r['mean']:.{digits}f} [{r['ci_lo']:.{digits}f}, {r['ci_hi']:.{digits}f}]"


def format_tables(summary: dict) -> str:
    """The suite table (per method) and the initial-condition table (per problem), as text."""
    return format_method_table(summary) + "\n\n" + format_initial_condition(summary)


def format_method_table(summary: dict) -> str:
    """The suite table of a summary (:func:`dpp.game.experiment.summarize_experiment`): per method, the
    means with their bootstrap intervals, as text."""
    lines = []
    windows = [k[len("p_true_"):] for k in summary["methods"][next(iter(summary["methods"]))]
               if k.startswith("p_true_") and not k.startswith("p_true_matched_")]
    covered = [w for w in windows if any(m[f"p_true_{w}"]["n"] for m in summary["methods"].values())]
    if f"1-{summary.get('episodes')}" in covered:  # the one paper window is the whole run
        covered.remove("all")
    head = ["method", "runs"] + [f"P(G*|ζ) {w}" for w in covered] + [f"matched {w}" for w in covered] + \
        ["cost ratio", "steps after LDP", "truncated"]
    rows = []
    for m, r in summary["methods"].items():
        rows.append([m, str(r["runs"])] + [_fmt(r[f"p_true_{w}"]) for w in covered] +
                    [_fmt(r[f"p_true_matched_{w}"]) for w in covered] +
                    [_fmt(r["cost_ratio"]), _fmt(r["steps_after_ldp"], 1), _fmt(r["truncated_fraction"])])
    lines.append(f"suite {summary.get('suite')}: {len(summary.get('problems', []))} problems x {len(summary.get('seeds', []))} "
                 f"seeds, {summary.get('episodes')} episodes; mean [95% bootstrap CI over problems x seeds]")
    lines += _table(head, rows)
    return "\n".join(lines)


def format_initial_condition(summary: dict) -> str:
    """The initial-condition table of a summary (episode-0 P(G*) of AM against honest, per problem), the
    observer-check line and the unfinished runs, as text."""
    lines = []
    ic = summary["initial_condition"]
    lines.append(textwrap.fill("initial condition: " + ic["note"], table_width()))
    if ic.get("per_problem"):
        head = ["problem", "seeds", "honest", "AM", "AM-honest", "holds", "AM matched", "matched-honest", "holds"]
        rows = [[p, str(r["seeds"]), f"{r['honest']:.3f}", f"{r['am']:.3f}", f"{r['am_minus_honest']:+.3f}",
                 "yes" if r["holds"] else "no", f"{r['am_matched']:.3f}", f"{r['am_matched_minus_honest']:+.3f}",
                 "yes" if r["holds_matched"] else "no"] for p, r in ic["per_problem"].items()]
        s = ic["suite"]
        rows.append(["suite", str(s["honest"]["n"]), _fmt(s["honest"]), _fmt(s["am"]), _fmt(s["am_minus_honest"]),
                     f"{s['holds_on']}/{s['problems']}", _fmt(s["am_matched"]), _fmt(s["am_matched_minus_honest"]),
                     f"{s['holds_matched_on']}/{s['problems']}"])
        lines += _table(head, rows)
    check_line = observer_check_text(summary)
    if check_line:
        lines.append("")
        lines.append(textwrap.fill(check_line, table_width()))
    if summary.get("missing"):
        lines.append(f"\n{len(summary['missing'])} run(s) not finished: {', '.join(summary['missing'][:10])}"
                     + (" ..." if len(summary["missing"]) > 10 else ""))
    return "\n".join(lines)


def observer_check_text(summary: dict) -> str:
    """One paragraph on the rational-observer checks behind the runs (a warning when one failed)."""
    oc = summary.get("observer_checks")
    if not oc:
        return ""
    if not oc.get("checked"):
        return f"observer check: {oc.get('note', 'none')}"
    if oc.get("failed"):
        which = "; ".join(f"{f['problem']} seed {f['seed']} ({', '.join(f['failed_checks']) or '?'})"
                          for f in oc["failed_observers"][:8]) + (" ..." if len(oc["failed_observers"]) > 8 else "")
        return (f"WARNING: {oc['failed']} of {oc['observers']} observer(s) failed the rational-observer check: {which}; "
                f"the {oc['runs_flagged']} run(s) behind them were run and are flagged "
                f"(observer_check_passed = false in runs.csv)")
    more = f" ({oc['unknown']} run(s) without a recorded check)" if oc.get("unknown") else ""
    return f"rational-observer check: all {oc['observers']} observer(s) passed{more}"


def _table(head: list[str], rows: list[list[str]]) -> list[str]:
    return text_table(head, rows, keep=1)  # folded to the terminal's width, the first column repeated
