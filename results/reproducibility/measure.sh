#!/usr/bin/env bash
# Issue 31 item 4: one pretrained observer (drl-22, seed 0), three methods, 400 episodes each, against the
# same weights under several torch CPU capabilities.  From the repository root:
#   bash results/reproducibility/measure.sh OUT [OBSERVERS]
# OBSERVERS: the observer to rerun against (default OUT/pre, made by pretrain.sh; or the committed bundle
# results/reproducibility/observer-drl-22-seed0.tar.xz).  One process at a time, niced (a shared machine).
set -euo pipefail
OUT=${1:-out/repro}
OBSERVERS=${2:-$OUT/pre}
PY=${PY:-python}
METHODS=am,frozen,demp:profile=adaptive:meta_query=next
run() {  # run NAME ENTRY [VAR=VALUE ...]
  local name=$1 entry=$2; shift 2
  if [ -f "$OUT/$name/summary.json" ]; then echo "$name: done before"; return; fi
  local t0; t0=$(date +%s)
  env "$@" nice -n 10 $PY $entry experiment --suite drl-49 --problems drl-22 --methods "$METHODS" \
      --seeds 1 --episodes 400 --workers 0 --quiet --json --observers-from "$OBSERVERS" --out "$OUT/$name" \
      > "$OUT/$name.json"
  echo "$name: $(( $(date +%s) - t0 )) s wall"
}
run a1 "-m dpp"
run a2 "-m dpp"
run avx2 "-m dpp" ATEN_CPU_CAPABILITY=avx2 MKL_CBWR=AVX2
run default "-m dpp" ATEN_CPU_CAPABILITY=default
run deterministic results/reproducibility/deterministic.py
