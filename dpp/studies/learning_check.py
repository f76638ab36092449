"""Do the learned agents learn?  The fixed-observer test of issue 14, section 2.

Against a static cost-based observer (AM's, which never learns) the RDPP episode is ordinary RL, so a
learner must end clearly below its frozen control there before any claim about a learning observer
means something.  The fixed observer can also be a learned one held fixed (``--observers lstm-fixed``:
pretrained per (problem, seed) and checked as in every experiment, never fine-tuned), a fixed observer
that is not cost-based.  For every problem of a suite and every (problem, seed) this script runs the
``frozen`` control and the learners (default: ``naive`` and ``demp`` with the ``adaptive`` profile)
with the experiment runner (resumable), and reports per problem

* P(G*|ζ) over the last 50 episodes of each method (mean over seeds) and its cost ratio;
* each learner's difference from ``frozen`` paired by seed (same problem, seed, θ(0) and observer)
  with a 95 % Student-t interval (:func:`dpp.stats.paired_t_interval`);
* a reference for how low one fixed route could go: the best route of the anticipating agent's route
  library at the learners' budget against the same observer (``RouteLibrary.best_route``), and each
  learner's gap to it;
* the criterion of issue 14: at least 0.05 below ``frozen`` with the interval excluding 0 at a cost
  ratio within the budget — counted per learner.

It writes ``OUT/OBSERVER/`` (the runner's folder), ``OUT/fixed_observer.md`` / ``.json`` (the tables)
and ``OUT/OBSERVER/diagnostics.png`` (how far each policy moved: KL/TV from the initial policy, the
critics' explained variance, per episode).

Example::

    python -m dpp study learning_check --suite drl-49 --observers am,ms-simple --seeds 5 --episodes 400 \\
        --out results/learning/fixed
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

DEFAULT_METHODS = ("frozen", "naive:profile=adaptive", "demp:profile=adaptive")
#: Issue 14's bar: a learner at least this far below frozen (paired, interval excluding 0).
MARGIN = 0.05


def control_method(methods) -> str:
    """The one ``frozen`` method (with or without settings, e.g. ``frozen:bc_starts=20``) of ``methods``:
    every learner is measured against it.

    Raises
    ------
    ValueError
        None or more than one.
    """
    ctl = [m for m in methods if m.split(":")[0] == "frozen"]
    if len(ctl) != 1:
        raise ValueError(f"--methods must include exactly one frozen control (with or without settings), got "
                         f"{ctl or 'none'}: every learner is measured against it")
    return ctl[0]


#: The learned observers; ``NAME-fixed`` (``lstm-fixed``) holds one fixed: pretrained per (problem, seed)
#: and checked as usual, never fine-tuned (``python -m dpp experiment --fixed-observer``).
LEARNED = ("lstm", "lstm-quick")
FIXED_SUFFIX = "-fixed"


def split_observer(name: str) -> tuple[str, bool]:
    """``(observer, fixed)`` of an ``--observers`` entry: ``lstm-fixed`` -> ``("lstm", True)``, ``am`` ->
    ``("am", False)``.  Only a learned observer can be held fixed (a cost-based one is static already).

    Raises
    ------
    ValueError
        ``NAME-fixed`` of a name that is not a learned observer.
    """
    if name.endswith(FIXED_SUFFIX):
        base = name[: -len(FIXED_SUFFIX)]
        if base not in LEARNED:
            raise ValueError(f"observer {name!r}: only a learned observer ({', '.join(LEARNED)}) can be held fixed "
                             f"with '{FIXED_SUFFIX}'; a cost-based one never learns")
        return base, True
    return name, False


def _last_window(metrics: dict, episodes: int, window: int = 50) -> float | None:
    key = f"{episodes - window + 1}-{episodes}"
    return (metrics.get("p_true") or {}).get(key)


def _seeds_sharing_weights(problem: str, a: str, b: str, seeds, weights: dict, allow_mixed: bool) -> tuple[list, list]:
    """``(paired seeds, left-out seeds)`` of methods ``a`` and ``b`` on ``problem``: a seed pairs when the
    two runs' observers have equal ``observer_weights_sha256`` or one is unknown (a run recorded before
    headers named the weights); one of other weights is refused, or left out with ``allow_mixed``."""
    paired, mixed = [], []
    for s in sorted(seeds):
        wa, wb = weights.get((a, s)), weights.get((b, s))
        if wa and wb and wa != wb:
            if not allow_mixed:
                raise SystemExit(f"{a} and {b} on {problem} seed {s} faced observers with different weights "
                                 f"(observer_weights_sha256 {wa} vs {wb}): not a paired comparison; rerun them in one "
                                 f"folder, or pass --allow-mixed-observers to leave such seeds out")
            mixed.append(s)
        else:
            paired.append(s)
    return paired, mixed


def fixed_observer_table(out_dir: Path, observer: str, budget: float, window: int = 50,
                         allow_mixed: bool = False) -> dict:
    """Per problem and method: the last-window P(G*), cost ratio, the paired difference from frozen and
    the route-library reference (module docstring), from a finished experiment folder.

    The paired differences pair seeds whose runs faced equal observer weights (``observer_weights_sha256``
    of the run headers; unknown in runs recorded before it); a seed of other weights is refused
    (SystemExit), or with ``allow_mixed`` left out and listed in the entry's ``mixed_seeds``."""
    from dpp.game.experiment import read_experiment
    from dpp.game.protocol import read_records
    from dpp.game.registry import make_cost_observer
    from dpp.stats import paired_t_interval
    from dpp.builtin_problems import builtin_problem
    from learners.routes import has_route_library, route_library_class

    exp = read_experiment(out_dir)
    inv = exp["experiment"]["invocation"]
    methods, problems, seeds = inv["methods"], inv["problems"], inv["seeds"]
    episodes = int(inv["episodes"])
    per: dict = {}
    incomplete: list[str] = []
    records_by_method: dict[str, list] = {m: [] for m in methods}
    base, fixed = split_observer(observer)
    static = base not in LEARNED or fixed
    control = control_method(methods)
    for prob_name in problems:
        prob = builtin_problem(prob_name)
        # the route reference needs an observer that does not learn (none for a learning one) and a route
        # library of the problem's domain (none where the domain has none: learners.routes.ROUTE_LIBRARIES)
        ref = None
        if static and has_route_library(prob):
            library = route_library_class(prob).build(prob, budget=budget)
            if fixed:  # one pretrained observer per seed (the folder's cache): the best route against each
                from observers.cache import checked_observer

                refs = [library.best_route(checked_observer(prob, int(s), quick=base == "lstm-quick",
                                                            cache_dir=str(out_dir))[0]) for s in seeds]
                ref = {"name": "per seed", "p_true": float(np.mean([r["p_true"] for r in refs])),
                       "cost_ratio": float(np.mean([r["cost_ratio"] for r in refs])), "per_seed": refs}
            else:
                ref = library.best_route(make_cost_observer(observer, prob))
        row = {"reference": ref, "methods": {}}
        vals: dict[str, dict[int, tuple[float, float]]] = {m: {} for m in methods}
        weights: dict[tuple[str, int], str | None] = {}
        for run in exp["runs"]:
            if run["problem"] != prob_name or not Path(run["path"]).is_file():
                continue
            header, recs = read_records(run["path"])
            weights[(run["method"], int(run["seed"]))] = (header or {}).get("observer_weights_sha256")
            if len(recs) != episodes:  # a failed or unfinished run: left out, and said so
                incomplete.append(f"{prob_name} {run['method']} seed {run['seed']} ({len(recs)} of {episodes} episodes)")
                continue
            p_last = float(np.mean([r.p_true for r in recs[-window:]]))
            cr_last = float(np.mean([r.cost_ratio for r in recs[-window:]]))
            vals[run["method"]][int(run["seed"])] = (p_last, cr_last)
            records_by_method[run["method"]].append(recs)
        frozen = vals.get(control, {})
        for m in methods:
            v = vals[m]
            if not v:
                continue
            common, mixed = _seeds_sharing_weights(prob_name, m, control, set(v) & set(frozen), weights, allow_mixed)
            entry = {"p_true": float(np.mean([x[0] for x in v.values()])),
                     "cost_ratio": float(np.mean([x[1] for x in v.values()])), "seeds": len(v)}
            naive_name = next((n for n in methods if n.split(":")[0] == "naive"), None)
            naive = vals[naive_name] if naive_name else {}
            if m.split(":")[0] in ("demp", "demp-fo") and set(v) & set(naive):
                both, mixed_naive = _seeds_sharing_weights(prob_name, m, naive_name, set(v) & set(naive), weights,
                                                           allow_mixed)
                mixed = sorted(set(mixed) | set(mixed_naive))
                entry["vs_naive"] = paired_t_interval([v[s][0] for s in both], [naive[s][0] for s in both])
            if m != control and common:
                d = paired_t_interval([v[s][0] for s in common], [frozen[s][0] for s in common])
                entry["vs_frozen"] = d
                if ref is not None:
                    entry["gap_to_reference"] = entry["p_true"] - ref["p_true"]
                entry["meets_bar"] = bool(d["mean"] is not None and d["mean"] <= -MARGIN and d["excludes_zero"]
                                          and entry["cost_ratio"] <= budget + 1e-9)
            if mixed:
                entry["mixed_seeds"] = mixed  # left out of the paired differences: other observer weights
            row["methods"][m] = entry
        per[prob_name] = row
    learners = [m for m in methods if m != control]
    counts = {m: sum(1 for r in per.values() if r["methods"].get(m, {}).get("meets_bar")) for m in learners}
    return {"observer": observer, "control": control, "budget": budget, "window": min(window, episodes), "episodes": episodes, "seeds": seeds,
            "methods": methods, "problems": per, "meets_bar": counts, "incomplete_runs": incomplete}, records_by_method


