"""DeMP at a larger M on fresh data: the hypotheses of ``results/learning/M8-DRL100.md``.

The M ablation on ``drl-49`` (``dpp/studies/m_ablation.py``) found, post hoc, DeMP at M = 8 below the naive
adapter in every window and explained the effect of M by the share of episodes walked with θ(0).  This
script judges those hypotheses on experiment folders of *another* grid that hold DeMP at the larger M
beside the evaluated DeMP (M = 2), naive and frozen, paired by (problem, seed) run (the observers of every
pair are checked by weights, else by configuration: ``learning_claims.pair_by_observer``; a pair of
different weights is refused, or left out and listed with ``--allow-mixed-observers``), 95 % Student-t
intervals:

- H1: larger M − M2 over episodes 351–400 below 0 (held / contradicted / not shown);
- H2: larger M − naive below 0 in every window (1–50, 151–200, 351–400);
- H3: the adapted episodes of the two M recognised alike (difference within ±``--margin``), and in each
  the θ(0) episodes recognised more than the adapted ones (θ(0) − adapted within a run, above 0).

Writes ``OUT/m8.md``, ``OUT/m8.json`` and ``OUT/runs.csv`` (every run used).

Example::

    python -m dpp study m8_check --experiment out/eval-drl-100/lstm --experiment out/m8-a/lstm \\
        --experiment out/m8-b/lstm --out results/learning/m8-drl100
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from dpp.game.protocol import read_records
from dpp.stats import paired_t_interval
from dpp.studies import m_ablation as _mab

__all__ = ["check", "main"]

WINDOWS = ("1-50", "151-200", "351-400")


def check(runs: dict, large: str, base: str, naive: str, frozen: str, margin: float = 0.05) -> dict:
    """The three hypotheses on ``runs`` (``{(method, problem, seed): run}``), over the (problem, seed)
    pairs where all four methods finished."""
    need = [large, base, naive, frozen]
    keep = set.intersection(*[{(p, s) for (m, p, s) in runs if m == meth} for meth in need])
    runs = {k: v for k, v in runs.items() if (k[1], k[2]) in keep and k[0] in need}
    late = lambda r: r["p_true"].get("351-400")  # noqa: E731
    out: dict = {"pairs": sorted(keep), "n_pairs": len(keep), "methods": {"large": large, "base": base,
                                                                            "naive": naive, "frozen": frozen}}
    h1 = _mab.paired(runs, large, base, late)
    h2 = [_mab.paired(runs, large, naive, lambda r, w=w: r["p_true"].get(w)) for w in WINDOWS]
    out["H1"] = {"result": h1, "verdict": _mab.verdict([h1], -1)}
    out["H2"] = {"results": dict(zip(WINDOWS, h2)), "verdict": _mab.verdict(h2, -1)}
    # H3 from the run records: each run's late window split by cycle position
    split = {}
    for (m, p, s), r in runs.items():
        if m in (large, base) and r.get("file") and Path(r["file"]).is_file():
            split[(m, p, s)] = _mab.split_by_cycle([x.p_true for x in read_records(r["file"])[1]], _mab.cycle_length(m))
    pairs = sorted(k for k in keep if (large, *k) in split and (base, *k) in split)
    if pairs:
        adapted = paired_t_interval([split[(large, *k)]["adapted"] for k in pairs],
                                    [split[(base, *k)]["adapted"] for k in pairs])
        within = {lab: paired_t_interval([split[(m, *k)]["theta0"] for k in pairs], [split[(m, *k)]["adapted"] for k in pairs])
                  for lab, m in (("large", large), ("base", base))}
        out["H3"] = {"adapted": adapted, "adapted_verdict": _mab.equivalence_verdict(adapted, margin),
                     "theta0_minus_adapted": within, "theta0_verdict": _mab.verdict(list(within.values()), +1),
                     "margin": margin, "pairs": len(pairs)}
    out["also"] = {"large_minus_frozen": _mab.paired(runs, large, frozen, late),
                   "cost_large_minus_base": _mab.paired(runs, large, base, lambda r: r.get("cost_ratio")),
                   "cost_large_minus_naive": _mab.paired(runs, large, naive, lambda r: r.get("cost_ratio"))}
    out["_runs"] = runs
    return out


def markdown(res: dict, sources: list[str]) -> str:
    f = _mab._fmt
    m = res["methods"]
    lines = [f"# {m['large']} against {m['base']}, naive and frozen", "",
             f"Made by `python -m dpp study m8_check` from {', '.join(f'`{s}`' for s in sources)}: {res['n_pairs']} "
             "(problem, seed) pairs with all four methods; paired by run, 95 % Student-t intervals; hypotheses and "
             "rule as `results/learning/M8-DRL100.md` wrote them before the runs.", "",
             f"- H1 (larger M − M2, 351-400, below 0): {f(res['H1']['result'])} — **{res['H1']['verdict']}**",
             "- H2 (larger M − naive below 0 in every window): "
             + "; ".join(f"{w} {f(r)}" for w, r in res["H2"]["results"].items()) + f" — **{res['H2']['verdict']}**"]
    if "H3" in res:
        h = res["H3"]
        lines.append(f"- H3 (adapted episodes alike, ±{h['margin']}): {f(h['adapted'])} — **{h['adapted_verdict']}**; "
                     "θ(0) − adapted episodes within a run: "
                     + "; ".join(f"{k} {f(v)}" for k, v in h["theta0_minus_adapted"].items())
                     + f" — **{h['theta0_verdict']}** ({h['pairs']} pairs with records)")
    a = res["also"]
    lines += [f"- larger M − frozen (351-400): {f(a['large_minus_frozen'])}; cost ratio − M2 {f(a['cost_large_minus_base'])}, "
              f"− naive {f(a['cost_large_minus_naive'])}"]
    if "pairing" in res:
        lines += _mab._claims.pairing_text(res["pairing"])
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m dpp study m8_check", description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("--experiment", action="append", required=True, metavar="DIR",
                    help="an experiment folder (repeatable; a run is taken from the last folder holding it)")
    ap.add_argument("--large", default=_mab.BASE + ":M=8", help="DeMP at the larger M")
    ap.add_argument("--base", default=_mab.BASE, help="the evaluated DeMP (M = 2)")
    ap.add_argument("--naive", default="naive:profile=adaptive")
    ap.add_argument("--frozen", default="frozen")
    ap.add_argument("--margin", type=float, default=0.05, help="H3's equivalence margin (default 0.05)")
    _mab._claims.add_pairing_arg(ap)
    ap.add_argument("--out", required=True, metavar="DIR")
    args = ap.parse_args(argv)
    runs: dict = {}
    for p in args.experiment:
        runs.update(_mab.runs_from_experiment(Path(p)))
    runs, pairing = _mab._claims.pair_by_observer(runs, args.allow_mixed_observers)
    res = check(runs, args.large, args.base, args.naive, args.frozen, args.margin)
    res["pairing"] = pairing
    if not res["n_pairs"]:
        print("error: no (problem, seed) pair has all four methods finished", file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    _mab.write_outputs(out, "m8", res, lambda r: markdown(r, args.experiment))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
