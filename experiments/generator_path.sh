#!/usr/bin/env bash
# The cGAN's base path (model.generator_path): the cGAN stage trained again from a shipped
# model with its offsets around the constant-acceleration path to each intention
# ("kinematic", the residual generator), everything else the shipped model's, then on
# validation over the evaluation keys 0-4 at K = 20: the residual generator alone (kinematic
# weight 0) beside the shipped model with its blend, its straight-path generator alone
# (weight 0) and the pure kinematic path (weight 1). Records carry ADE, ADE at min FDE and
# the acceleration error at min FDE.
# Raw output: results/generator/<D>_<variant>_val.{json,txt}, <D>_kinematic_train.log; runs in
# runs/generator/ (resumable). The recipe is configs/<D>.py (--config), not the stored one.
#   bash experiments/generator_path.sh [DATA_ROOT] DATASET...
set -euo pipefail
ROOT=${1:-${DPIU_DATA:-../shared/data}}
shift || true
source "$(dirname "$0")/../scripts/_common.sh"
OUT=results/generator
mkdir -p "$OUT" runs/generator
val() {        # val OUT_NAME CHECKPOINT [evaluate.py args]
  local name=$1 ckpt=$2
  shift 2
  # shellcheck disable=SC2046
  [ -f "$OUT/$name.json" ] || evaluate_to "$d" "$ckpt" "$OUT/$name" --split val \
      $(key_args $SHIPPED_KEYS) --no-calibration "$@"
}
for d in "$@"; do
  val "${d}_shipped_val" "checkpoints/$d"
  val "${d}_straight-w0_val" "checkpoints/$d" --set model.kinematic_weight=0.0
  val "${d}_kinematic-path_val" "checkpoints/$d" --set model.kinematic_weight=1.0
  wd=runs/generator/${d}_kinematic
  [ -d "$wd/model" ] || "$PY" train.py --dataset "$d" --data-root "$ROOT" --workdir "$wd" \
      --config "$d" --init-from "$d" --no-progress --set "train.init_stage='gan'" --set "train.chain=()" \
      --set "model.generator_path='kinematic'" --set "model.kinematic_weight=0.0" \
      2>&1 | grep --line-buffered -v '^WARNING:absl' | tee "$OUT/${d}_kinematic_train.log"
  val "${d}_residual-w0_val" "$wd"
done