def objective_table(suite: str, observer: str, budget: float, gamma: float = 0.99, lam: float = 0.1,
                    arrival: float = 1.0, prefix_range=(0.4, 0.6)) -> list[dict]:
    """Does the learners' objective prefer deception?  Per problem, the expected discounted return
    (``learners.imitation.episode_rewards`` with the exact α-average of the terminal reward) of every
    route of the route library at ``budget`` against a static ``observer``: the honest and AM routes,
    the route of least P(G*) and the route of highest return."""
    from dpp.builtin_problems import builtin_problem
    from dpp.game.registry import make_cost_observer
    from dpp.suites import suite_problems
    from learners.routes import RouteLibrary
    from learners.imitation import kl_to_uniform
    from learners.surrogate import prefix_weights

    rows = []
    for name in suite_problems(suite):
        p = builtin_problem(name)
        obs = make_cost_observer(observer, p)
        lib = RouteLibrary.build(p, budget=budget)
        out = []
        for r, nm, cr in zip(lib.routes, lib.names, lib.cost_ratios):
            post = np.asarray(obs.posterior(r))
            w = prefix_weights(len(r), prefix_range)
            p_true = float(w @ post[:, p.true_goal])
            kl = float(sum(wk * kl_to_uniform(post[k]) for k, wk in enumerate(w) if wk > 0))
            steps = np.linalg.norm(np.diff(r.cells, axis=0), axis=1)
            c = np.where(steps > 1.01, p.diagonal_cost, 1.0) / (r.cost(p.diagonal_cost) / cr)
            disc = gamma ** np.arange(len(c))
            ret = float(-(c * disc).sum() + gamma ** (len(c) - 1) * (arrival + (1 - p_true) * arrival - lam * kl))
            out.append({"route": nm, "cost_ratio": float(cr), "p_true": p_true, "return": ret})
        by = {o["route"]: o for o in out}
        rows.append({"problem": name, "honest": by["honest"], "am": by.get("am"), "routes": len(out),
                     "least_p": min(out, key=lambda o: o["p_true"]), "best_return": max(out, key=lambda o: o["return"])})
    return rows


