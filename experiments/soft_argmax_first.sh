#!/usr/bin/env bash
# Validation at K = 8 and 2 with and without `intent.soft_argmax_first` (eq. 14's point kept
# first), three evaluation keys per dataset -> results/selection/soft_argmax_first/<d>_<on|off>_<key>.json
#   bash experiments/soft_argmax_first.sh [DATA_ROOT] [datasets...]
set -euo pipefail
ROOT=${1:-${DPIU_DATA:-../shared/data}}
shift || true
PY=${PY:-.venv/bin/python}
OUT=results/selection/soft_argmax_first
mkdir -p "$OUT"
for d in ${*:-sdd zara1}; do
  for s in 1 2 3; do
    "$PY" evaluate.py --dataset "$d" --data-root "$ROOT" --checkpoint "$d" --split val --k 8 2 \
        --no-calibration --seed "$s" --json "$OUT/${d}_off_$s.json"
    "$PY" evaluate.py --dataset "$d" --data-root "$ROOT" --checkpoint "$d" --split val --k 8 2 \
        --no-calibration --seed "$s" --set intent.soft_argmax_first_k=20 --json "$OUT/${d}_on_$s.json"
  done
done
