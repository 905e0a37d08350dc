#!/usr/bin/env bash
# The inclination's calibration for every shipped model (evaluate.py reports it by default):
# validation -> results/calibration/<d>_val.{json,txt}, test -> results/models/<d>.{json,txt}
# (the README's evaluate command under the keys 0 1 2 3 4, KEYS in scripts/_common.sh; the
# kernel width is fitted on validation in both, and the likelihoods use no key), and the
# validation split with the inclination off (uniform weights over the same candidates)
# -> results/calibration/<d>_val_uniform.{json,txt}.
#   bash scripts/calibration.sh [DATA_ROOT] [datasets...]
set -euo pipefail
ROOT=${1:-${DPIU_DATA:-../shared/data}}
shift || true
SETS=${*:-"eth hotel univ zara1 zara2 sdd apolloscape"}
source "$(dirname "$0")/_common.sh"
mkdir -p results/calibration results/models
for d in $SETS; do
  evaluate_to "$d" "checkpoints/$d" "results/calibration/${d}_val" --split val
  # shellcheck disable=SC2046,SC2086
  evaluate_to "$d" "checkpoints/$d" "results/models/$d" $(key_args $SHIPPED_KEYS)
  evaluate_to "$d" "checkpoints/$d" "results/calibration/${d}_val_uniform" --split val \
      --no-calibration --set intent.use_inclination=False
done
