"""Which observer did the two runs of each committed pair face?  Fingerprints and re-paired effects (issue 31 item 5).

The committed runs of ``results/learning/`` and ``results/paper/`` were recorded before run headers named
the observer's weights (``observer_weights_sha256``): their pairs share the configuration key
``observer_hash``, which gives equal weights only on one machine with one set of versions.  This script
reads only committed files and

1. compares the *weight fingerprints* the committed files do hold, per (problem, seed): the rational-observer
   check's figures (computed from the pretrained weights; ``observer_argmax_agreement``, ``observer_ece``,
   ...), episode 0's P(G*|ζ) before any observer update (``ep0_p_true_alpha``), and runs that two folders
   made twice (their window means);
2. classifies every pair of the re-paired comparisons by where its two runs come from (``source`` of the
   studies' ``runs.csv``): ``b`` one folder (one pretraining, one cache file), ``b-copy`` two folders of
   which one's observer cache is a copy of the other's (the same files), ``c`` two folders that
   pretrained separately (configuration only);
3. recomputes the small effects (DeMP − naive, DeMP − its β = 0 control, the M ablation, M = 8 on
   ``drl-100``) on the pairs of class ``b`` only, with the studies' own functions
   (:func:`dpp.studies.learning_claims.paired`, :func:`dpp.studies.m_ablation.ablation`,
   :func:`dpp.studies.m8_check.check`), beside the committed pairing (every pair).

Usage, in a checkout (it reads the committed ``results/``): ``python -m dpp study pairing_audit [--write DIR]``
(prints the tables; ``--write`` writes ``recompute.md`` and ``recompute.json`` there).  Nothing is run.
``--replicate FOLDER`` summarises instead a one-folder rerun of DeMP at M = 1 and M = 2 (``PAIRING.md``'s
replicate), paired by the weights its run headers record.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import tarfile
from pathlib import Path

from dpp.fileio import to_plain
from dpp.studies import learning_claims as lc
from dpp.studies import m8_check, m_ablation

#: The repository root (the committed results are read from ROOT/results).
ROOT = Path(__file__).resolve().parents[2]
R = ROOT / "results"

DEMP = "demp:profile=adaptive:meta_query=next"
NAIVE = "naive:profile=adaptive"
BETA0 = DEMP + ":beta=0"
M8 = DEMP + ":M=8"
WINDOWS = ("1-50", "151-200", "351-400", "all")

#: Folders whose observer cache was a copy of another folder's (the runners pretrained none): the
#: compute amendment of ``M-ABLATION.md`` (folder C = a copy of folder B's observers) and the runs section
#: of ``M8-DRL100.md`` (each M = 8 runner's cache a copy of the ``drl-100`` evaluation folder's).
CACHE_COPIED_FROM = {"eval400c": "eval400b", "m8_100_d1": "eval100", "m8_100_d2": "eval100",
                     "m8_100_d3": "eval100", "m8_100_d4": "eval100"}

#: The check's figures a run header records (``observers.cache.CHECK_SUMMARY_KEYS``, flattened by the runner).
CHECK_FIGURES = ("observer_argmax_agreement", "observer_min_kind_agreement", "observer_entropy_spearman",
                 "observer_entropy_kendall", "observer_tv_distance", "observer_ece")


def folder_of(source: str) -> str:
    """A short name of the folder a run came from (``source`` of a study's ``runs.csv``)."""
    s = source.strip()
    if s.startswith("results/"):
        return s.rsplit("/", 1)[0]  # a committed grid's runs.csv: its folder
    if "(" in s:  # "EVAL_A (out/eval400/lstm)"
        s = s.split("(", 1)[1].rstrip(")")
    parts = [p for p in s.split("/") if p]
    return parts[-2] if parts and parts[-1] == "lstm" else parts[-1]


def pair_class(fa: str, fb: str) -> str:
    """``b`` (one folder), ``b-copy`` (one folder's cache copied from the other's) or ``c`` (configuration only)."""
    if fa == fb:
        return "b"
    if CACHE_COPIED_FROM.get(fa, fa) == CACHE_COPIED_FROM.get(fb, fb):
        return "b-copy"
    return "c"


def load_runs(path: Path) -> dict:
    """:func:`learning_claims.runs_from_csv` with each run's folder (its ``source`` column) and CPU seconds."""
    runs = lc.runs_from_csv(path)
    with open(path, newline="") as fh:
        for row in csv.DictReader(fh):
            r = runs[(row["method"], row["problem"], int(row["seed"]))]
            r["source"] = row.get("source") or str(path.relative_to(ROOT))
            r["folder"] = folder_of(r["source"])
            r["cpu_s"] = lc._float(row.get("cpu_s"))
    return runs


def classes(runs: dict, a: str, b: str) -> dict:
    """``{(problem, seed): class}`` of the pairs of methods ``a`` and ``b``."""
    keys = sorted({(p, s) for m, p, s in runs if m == a} & {(p, s) for m, p, s in runs if m == b})
    return {k: pair_class(runs[(a, *k)]["folder"], runs[(b, *k)]["folder"]) for k in keys}


def only(runs: dict, keep: set) -> dict:
    return {k: v for k, v in runs.items() if (k[1], k[2]) in keep}


def repaired(runs: dict, a: str, b: str, value) -> dict:
    """``a − b`` paired over every pair (as committed) and over the class-``b`` pairs only."""
    cls = classes(runs, a, b)
    count = {c: sum(v == c for v in cls.values()) for c in ("b", "b-copy", "c")}
    same = {k for k, c in cls.items() if c == "b"}
    return {"a": a, "b": b, "classes": count, "committed": lc.paired(runs, a, b, value),
            "one_folder": lc.paired(only(runs, same), a, b, value) if same else None}


def fingerprints() -> dict:
    """The weight fingerprints of the committed files, compared across folders."""
    def rows(rel):
        with open(R / rel, newline="") as fh:
            return list(csv.DictReader(fh))

    def checks(rel):
        return {(r["problem"], int(r["seed"])): tuple(r[k] for k in CHECK_FIGURES) for r in rows(rel)}

    paper, paper_m = checks("paper/experiments/drl-49/runs.csv"), checks("paper/experiments/ablation-M/runs.csv")
    lstm, fixed = checks("learning/lstm/runs.csv"), checks("learning/fixed/lstm-fixed-runs.csv")
    i_arg, i_ece = CHECK_FIGURES.index("observer_argmax_agreement"), CHECK_FIGURES.index("observer_ece")
    out: dict = {}
    # the check's argmax agreement and ECE do not change between check versions 2 (lstm/) and 3 (lstm-fixed):
    # the same observers, checked by both, give the same figures to every digit
    out["check_v2_vs_v3"] = {"cells": len(lstm), "argmax_and_ece_equal": sum(
        lstm[k][i_arg] == fixed[k][i_arg] and lstm[k][i_ece] == fixed[k][i_ece] for k in lstm)}
    out["paper_drl49_vs_paper_ablationM"] = {"cells": len(paper_m), "all_figures_equal": sum(paper[k] == paper_m[k] for k in paper_m)}
    diffs = {k: (float(paper[k][i_arg]) - float(fixed[k][i_arg]), float(paper[k][i_ece]) - float(fixed[k][i_ece]))
             for k in sorted(fixed)}
    out["paper_drl49_vs_lstm_fixed"] = {
        "cells": len(diffs), "argmax_differs": sum(d[0] != 0 for d in diffs.values()),
        "ece_differs": sum(d[1] != 0 for d in diffs.values()),
        "ece_differs_by_more_than_1e-6": sum(abs(d[1]) > 1e-6 for d in diffs.values()),
        "abs_ece_difference_min": min(abs(d[1]) for d in diffs.values()),
        "abs_ece_difference_max": max(abs(d[1]) for d in diffs.values()),
        "abs_argmax_difference_max": max(abs(d[0]) for d in diffs.values()),
        "per_cell": {f"{p} seed {s}": {"argmax": d[0], "ece": d[1]} for (p, s), d in diffs.items()}}
    # episode 0 before any observer update: the imitation policy's first walk scored by the pretrained observer
    ep0 = lambda rel: {(r["method"], r["problem"], int(r["seed"])): r["ep0_p_true_alpha"] for r in rows(rel)}  # noqa: E731
    e_lstm, e_fixed = ep0("learning/lstm/runs.csv"), ep0("learning/fixed/lstm-fixed-runs.csv")
    out["lstm_vs_lstm_fixed_ep0"] = {"runs": len(e_lstm), "equal": sum(e_lstm[k] == e_fixed.get(k) for k in e_lstm)}
    e_paper = ep0("paper/experiments/drl-49/runs.csv")
    near = [abs(float(e_paper[("naive", p, s)]) - float(e_fixed[("frozen", p, s)])) for (_, p, s) in e_fixed if _ == "frozen"]
    out["paper_naive_vs_lstm_fixed_frozen_ep0"] = {"cells": len(near), "equal": sum(d == 0 for d in near),
                                                  "within_1e-6": sum(d <= 1e-6 for d in near),
                                                  "over_0.01": sum(d > 0.01 for d in near), "max_abs": max(near)}
    # the paper grid's pirate studies (one study folder): every method of a seed with one observer's check
    with tarfile.open(R / "paper/pirates.tar.xz", "r:xz") as tar:
        studies = [json.load(tar.extractfile(m)) for m in tar.getmembers() if m.isfile() and m.name.endswith(tuple(f"-seed{i}.json" for i in range(10)))]
    per_seed: dict = {}
    for d in studies:
        c = d["observer_check"]
        per_seed.setdefault(d["identity"]["seed"], set()).add((d["observer_hash"], c.get("argmax_agreement"), c.get("ece")))
    out["paper_pirates"] = {"studies": len(studies), "seeds": len(per_seed),
                            "seeds_with_one_observer": sum(len(v) == 1 for v in per_seed.values())}
    # the 200-episode grid of lstm/ against the first 200 episodes of the evaluation folders' runs
    ev = {(r["method"], r["problem"], int(r["seed"])): r for r in rows("learning/eval/runs.csv")}
    short = {(r["method"], r["problem"], int(r["seed"])): r for r in rows("learning/lstm/runs.csv")}
    same = [k for k, r in short.items() if k in ev and all(r[f"p_true_{w}"] == ev[k][f"p_true_{w}"] for w in ("1-50", "151-200"))]
    out["lstm_vs_eval_first_200"] = {"runs": len(short), "equal": len(same),
                                     "folders": sorted({folder_of(ev[k]["source"]) for k in same})}
    return out


def effects() -> dict:
    out: dict = {}
    late = lambda r: r["p_true"]["351-400"]  # noqa: E731
    for suite, rel in (("drl-49", "learning/eval/runs.csv"), ("drl-100", "learning/eval-drl-100/runs.csv")):
        runs = load_runs(R / rel)
        rows = []
        for a, b in ((DEMP, NAIVE), (DEMP, BETA0), (DEMP, "frozen"), (NAIVE, "frozen"),
                     (DEMP, "honest"), (DEMP, "am"), (DEMP, "deam"), (DEMP, "naive"), ("demp", "frozen"), ("demp", NAIVE),
                     ("demp", "naive")):
            for w in WINDOWS:
                rows.append({**repaired(runs, a, b, lambda r, w=w: r["p_true"][w]), "metric": f"P(G*) {w}"})
            rows.append({**repaired(runs, a, b, lambda r: r["cost_ratio"]), "metric": "cost ratio"})
        out[suite] = rows
    # the M ablation: each comparison over every pair (as committed) and over its class-b pairs (both runs in
    # one folder: drl-24's M = 1, 4, 8 are in folder C, its M = 2, naive and frozen in folder B)
    runs = load_runs(R / "learning/ablation-M/runs.csv")
    name = {m: m_ablation.m_method(DEMP, m) for m in (1, 2, 4, 8)}
    comps = {"M1 - naive": (name[1], NAIVE, late), "M2 - M1": (name[2], name[1], late),
             "M4 - M1": (name[4], name[1], late), "M8 - M1": (name[8], name[1], late),
             "M8 - M4": (name[8], name[4], late), "M8 - M2": (name[8], name[2], late),
             "CPU s, M8 - M2": (name[8], name[2], lambda r: r.get("cpu_s"))}
    for m in (1, 2, 4, 8):
        comps[f"M{m} - naive"] = (name[m], NAIVE, late)
        comps[f"M{m} - frozen"] = (name[m], "frozen", late)
    rows = {k: repaired(runs, a, b, v) for k, (a, b, v) in comps.items()}
    ver: dict = {}
    for which in ("committed", "one_folder"):
        g = lambda k: rows[k][which]  # noqa: E731
        ver[which] = {"1. M1 approximates naive": m_ablation.equivalence_verdict(g("M1 - naive"), 0.05),
                      "2. larger M maintains or improves": m_ablation.verdict([g("M2 - M1"), g("M4 - M1"), g("M8 - M1")], -1),
                      "3. an intermediate M is best (M8 - M4)": m_ablation.verdict([g("M8 - M4")], +1),
                      "4. larger M costs more (CPU)": m_ablation.verdict([g("CPU s, M8 - M2")], +1)}
    out["m_ablation"] = {"comparisons": rows, "verdicts": ver}
    # M = 8 on drl-100: every M = 8 run is in a folder whose cache was copied from the evaluation folder's
    for name, rel in (("m8_first", "learning/m8-drl100/runs.csv"), ("m8_second", "learning/m8-drl100-5seeds/runs.csv")):
        runs = load_runs(R / rel)
        res = m8_check.check(runs, M8, DEMP, NAIVE, "frozen")
        out[name] = {"n_pairs": res["n_pairs"], "H1": res["H1"], "H2": res["H2"], "also": res["also"],
                     "classes": {f"{a} vs {b}": {c: sum(v == c for v in classes(runs, a, b).values())
                                                 for c in ("b", "b-copy", "c")}
                                 for a, b in ((M8, DEMP), (M8, NAIVE), (M8, "frozen"), (DEMP, NAIVE))}}
    return out


def _fmt(r: dict | None) -> str:
    if not r or r.get("mean") is None:
        return "–"
    return f"{r['mean']:+.3f} [{r['ci_lo']:+.3f}, {r['ci_hi']:+.3f}] (n = {r['n']})"


def markdown(fp: dict, ef: dict) -> str:
    lab = lambda m: lc.label(m)  # noqa: E731
    lines = ["# Re-paired: the committed pairs by where their observers come from", "",
             "Made by `python -m dpp study pairing_audit --write results/learning/pairing` from the committed "
             "`runs.csv` files only (nothing run). Classes: **b** both runs in one folder (one pretraining, one cache "
             "file), **b-copy** two folders, one's observer cache a copy of the other's, **c** two folders that pretrained "
             "separately (configuration only). Intervals: 95 % Student-t over the pairs (`dpp.stats.paired_t_interval`).", "",
             "## Weight fingerprints", ""]
    f = fp
    lines += [
        f"- check figures, version 2 (`lstm/`) against version 3 (`fixed/lstm-fixed-runs.csv`), same observers: argmax "
        f"agreement and ECE equal to every digit on {f['check_v2_vs_v3']['argmax_and_ece_equal']} of {f['check_v2_vs_v3']['cells']}",
        f"- `results/paper/experiments/drl-49` against `ablation-M` of the same grid: every check figure equal on "
        f"{f['paper_drl49_vs_paper_ablationM']['all_figures_equal']} of {f['paper_drl49_vs_paper_ablationM']['cells']}",
        f"- `results/paper/experiments/drl-49` (2026-12-17) against `fixed/lstm-fixed-runs.csv` (2026-12-18), the same "
        f"`observer_hash` on all {f['paper_drl49_vs_lstm_fixed']['cells']}: ECE differs on {f['paper_drl49_vs_lstm_fixed']['ece_differs']} "
        f"(by more than 1e-6 on {f['paper_drl49_vs_lstm_fixed']['ece_differs_by_more_than_1e-6']}; "
        f"|Δ| {f['paper_drl49_vs_lstm_fixed']['abs_ece_difference_min']:.1e} … {f['paper_drl49_vs_lstm_fixed']['abs_ece_difference_max']:.3f}), "
        f"argmax agreement on {f['paper_drl49_vs_lstm_fixed']['argmax_differs']} (up to {f['paper_drl49_vs_lstm_fixed']['abs_argmax_difference_max']:.3f})",
        f"- episode 0 before any observer update, `lstm/` against `lstm-fixed`: equal on {f['lstm_vs_lstm_fixed_ep0']['equal']} "
        f"of {f['lstm_vs_lstm_fixed_ep0']['runs']} runs; paper-profile naive (paper grid) against frozen (`lstm-fixed`), the "
        f"same θ(0) walk: equal on {f['paper_naive_vs_lstm_fixed_frozen_ep0']['equal']} of {f['paper_naive_vs_lstm_fixed_frozen_ep0']['cells']}, "
        f"within 1e-6 on {f['paper_naive_vs_lstm_fixed_frozen_ep0']['within_1e-6']}, apart by more than 0.01 on "
        f"{f['paper_naive_vs_lstm_fixed_frozen_ep0']['over_0.01']} (largest |Δ| {f['paper_naive_vs_lstm_fixed_frozen_ep0']['max_abs']:.3f})",
        f"- the paper grid's pirate studies (`paper/pirates.tar.xz`): {f['paper_pirates']['studies']} studies, every method of a seed "
        f"with one observer hash and one check on {f['paper_pirates']['seeds_with_one_observer']} of {f['paper_pirates']['seeds']} seeds",
        f"- `lstm/` (200 episodes) against the first 200 episodes of the evaluation grid's runs: windows 1–50 and "
        f"151–200 equal on {f['lstm_vs_eval_first_200']['equal']} of {f['lstm_vs_eval_first_200']['runs']} runs "
        f"({', '.join(f['lstm_vs_eval_first_200']['folders'])})", ""]
    for suite in ("drl-49", "drl-100"):
        lines += [f"## `{suite}` evaluation: every pair as committed, and the class-b pairs only", "",
                  "| comparison | metric | pairs b / b-copy / c | committed | class b only |", "|---|---|---|---|---|"]
        for r in ef[suite]:
            c = r["classes"]
            lines.append(f"| {lab(r['a'])} − {lab(r['b'])} | {r['metric']} | {c['b']} / {c['b-copy']} / {c['c']} | "
                         f"{_fmt(r['committed'])} | {_fmt(r['one_folder'])} |")
        lines.append("")
    m = ef["m_ablation"]
    lines += ["## The M ablation (`ablation-M/runs.csv`), P(G*) over 351–400 unless named", "",
              "| comparison | pairs b / b-copy / c | every pair (as committed) | class b only |", "|---|---|---|---|"]
    for k, r in m["comparisons"].items():
        c = r["classes"]
        lines.append(f"| {k.replace(' - ', ' − ')} | {c['b']} / {c['b-copy']} / {c['c']} | {_fmt(r['committed'])} | {_fmt(r['one_folder'])} |")
    lines += ["", "| claim (rule of `M-ABLATION.md`) | every pair | class b only |", "|---|---|---|"]
    for k in m["verdicts"]["committed"]:
        lines.append(f"| {k} | **{m['verdicts']['committed'][k]}** | **{m['verdicts']['one_folder'][k]}** |")
    lines.append("")
    for name, title in (("m8_first", "seeds 0–2"), ("m8_second", "seeds 0–4")):
        r = ef[name]
        lines += [f"## M = 8 on `drl-100`, {title} (`{'m8-drl100' if name == 'm8_first' else 'm8-drl100-5seeds'}/runs.csv`)", "",
                  "Pairs by class: " + "; ".join(f"{k}: " + ", ".join(f"{c} {n}" for c, n in v.items()) for k, v in r["classes"].items()), "",
                  f"- H1 M8 − M2, 351–400: {_fmt(r['H1']['result'])} **{r['H1']['verdict']}**",
                  "- H2 M8 − naive: " + "; ".join(f"{w} {_fmt(x)}" for w, x in r["H2"]["results"].items()) + f" **{r['H2']['verdict']}**",
                  f"- M8 − frozen: {_fmt(r['also']['large_minus_frozen'])}; cost ratio M8 − M2 {_fmt(r['also']['cost_large_minus_base'])}",
                  "- no pair has both runs in one folder: no class-b recomputation", ""]
    return "\n".join(lines)


def replicate(folder: Path) -> dict:
    """M2 − M1 (and per seed) in one experiment folder run afresh, paired by the weights its headers record."""
    runs, pairing = lc.pair_by_observer(lc.runs_from_experiment(folder))
    m1, m2 = m_ablation.m_method(DEMP, 1), DEMP
    seeds = sorted({(p, s) for m, p, s in runs if m == m1} & {(p, s) for m, p, s in runs if m == m2})
    return {"folder": str(folder), "pairing": {k: pairing[k] for k in ("n_by_weights", "n_by_configuration_only", "n_mixed")},
            "M2 - M1": {w: lc.paired(runs, m2, m1, lambda r, w=w: r["p_true"][w]) for w in WINDOWS},
            "per_seed": {f"{p} seed {s}": {"M1": runs[(m1, p, s)]["p_true"]["351-400"], "M2": runs[(m2, p, s)]["p_true"]["351-400"],
                                           "weights": runs[(m2, p, s)]["observer_weights_sha256"]} for p, s in seeds},
            "cpu_s": {m: [runs[(m, p, s)]["cpu_s"] for p, s in seeds] for m in (m1, m2)},
            "combined": combined(runs, m1, m2)}


def combined(fresh: dict, m1: str, m2: str) -> dict:
    """The M ablation's claim 2 on pairs that share their weights: the committed class-``b`` pairs of each
    comparison, with the committed pairs of the problems the one-folder rerun covers replaced by the rerun's
    (M2 − M1 only: the rerun has M = 1 and M = 2; M4 − M1 and M8 − M1 are class ``b`` on every pair already).

    Each pair still faces one observer (the rerun's pairs by their recorded weights, the committed ones by
    one folder's cache); different pairs face different draws, as in every paired comparison here."""
    late = lambda r: r["p_true"]["351-400"]  # noqa: E731
    committed = load_runs(R / "learning/ablation-M/runs.csv")
    name = {m: m_ablation.m_method(DEMP, m) for m in (1, 2, 4, 8)}
    redone = {p for _, p, _ in fresh}
    cls = classes(committed, name[2], name[1])
    keep = {k for k, c in cls.items() if c == "b" and k[0] not in redone}
    runs = {k: v for k, v in only(committed, keep).items() if k[0] in (name[1], name[2])}
    runs.update({k: v for k, v in fresh.items() if k[0] in (m1, m2)})
    m21 = lc.paired(runs, m2, m1, late)
    others = {f"M{m} - M1": repaired(committed, name[m], name[1], late)["one_folder"] for m in (4, 8)}
    return {"pairs_committed_class_b": len(keep), "pairs_rerun": len({(p, s) for m, p, s in fresh if m == m1}
                                                                      & {(p, s) for m, p, s in fresh if m == m2}),
            "M2 - M1": m21, **others,
            "2. larger M maintains or improves": m_ablation.verdict([m21, others["M4 - M1"], others["M8 - M1"]], -1)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m dpp study pairing_audit", description=__doc__.split("\n\n")[0])
    ap.add_argument("--write", metavar="DIR", help="write recompute.md and recompute.json there")
    ap.add_argument("--replicate", metavar="FOLDER", help="only summarise a one-folder rerun of M1 and M2 "
                    "(printed as JSON; with --write also written to DIR/replicate.json)")
    args = ap.parse_args(argv)
    if args.replicate:
        res = to_plain(replicate(Path(args.replicate)), nan_as_none=True, unknown=None)
        text = json.dumps(res, indent=1, sort_keys=True)
        print(text)
        if args.write:
            Path(args.write, "replicate.json").write_text(text + "\n", encoding="utf-8")
        return 0
    fp, ef = fingerprints(), effects()
    text = markdown(fp, ef)
    print(text)
    if args.write:
        out = Path(args.write)
        out.mkdir(parents=True, exist_ok=True)
        (out / "recompute.md").write_text(text + "\n", encoding="utf-8")
        (out / "recompute.json").write_text(json.dumps(to_plain({"fingerprints": fp, "effects": ef}, nan_as_none=True, unknown=None),
                                                       indent=1, sort_keys=True) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
