#!/usr/bin/env bash
# The validation-only explorations quoted in the README ("What was tried") -> results/explore/
#   bash scripts/explore.sh [DATA_ROOT]
set -euo pipefail
ROOT=${1:-${DPIU_DATA:-../shared/data}}
PY=${PY:-.venv/bin/python}
mkdir -p results/explore
"$PY" scripts/explore.py --checkpoint checkpoints/sdd --data-root "$ROOT" --capacity 8192 16384 \
  --variant "intent.kmeans_iters=30" \
  --variant "intent.omega=(2.4, 2.1, 1.8)" \
  --variant "intent.omega=(8.0, 7.0, 6.0)" \
  --variant "intent.num_retrieved=(60, 90, 120)" \
  --variant "intent.num_retrieved=(200, 225, 300)" \
  --variant "intent.prefilter=(120, 180, 240)" \
  --variant "intent.prefilter=(300, 400, 500)" \
  --variant "intent.keep_frac=1.0" \
  --variant "intent.keep_frac=0.5" \
  --variant "intent.kde_bandwidth=0.4" \
  --out results/explore/sdd.jsonl 2>&1 | grep -v -e '^WARNING' -e 'Warn'
