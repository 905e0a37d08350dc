#!/usr/bin/env bash
# Evaluate every shipped checkpoint with the README's command -> results/models/<d>.{json,txt}
#   bash scripts/evaluate_all.sh [DATA_ROOT] [datasets...]
set -euo pipefail
ROOT=${1:-${DPIU_DATA:-../shared/data}}
shift || true
SETS=${*:-"eth hotel univ zara1 zara2 sdd apolloscape"}
PY=${PY:-.venv/bin/python}
mkdir -p results/models
for d in $SETS; do
  "$PY" evaluate.py --dataset "$d" --data-root "$ROOT" --checkpoint "checkpoints/$d" --k 20 \
      --json "results/models/$d.json" | tee "results/models/$d.txt"
done
