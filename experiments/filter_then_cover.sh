#!/usr/bin/env bash
# The inclination as a filter, the selection as coverage: eq. 15-16's centres placed uniformly
# over the candidates that p keeps (`intent.selection_power=0`), optionally after a dropout by
# inclination (`intent.dropout_threshold`), on validation at K = 20, 8, 2, for the shipped
# model and for a model whose addresser was trained through the chain (a workdir of
# experiments/train_chain.sh, e.g. runs/chain/zara1_cand_nll).
# Raw output: results/chain/<dataset>_<model>-<variant>_val.{json,txt}
#   bash experiments/filter_then_cover.sh [DATA_ROOT] [DATASET] [MODEL_DIR...]
set -euo pipefail
ROOT=${1:-${DPIU_DATA:-../shared/data}}
D=${2:-zara1}
shift 2 || true
source "$(dirname "$0")/../scripts/_common.sh"
mkdir -p results/chain
variant() {
  case $1 in
    a0)        echo "intent.selection_power=0.0" ;;
    a0.5)      echo "intent.selection_power=0.5" ;;
    tau0.5-a0) echo "intent.dropout_threshold=0.5 intent.selection_power=0.0" ;;
    tau1-a0)   echo "intent.dropout_threshold=1.0 intent.selection_power=0.0" ;;
    tau1)      echo "intent.dropout_threshold=1.0" ;;
    *) echo "unknown variant $1" >&2; exit 2 ;;
  esac
}
VARIANTS=${VARIANTS:-"a0 a0.5 tau0.5-a0 tau1-a0 tau1"}
for m in "checkpoints/$D" "$@"; do
  name=$(basename "$m"); [ "$m" = "checkpoints/$D" ] && name=shipped || name=${name#"${D}_"}
  for v in $VARIANTS; do
    out="results/chain/${D}_${name}-${v}_val"
    [ -f "$out.json" ] && continue
    sets=(); for s in $(variant "$v"); do sets+=(--set "$s"); done
    evaluate_to "$D" "$m" "$out" --split val --k 20 8 2 --no-calibration "${sets[@]}"
  done
done
