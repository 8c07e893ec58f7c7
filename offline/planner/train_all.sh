#!/usr/bin/env bash
# Reproduce every committed planner: 5 splits x {nostl, stl, safe}, one after another
# (the dev machine has 2 shared cores: one torch thread, niced).
# Usage: bash offline/planner/train_all.sh [DATA_ROOT]   (default: $ETH_UCY, the ETH/UCY data root)
set -euo pipefail
DATA=${1:-${ETH_UCY:?give the ETH/UCY data root as the argument or in ETH_UCY}}
PY=${PY:-.venv/bin/python}
mkdir -p logs/planner
run() {  # split variant extra-args...
  local split=$1 variant=$2; shift 2
  echo "=== $split $variant $(date -Is)"
  nice -n 10 "$PY" -m offline.planner.train --data "$DATA" --split "$split" --no-progress \
    --out "logs/planner/$split-$variant" --export "services/planner/models/${split}_${variant}.pt" "$@"
}
for split in zara1 univ eth hotel zara2; do
  run "$split" nostl --no-stl
  run "$split" stl
done
for split in zara1 univ eth hotel zara2; do
  run "$split" safe --decoder safe --no-stl
done
echo "=== done $(date -Is)"