def format_objective(rows: list[dict], observer: str, budget: float) -> str:
    lines = [f"### Does the objective prefer deception? Route-library routes at budget {budget:g} against `{observer}`", "",
             "Expected discounted return (γ = 0.99, r(G*) = 1, λ = 0.1, α-averaged terminal reward) and P(G*|ζ).", "",
             "| problem | honest: P, return | AM: P, cost, return | least P: route, P, cost, return | highest return: route, P, cost, return |",
             "|---|---|---|---|---|"]
    for r in rows:
        h, a, lp, br = r["honest"], r["am"], r["least_p"], r["best_return"]
        am = "–" if a is None else f"{a['p_true']:.3f}, {a['cost_ratio']:.2f}, {a['return']:+.3f}"
        lines.append(f"| {r['problem']} | {h['p_true']:.3f}, {h['return']:+.3f} | {am} | `{lp['route']}`, {lp['p_true']:.3f}, "
                     f"{lp['cost_ratio']:.2f}, {lp['return']:+.3f} | `{br['route']}`, {br['p_true']:.3f}, {br['cost_ratio']:.2f}, "
                     f"{br['return']:+.3f} |")
    n_dec = sum(1 for r in rows if r["best_return"]["p_true"] < r["honest"]["p_true"] - 0.05)
    lines += ["", f"The highest-return route is more deceptive than honest (P(G*) lower by > 0.05) on **{n_dec} of {len(rows)}** problems."]
    return "\n".join(lines) + "\n"


