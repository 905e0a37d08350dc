#!/usr/bin/env bash
# Variation over training seeds: train each dataset again with other `train.seed`s (each in
# its own workdir runs/<d>_seed<s>, resumable) and evaluate it on the test split with the
# README's command under the one key 1234 -> results/train_seeds/<d>_seed<s>.{json,txt}. The
# shipped checkpoint under the same key (results/models_short/ or results/models_key1234/<d>.json)
# is the third seed of the mean ± std over training seeds.
#   SEEDS="2 3" bash scripts/train_seeds.sh [DATA_ROOT] [datasets...]
set -euo pipefail
ROOT=${1:-${DPIU_DATA:-../shared/data}}
shift || true
SETS=${*:-"zara1 sdd hotel"}
SEEDS=${SEEDS:-"2 3"}
source "$(dirname "$0")/_common.sh"
OUT=results/train_seeds
mkdir -p "$OUT"
for d in $SETS; do
  for s in $SEEDS; do
    w="runs/${d}_seed$s"
    "$PY" train.py --dataset "$d" --data-root "$ROOT" --workdir "$w" --seed "$s" --no-progress \
        2>&1 | grep -v -e '^WARNING:absl' > "$OUT/${d}_seed${s}.log"
    evaluate_to "$d" "$w" "$OUT/${d}_seed$s"
  done
done
