"""Summarise the runs of ``measure.sh`` (issue 31 item 4): per run the window means of P(G*|ζ), the cost
ratio, the CPU and wall time, the torch capability its header records, and how its records compare with
the first run under the default capability (bit for bit, or from which episode they differ); then the
spread across capabilities (max - min per method and window).

Usage, from the repository root: ``python results/reproducibility/summarize.py OUT [--write DIR]``
(``OUT`` as given to ``measure.sh``; ``--write`` writes ``runs.csv`` and ``summary.json`` there).
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
import sys
from pathlib import Path

import numpy as np

from dpp.game.experiment import RunSpec, run_file
from dpp.game.protocol import read_records

CONDITIONS = ("a1", "a2", "avx2", "default", "deterministic")
#: The capability runs whose spread is the cross-capability tolerance (a2 and deterministic are reruns
#: of a1's capability).
CAPABILITIES = ("a1", "avx2", "default")
METHODS = ("am", "frozen", "demp:profile=adaptive:meta_query=next")
WINDOWS = ((1, 50), (151, 200), (351, 400))
#: The folders of ``pretrain.sh``: the observer pretrained under each capability.
PRETRAININGS = ("pre", "pre-avx2", "pre-default")
#: The settings of ``cost.sh`` (folders ``cost-SETTING-ROUND``).
COST_SETTINGS = ("native", "avx2", "default", "deterministic")


def _plain(record) -> dict:
    d = record.to_dict()
    d.pop("timings")  # wall-clock times: never equal
    return d


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out")
    ap.add_argument("--write", metavar="DIR")
    args = ap.parse_args(argv)
    out = Path(args.out)
    rows, records = [], {}
    for cond in CONDITIONS:
        if not (out / cond / "index.json").is_file():
            continue
        index = json.loads((out / cond / "index.json").read_text())["runs"]
        for method in METHODS:
            spec = RunSpec("drl-22", method, 0)
            header, recs = read_records(run_file(out / cond, spec))
            if len(recs) < 400:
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
                "observer_weights_sha256": header["observer_weights_sha256"],
                **{f"p_true_{a}-{b}": float(p[a - 1:b].mean()) for a, b in WINDOWS},
                "p_true_all": float(p.mean()),
                "cost_ratio": float(np.mean([r.cost_ratio for r in recs])),
                "records_sha256": hashlib.sha256(json.dumps(plain, sort_keys=True).encode()).hexdigest(),
                "cpu_s": index[spec.run_id]["cpu_s"], "wall_s": index[spec.run_id]["wall_s"],
            })
    for row in rows:  # against the first default-capability run
        base = records.get(("a1", row["method"]))
        mine = records[row["condition"], row["method"]]
        diff = [i for i, (x, y) in enumerate(zip(base, mine)) if _plain(x) != _plain(y)]
        same_path = [i for i, (x, y) in enumerate(zip(base, mine)) if not np.array_equal(x.trajectory.cells, y.trajectory.cells)]
        row["bit_identical_to_a1"] = not diff
        row["first_differing_episode"] = diff[0] + 1 if diff else ""
        row["first_differing_path"] = same_path[0] + 1 if same_path else ""
        row["dp_true_episode1_vs_a1"] = float(abs(base[0].p_true - mine[0].p_true))  # the pretrained weights' forward
        row["max_abs_dp_true_vs_a1"] = float(max(abs(x.p_true - y.p_true) for x, y in zip(base, mine)))
    keys = [f"p_true_{a}-{b}" for a, b in WINDOWS] + ["p_true_all", "cost_ratio"]
    spread = {}
    for method in METHODS:
        sel = [r for r in rows if r["method"] == method and r["condition"] in CAPABILITIES]
        if len(sel) >= 2:
            spread[method] = {k: max(r[k] for r in sel) - min(r[k] for r in sel) for k in keys}
            spread[method]["runs"] = [r["condition"] for r in sel]
    cost = {}
    for method in METHODS:
        base = next((r for r in rows if r["condition"] == "a1" and r["method"] == method), None)
        if base:
            cost[method] = {r["condition"]: {"cpu_s": r["cpu_s"], "cpu_vs_a1": r["cpu_s"] / base["cpu_s"]}
                            for r in rows if r["method"] == method}
    bench: dict[str, list] = {}
    for setting in COST_SETTINGS:
        for d in sorted(out.glob(f"cost-{setting}-*/index.json")):
            ((run,),) = [json.loads(d.read_text())["runs"].values()]
            header, _ = read_records(run_file(d.parent, RunSpec("drl-22", METHODS[-1], 0)))
            bench.setdefault(setting, []).append({"folder": d.parent.name, "cpu_s": run["cpu_s"], "wall_s": run["wall_s"],
                                                  "torch_cpu_capability": header["environment"]["torch_cpu_capability"]})
    base_cpu = np.mean([r["cpu_s"] for r in bench.get("native", [])]) if bench.get("native") else None
    cost_bench = {k: {"runs": v, "mean_cpu_s": float(np.mean([r["cpu_s"] for r in v])),
                      "cpu_vs_native": float(np.mean([r["cpu_s"] for r in v]) / base_cpu) if base_cpu else None}
                  for k, v in bench.items()}
    print(json.dumps({k: (round(v["mean_cpu_s"], 1), v["cpu_vs_native"]) for k, v in cost_bench.items()}))
    pretrainings = {}
    for name in PRETRAININGS:
        if not (out / name / "index.json").is_file():
            continue
        index = json.loads((out / name / "index.json").read_text())
        ((key, obs),) = index["observers"].items()
        header, recs = read_records(run_file(out / name, RunSpec("drl-22", "am", 0)))
        entry = {"observer_hash": key, "observer_weights_sha256": obs["observer_weights_sha256"],
                 "torch_cpu_capability": header["environment"]["torch_cpu_capability"],
                 "env": header["environment"]["env"], "pretraining_cpu_s": obs["cpu_s"]}
        if len(recs) >= 400:
            p = np.array([r.p_true for r in recs])
            entry["am"] = {**{f"p_true_{a}-{b}": float(p[a - 1:b].mean()) for a, b in WINDOWS},
                           "cost_ratio": float(np.mean([r.cost_ratio for r in recs]))}
        pretrainings[name] = entry
    print(json.dumps(pretrainings, indent=1))
    summary = {"problem": "drl-22", "seed": 0, "episodes": 400, "methods": list(METHODS), "runs": rows,
               "spread_across_capabilities": spread, "cost_of_the_400_episode_runs": cost,
               "cost_benchmark": {"what": "DeMP (adaptive) 60 episodes per run, settings interleaved, 2 rounds",
                                  "settings": cost_bench},
               "pretrainings": pretrainings}
    w = csv.writer(sys.stdout, lineterminator="\n")
    cols = ["condition", "method", "torch_cpu_capability"] + keys + ["bit_identical_to_a1", "first_differing_episode",
                                                                     "first_differing_path", "dp_true_episode1_vs_a1",
                                                                     "max_abs_dp_true_vs_a1", "cpu_s"]
    w.writerow(cols)
    for r in rows:
        w.writerow([f"{r[c]:.5f}" if isinstance(r[c], float) else r[c] for c in cols])
    print(json.dumps(spread, indent=1))
    if args.write:
        d = Path(args.write)
        with open(d / "runs.csv", "w", newline="") as fh:
            cw = csv.DictWriter(fh, fieldnames=list(rows[0]), lineterminator="\n")
            cw.writeheader()
            cw.writerows(rows)
        (d / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
