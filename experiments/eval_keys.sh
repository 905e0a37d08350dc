#!/usr/bin/env bash
# One model on validation over three more evaluation keys (--seed 1, 2, 3) at K = 20, 8, 2,
# for choices that one key's noise could decide (SDD's 865 validation agents move minFDE_20 by
# ~1 % from key to key). Raw output: results/chain/keys/<dataset>_<label>_key<s>.{json,txt}.
#   bash experiments/eval_keys.sh [DATA_ROOT] DATASET LABEL CHECKPOINT [evaluate.py args...]
set -euo pipefail
ROOT=${1:-${DPIU_DATA:-../shared/data}}
D=$2 LABEL=$3 CKPT=$4
shift 4
source "$(dirname "$0")/../scripts/_common.sh"
mkdir -p results/chain/keys
for s in 1 2 3; do
  out=results/chain/keys/${D}_${LABEL}_key$s
  "$PY" evaluate.py --dataset "$D" --data-root "$ROOT" --checkpoint "$CKPT" --split val \
      --k 20 8 2 --no-calibration --seed "$s" "$@" --json "$out.json" > "$out.txt"
done