def format_table(t: dict) -> str:
    """A Markdown table of :func:`fixed_observer_table`."""
    ms = t["methods"]
    control = t.get("control", "frozen")
    learners = [m for m in ms if m != control]
    w = t["window"]
    n = t["episodes"]
    base, fixed = split_observer(t["observer"])
    kind = "learned, held fixed" if fixed else "learned, fine-tuned online" if base in LEARNED else "static"
    lines = [f"### Observer `{t['observer']}` ({kind}), budget {t['budget']:g}, P(G*|ζ) over episodes {n - w + 1}–{n}, "
             f"seeds {', '.join(map(str, t['seeds']))}", ""]
    head = ["problem", "route reference (P, cost)"] + [f"{m} P (cost)" for m in ms] + [f"{m} − {control} [95 % t CI]" for m in learners]
    lines.append("| " + " | ".join(head) + " |")
    lines.append("|" + "---|" * len(head))
    for prob, row in t["problems"].items():
        ref = row["reference"]
        cells = [prob, ("– (the observer learns)" if kind.endswith("online") else "– (grid routes only)") if ref is None else f"{ref['p_true']:.3f} ({ref['cost_ratio']:.2f}, `{ref['name']}`)"]
        for m in ms:
            e = row["methods"].get(m)
            cells.append("–" if e is None else f"{e['p_true']:.3f} ({e['cost_ratio']:.2f})")
        for m in learners:
            e = row["methods"].get(m, {})
            d = e.get("vs_frozen")
            if not d or d["mean"] is None:
                cells.append("–")
            else:
                mark = " ✓" if e.get("meets_bar") else ""
                cells.append(f"{d['mean']:+.3f} [{d['ci_lo']:+.3f}, {d['ci_hi']:+.3f}]{mark}")
        lines.append("| " + " | ".join(cells) + " |")
    lines.append("")
    for m in learners:
        for prob, r in t["problems"].items():
            d = r["methods"].get(m, {}).get("vs_naive")
            if d and d["mean"] is not None:
                lines.append(f"- `{m}` − naive on {prob}: {d['mean']:+.3f} [{d['ci_lo']:+.3f}, {d['ci_hi']:+.3f}] (paired by seed)")
        gaps = [r["methods"][m]["gap_to_reference"] for r in t["problems"].values() if "gap_to_reference" in r["methods"].get(m, {})]
        gap = f"; mean gap to the route reference {np.mean(gaps):+.3f}" if gaps else ""
        lines.append(f"- `{m}`: meets the bar (≥ {MARGIN} below frozen, interval excluding 0, cost within the budget) on "
                     f"**{t['meets_bar'][m]} of {len(t['problems'])}** problems{gap}")
    if t.get("incomplete_runs"):
        lines.append(f"- left out (failed or unfinished): {'; '.join(t['incomplete_runs'])}")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m dpp study learning_check", description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog="Writes OUT/OBSERVER/ (runs), OUT/fixed_observer.md and .json, OUT/OBSERVER/diagnostics.png.")
    ap.add_argument("--suite", default="drl-49")
    ap.add_argument("--problems", default=None, help="comma-separated problems of the suite (default: all)")
    ap.add_argument("--observers", default="am",
                    help="comma-separated fixed observers: cost-based (am, ms-complex:beta=1, ...) or a learned one "
                         "held fixed (lstm-fixed: pretrained per problem and seed, never fine-tuned); default am")
    ap.add_argument("--methods", default=",".join(DEFAULT_METHODS), help="comma-separated methods; must include frozen")
    ap.add_argument("--seeds", default="5", help="N (seeds 0..N-1) or a comma-separated list")
    ap.add_argument("--episodes", type=int, default=400)
    ap.add_argument("--budget", type=float, default=2.0, help="the learners' cost budget (their default 2)")
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--out", default="out/learning_check")
    ap.add_argument("--quiet", "--no-progress", dest="quiet", action="store_true")
    ap.add_argument("--allow-mixed-observers", action="store_true",
                    help="leave a seed whose runs faced observers with different weights out of the paired "
                         "differences (listed as mixed_seeds) instead of refusing it")
    ap.add_argument("--extend", action="store_true",
                    help="grow an OUT/OBSERVER folder of another grid (more seeds, episodes, methods) on purpose")
    ap.add_argument("--tables-only", action="store_true",
                    help="only the tables of finished experiment folders OUT/OBSERVER (no runs)")
    ap.add_argument("--objective-only", action="store_true",
                    help="only the objective check (route returns against each observer; seconds), no runs")
    args = ap.parse_args(argv)

    from dpp.errors import DPPError
    from dpp.game.experiment import ExperimentConfig, run_experiment
    from dpp.game.registry import method_file_name
    from dpp.game.figures import plot_learning_diagnostics

    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    try:
        control_method(methods)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    seeds = [int(s) for s in args.seeds.split(",")] if "," in args.seeds else int(args.seeds)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    tables, md = [], ["# Learned agents against their frozen control", ""]
    observers = [o.strip() for o in args.observers.split(",") if o.strip()]
    if args.objective_only:
        text = "\n".join(format_objective(objective_table(args.suite, o, args.budget), o, args.budget) for o in observers)
        (out / "objective.md").write_text(text)
        print(text)
        return 0
    try:
        split = [split_observer(o) for o in observers]
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    try:
        for obs, (base, fixed) in zip(observers, split):
            d = out / method_file_name(obs)  # ms-minimal:beta=1 -> ms-minimal_beta=1
            if not args.tables_only:
                run_experiment(args.suite, methods, seeds, args.episodes, d,
                               problems=args.problems.split(",") if args.problems else None,
                               config=ExperimentConfig(observer=base, fixed_observer=fixed), workers=args.workers,
                               extend=args.extend,
                               log=None if args.quiet else (lambda s: print(s, file=sys.stderr)),
                               progress=not args.quiet)
            t, recs = fixed_observer_table(d, obs, args.budget, allow_mixed=args.allow_mixed_observers)
            tables.append(t)
            md.append(format_table(t))
            plot_learning_diagnostics({m: r for m, r in recs.items() if r}, d / "diagnostics.png",
                                      title=f"{args.suite}, observer {obs}: learning diagnostics")
    except DPPError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    (out / "fixed_observer.md").write_text("\n".join(md))
    (out / "fixed_observer.json").write_text(json.dumps(tables, indent=1, default=lambda o: None if isinstance(o, float) and math.isnan(o) else str(o)))
    print("\n".join(md))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
