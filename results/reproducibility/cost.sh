#!/usr/bin/env bash
# Issue 31 item 4: the cost of the switches.  The 400-episode runs of measure.sh shared a loaded machine
# (their CPU times vary by 10-40 % between two identical runs), so the cost is measured apart: DeMP
# (the dearest method) for 60 episodes under each setting, the settings interleaved, two rounds.
# From the repository root: bash results/reproducibility/cost.sh OUT [OBSERVERS]
set -euo pipefail
OUT=${1:-out/repro}
OBSERVERS=${2:-$OUT/pre}
PY=${PY:-python}
one() {  # one NAME ENTRY [VAR=VALUE ...]
  local name=$1 entry=$2; shift 2
  [ -f "$OUT/$name/summary.json" ] && return
  env "$@" nice -n 10 $PY $entry experiment --suite drl-49 --problems drl-22 --methods demp:profile=adaptive:meta_query=next \
      --seeds 1 --episodes 60 --workers 0 --quiet --json --observers-from "$OBSERVERS" --out "$OUT/$name" > "$OUT/$name.json"
}
for round in 1 2; do
  one "cost-native-$round" "-m dpp"
  one "cost-avx2-$round" "-m dpp" ATEN_CPU_CAPABILITY=avx2 MKL_CBWR=AVX2
  one "cost-default-$round" "-m dpp" ATEN_CPU_CAPABILITY=default
  one "cost-deterministic-$round" results/reproducibility/deterministic.py
done
