#!/usr/bin/env bash
# The generator's trajectories averaged with the constant-acceleration path to each intention
# (`model.kinematic_weight` w), on VALIDATION with the shipped checkpoints, K = 20:
# -> results/explore/kinematic/<d>_w<w>.{json,txt}. The endpoints do not move, only the ADE;
# a weight is adopted where it lowers the benchmark's validation ADE (minADE_20; SDD:
# ADE_at_minFDE_20) by more than 1 % (scripts/kinematic_choice.py).
#   bash experiments/kinematic_sweep.sh [DATA_ROOT] [datasets...]
set -euo pipefail
ROOT=${1:-${DPIU_DATA:-../shared/data}}
shift || true
SETS=${*:-"sdd eth hotel univ zara1 zara2 apolloscape"}
source "$(dirname "$0")/../scripts/_common.sh"
OUT=results/explore/kinematic
mkdir -p "$OUT"
for d in $SETS; do
  for w in 0.0 0.25 0.5 0.75 1.0; do
    [ -f "$OUT/${d}_w$w.json" ] && continue
    evaluate_to "$d" "checkpoints/$d" "$OUT/${d}_w$w" --split val --no-calibration \
        --set "model.kinematic_weight=$w" > /dev/null
  done
done
