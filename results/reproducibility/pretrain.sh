#!/usr/bin/env bash
# Issue 31 item 4: pretrain the observer of drl-22, seed 0 (the configuration of the committed drl-49
# grids: observer_hash 5fc56a2d28b79247b4366870) under the default torch CPU capability (OUT/pre: the
# observer that measure.sh reruns against: one AM episode) and under AVX2 and DEFAULT, to see whether
# pretraining itself depends on the capability (there AM runs all 400 episodes: against one observer AM's
# window means hardly depend on the capability, so they tell the weights apart by their effect).
# From the repository root: bash results/reproducibility/pretrain.sh OUT
set -euo pipefail
OUT=${1:-out/repro}
PY=${PY:-python}
mkdir -p "$OUT"
pre() {  # pre NAME EPISODES [VAR=VALUE ...]: AM episodes, so that the folder pretrains and records its observer
  local name=$1 episodes=$2; shift 2
  [ -f "$OUT/$name/summary.json" ] && { echo "$name: done before"; return; }
  env "$@" nice -n 10 $PY -m dpp experiment --suite drl-49 --problems drl-22 --methods am --seeds 1 --episodes "$episodes" \
      --workers 0 --quiet --json --out "$OUT/$name" > "$OUT/$name.json"
  echo "$name: $($PY -c 'import json,sys; d=json.load(open(sys.argv[1]))["observers"]; print(*[v["observer_weights_sha256"] + " cpu_s " + format(v["cpu_s"], ".1f") for v in d.values()])' "$OUT/$name/index.json")"
}
pre pre 1
pre pre-avx2 400 ATEN_CPU_CAPABILITY=avx2 MKL_CBWR=AVX2
pre pre-default 400 ATEN_CPU_CAPABILITY=default
