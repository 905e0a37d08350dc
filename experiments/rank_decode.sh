#!/usr/bin/env bash
# The ranking before decoding (the "attention" addresser, eq. 10): chain runs from a shipped model
# with the attention addresser and the rank terms of the chain loss (`train.stages.rank_terms`),
# then validation minFDE_20 over the evaluation keys 0-4 against how many coarse intentions are
# decoded per scale (intent.keep_frac of L^r), beside the shipped model's own ranking.
# Raw output: results/rank/<D>_<variant>_kf<F>_val.{json,txt}, <D>_<variant>_train.log;
# runs in runs/rank/ (resumable). EPOCHS (8), LR (3e-3), TRAIN_FRAC (the keep_frac the run
# validates at, 0.2), FRACS ("0.8 0.4 0.2 0.1"), INIT (checkpoints/<D>).
#   bash experiments/rank_decode.sh [DATA_ROOT] [DATASET] [variants...]
set -euo pipefail
ROOT=${1:-${DPIU_DATA:-../shared/data}}
D=${2:-sdd}
shift 2 || true
VARIANTS=${*:-"att_rank att_distill att_both"}
source "$(dirname "$0")/../scripts/_common.sh"
EPOCHS=${EPOCHS:-8}
LR=${LR:-0.003}
FRACS=${FRACS:-"0.8 0.4 0.2 0.1"}
OUT=results/rank
mkdir -p "$OUT" runs/rank
weights() {    # ChainRun.weights: (nll, int, best, cover, rank, distill)
  case $1 in
    att_rank)    echo "(1.0,0.0,0.0,1.0,1.0,0.0)" ;;
    att_distill) echo "(1.0,0.0,0.0,1.0,0.0,1.0)" ;;
    att_both)    echo "(1.0,0.0,0.0,1.0,1.0,1.0)" ;;
    att_none)    echo "(1.0,0.0,0.0,1.0)" ;;
    *) echo "unknown variant $1" >&2; exit 2 ;;
  esac
}
evals() {      # evals NAME CHECKPOINT: validation at every keep_frac of FRACS
  for f in $FRACS; do
    out=$OUT/${D}_$1_kf${f}_val
    # shellcheck disable=SC2046
    [ -f "$out.json" ] || evaluate_to "$D" "$2" "$out" --split val $(key_args $SHIPPED_KEYS) \
        --no-calibration --set "intent.keep_frac=$f"
  done
}
evals shipped "checkpoints/$D"
for v in $VARIANTS; do
  wd=runs/rank/${D}_$v
  [ -d "$wd/model" ] || "$PY" train.py --dataset "$D" --data-root "$ROOT" --workdir "$wd" \
      --init-from "${INIT:-$D}" --no-progress --set "model.addresser='attention'" \
      --set "intent.keep_frac=${TRAIN_FRAC:-0.2}" \
      --set "train.chain=({'epochs': $EPOCHS, 'lr': $LR, 'weights': $(weights "$v"), 'select': 'nll', 'stopping': {'eval_every': 1, 'patience': 3, 'val_max': 0}},)" \
      2>&1 | grep --line-buffered -v '^WARNING:absl' | tee "$OUT/${D}_${v}_train.log"
  evals "$v" "$wd"
done
