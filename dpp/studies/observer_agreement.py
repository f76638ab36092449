"""How alike are two static observers on the walks an experiment actually made?

A learning test against a second observer is only a second test when that observer judges the agent's
walks differently from the first.  Two observers can differ in their formulas and still agree on the
walks that matter (issue 14: Ramírez & Geffner's ``ms-complex`` compares a walk with the cheapest route
that avoids it, which on a walk that leaves every optimal route early is the optimal route itself, so its
cost difference is AM's).  This script replays the walks of an experiment folder (the runner's
``OUT/OBSERVER/`` of ``dpp/studies/learning_check.py`` or any ``python -m dpp experiment --out`` folder) under
two cost-based observers and reports, per method and problem, over an episode window:

* the mean absolute difference of P(G*|ζ) at each episode's observed prefix (the metric of every table),
  and its largest value;
* how often the two observers' most probable goals agree there (argmax agreement);
* each observer's mean P(G*|ζ).

Example::

    python -m dpp study observer_agreement --experiment out/second/ms-complex_beta=1 \\
        --observers am,ms-complex:beta=1 --window 351-400 --out results/learning/fixed/ms-complex-vs-am.json
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np


__all__ = ["observer_agreement", "main"]


def _window(text: str) -> tuple[int, int]:
    """``"351-400"`` -> (351, 400), 1-based and inclusive like every table's window."""
    try:
        lo, hi = (int(v) for v in text.split("-"))
    except ValueError:
        raise SystemExit(f"--window {text!r} must be FIRST-LAST, e.g. 351-400") from None
    if not 1 <= lo <= hi:
        raise SystemExit(f"--window {text!r} must satisfy 1 <= FIRST <= LAST")
    return lo, hi


def observer_agreement(experiment: str | Path, observers: tuple[str, str], window: tuple[int, int],
                       methods: list[str] | None = None) -> dict:
    """Replay the finished runs of ``experiment`` under two static observers.

    Parameters
    ----------
    experiment : path
        An experiment folder (``experiment.json`` and ``runs/``).
    observers : (str, str)
        Two cost-based observer names (:func:`dpp.game.registry.make_cost_observer`, settings allowed).
    window : (int, int)
        Episodes ``first..last``, 1-based and inclusive.
    methods : list of str, optional
        The methods to replay (default: every method of the folder).

    Returns
    -------
    dict
        ``{"observers", "window", "methods": {method: {"all": stats, "problems": {problem: stats}}}}``,
        stats = ``{"rows", "mean_abs_diff", "max_abs_diff", "argmax_agreement", "p_true_a", "p_true_b"}``
        (``rows`` = episodes replayed).
    """
    from dpp.builtin_problems import builtin_problem
    from dpp.game.experiment import read_experiment
    from dpp.game.protocol import read_records
    from dpp.game.registry import make_cost_observer

    exp = read_experiment(experiment)
    inv = exp["experiment"]["invocation"]
    methods = list(methods or inv["methods"])
    lo, hi = window
    rows: dict[str, dict[str, list[tuple[float, float, bool]]]] = {m: {} for m in methods}
    made: dict[str, tuple] = {}
    for run in exp["runs"]:
        if run["method"] not in rows or not Path(run["path"]).is_file():
            continue
        prob = run["problem"]
        if prob not in made:
            p = builtin_problem(prob)
            made[prob] = tuple(make_cost_observer(name, p) for name in observers)
        a, b = made[prob]
        _, recs = read_records(run["path"])
        for r in recs[lo - 1:hi]:
            pa = a.posterior(r.trajectory)[r.prefix_steps]
            pb = b.posterior(r.trajectory)[r.prefix_steps]
            g = r.true_goal
            rows[run["method"]].setdefault(prob, []).append(
                (float(pa[g]), float(pb[g]), bool(np.argmax(pa) == np.argmax(pb))))

    def stats(xs: list[tuple[float, float, bool]]) -> dict:
        if not xs:
            return {"rows": 0}
        x = np.array(xs, dtype=float)
        d = np.abs(x[:, 0] - x[:, 1])
        return {"rows": len(xs), "mean_abs_diff": float(d.mean()), "max_abs_diff": float(d.max()),
                "argmax_agreement": float(x[:, 2].mean()), "p_true_a": float(x[:, 0].mean()),
                "p_true_b": float(x[:, 1].mean())}

    out = {"observers": list(observers), "window": f"{lo}-{hi}", "experiment": str(experiment), "methods": {}}
    for m, per in rows.items():
        out["methods"][m] = {"all": stats([v for xs in per.values() for v in xs]),
                             "problems": {p: stats(xs) for p, xs in sorted(per.items())}}
    return out


def format_markdown(res: dict) -> str:
    a, b = res["observers"]
    lines = [f"# `{a}` against `{b}` on the walks of an experiment (episodes {res['window']})", "",
             f"P(G*|ζ) at each episode's observed prefix under both observers; |ΔP| = |P_{a} − P_{b}|; argmax: "
             f"how often their most probable goals agree.", "",
             f"| method | problem | episodes | mean \\|ΔP\\| | max \\|ΔP\\| | argmax agreement | P under `{a}` | P under `{b}` |",
             "|---|---|---|---|---|---|---|---|"]
    for m, d in res["methods"].items():
        for name, s in [("all", d["all"])] + list(d["problems"].items()):
            if not s.get("rows"):
                continue
            lines.append(f"| {m} | {'**all**' if name == 'all' else name} | {s['rows']} | {s['mean_abs_diff']:.4f} | "
                         f"{s['max_abs_diff']:.3f} | {s['argmax_agreement']:.3f} | {s['p_true_a']:.3f} | {s['p_true_b']:.3f} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m dpp study observer_agreement", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--experiment", required=True, help="an experiment folder (experiment.json, runs/)")
    ap.add_argument("--observers", required=True, help="two cost-based observers, e.g. am,ms-complex:beta=1")
    ap.add_argument("--window", default="351-400", help="episodes FIRST-LAST, 1-based (default 351-400)")
    ap.add_argument("--methods", default=None, help="comma-separated methods (default: all of the folder)")
    ap.add_argument("--out", default=None, help="write the result as JSON here and a .md beside it")
    args = ap.parse_args(argv)

    from dpp.errors import DPPError

    names = [s.strip() for s in args.observers.split(",") if s.strip()]
    if len(names) != 2:
        ap.error(f"--observers takes exactly two names, got {args.observers!r}")
    try:
        res = observer_agreement(args.experiment, (names[0], names[1]), _window(args.window),
                                 args.methods.split(",") if args.methods else None)
    except DPPError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    md = format_markdown(res)
    print(md)
    if args.out:
        out = Path(args.out)
        out.write_text(json.dumps(res, indent=1) + "\n")
        out.with_suffix(".md").write_text(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
