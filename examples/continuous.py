"""The continuous domain beside the grid: cost ratio and P(G*) of every planner on the 40 benchmark problems.

    python examples/continuous.py                          # all 40 problems: out/continuous/
    python examples/continuous.py --problems 13,21,37      # some rows of drl.GR
    python examples/continuous.py --observer deam --out results

For every row ``N`` of ``drl.GR`` it plans honest, AM, DEAM and Masters & Sardina ds1/ds2 on the grid
problem ``drl-N`` and on its continuous version ``drl-N-c`` (points at the cells' centres, step
length 1; ds3 and ds4 do not carry over, see :mod:`planners.continuous.masters_sardina`), and
measures each path under the same cost-based observer (``--observer``, default AM's): the cost ratio
against the problem's own optimal cost (the grid's 1.414-diagonal Dijkstra, the plane's visibility
graph), ``P(G*)`` at half the path and its mean over the observed fractions 0.1 .. 0.9.

Outputs under ``--out DIR`` (default ``out``; ``DIR/continuous/`` is created, ``DIR``'s parent must
exist): ``table.md`` (per problem and the means per method), ``table.csv``, ``table.json``, and
``paths_drl-N-c.png`` (honest, AM and DEAM on the first problem asked for, coloured curves of P(G*)).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path

import numpy as np

from dpp.cli.common import output_dir
from dpp.errors import DPPError
from dpp.game.protocol import optimal_cost
from dpp.game.registry import make_cost_observer, make_planner
from dpp.metrics import p_true_at_fractions
from dpp.plotting import plot_paths
from dpp.builtin_problems import builtin_problem

METHODS = ("honest", "am", "deam", "ds1", "ds2")
FRACTIONS = tuple(round(0.1 * i, 1) for i in range(1, 10))


def measure(problem, method: str, observer: str) -> tuple[dict, object, np.ndarray]:
    """One planner on one problem: the row, the path, and P(G*) after every prefix."""
    planner = make_planner(method)
    t0 = time.process_time()
    path = planner.plan(problem, np.random.default_rng(0))
    cpu = time.process_time() - t0
    post = make_cost_observer(observer, problem).posterior(path)
    p = post[:, problem.true_goal]
    at = p_true_at_fractions(post, problem.true_goal, FRACTIONS)
    row = {"cost_ratio": path.cost() if hasattr(path, "points") else path.cost(problem.diagonal_cost),
           "steps": len(path), "p_true_50": float(at[4]), "p_true_mean": float(at.mean()), "cpu_s": cpu}
    row["cost_ratio"] /= optimal_cost(problem)
    return row, path, p


def run(problems, observer: str = "am") -> list[dict]:
    rows = []
    for n in problems:
        for domain, name in (("grid", f"drl-{n}"), ("continuous", f"drl-{n}-c")):
            p = builtin_problem(name)
            for m in METHODS:
                r, _, _ = measure(p, m, observer)
                rows.append({"problem": n, "domain": domain, "method": m, "optimal_cost": optimal_cost(p), **r})
    return rows


def table(rows: list[dict]) -> str:
    """Markdown: the means per method and domain, then one line per problem and method."""
    out = ["| method | grid cost ratio | continuous cost ratio | grid P(G*) mean 0.1-0.9 | continuous P(G*) mean "
           "0.1-0.9 | grid P(G*) at 50 % | continuous P(G*) at 50 % |", "|---|---|---|---|---|---|---|"]
    for m in METHODS:
        g = [r for r in rows if r["method"] == m and r["domain"] == "grid"]
        c = [r for r in rows if r["method"] == m and r["domain"] == "continuous"]

        def mean(rs, k):
            return f"{np.mean([r[k] for r in rs]):.3f}" if rs else "-"
        out.append(f"| {m} | {mean(g, 'cost_ratio')} | {mean(c, 'cost_ratio')} | {mean(g, 'p_true_mean')} | "
                   f"{mean(c, 'p_true_mean')} | {mean(g, 'p_true_50')} | {mean(c, 'p_true_50')} |")
    out += ["", "| problem | C* grid | C* continuous | method | cost ratio grid | cost ratio cont. | P(G*) mean grid | "
            "P(G*) mean cont. |", "|---|---|---|---|---|---|---|---|"]
    by = {(r["problem"], r["domain"], r["method"]): r for r in rows}
    for n in sorted({r["problem"] for r in rows}):
        for m in METHODS:
            g, c = by[(n, "grid", m)], by[(n, "continuous", m)]
            out.append(f"| drl-{n} | {g['optimal_cost']:.3f} | {c['optimal_cost']:.3f} | {m} | {g['cost_ratio']:.3f} | "
                       f"{c['cost_ratio']:.3f} | {g['p_true_mean']:.3f} | {c['p_true_mean']:.3f} |")
    return "\n".join(out) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--problems", default="1-40", help="rows of drl.GR: 1-40 (default), or N,N,...")
    parser.add_argument("--observer", default="am", help="cost-based observer: am (default), deam, ms-simple, ms-minimal")
    parser.add_argument("--out", default="out", help="folder; DIR/continuous/ is written (default out)")
    args = parser.parse_args(argv)
    try:
        if "-" in args.problems and "," not in args.problems:
            a, b = (int(v) for v in args.problems.split("-"))
            problems = list(range(a, b + 1))
        else:
            problems = [int(v) for v in args.problems.split(",")]
        if not problems or min(problems) < 1 or max(problems) > 40:
            raise ValueError
    except ValueError:
        print(f"error: --problems must be rows of drl.GR in 1..40 (e.g. 1-40 or 13,21), got {args.problems!r}",
              file=sys.stderr)
        return 2
    try:
        base = output_dir(args.out, "--out")
        out = base / "continuous"
        out.mkdir(exist_ok=True)
        rows = run(problems, args.observer)
        first = builtin_problem(f"drl-{problems[0]}-c")
        paths, curves = {}, {}
        for m in ("honest", "am", "deam"):
            _, paths[m], curves[m] = measure(first, m, args.observer)
    except DPPError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    text = table(rows)
    (out / "table.md").write_text(text)
    (out / "table.json").write_text(json.dumps(rows, indent=1))
    with open(out / "table.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    png = out / f"paths_{first.name}.png"
    plot_paths(png, first.grid, first.goals, first.true_goal, first.start, paths, curves,
               title=f"{first.name}: honest, AM and DEAM in the continuous domain")
    print(text.split("\n\n")[0])
    print(f"wrote {out / 'table.md'}, table.csv, table.json and {png}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
