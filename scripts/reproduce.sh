#!/usr/bin/env bash
# Reproduce shipped models from scratch with the two documented commands and nothing else:
#   python train.py --dataset D --data-root ROOT                 (-> runs/D, resumable)
#   python evaluate.py --dataset D --checkpoint runs/D --k 20 ... (validation and test)
# and evaluate the shipped checkpoints/D the same way, over the evaluation keys 0-4
# (mean ± std). A run dir other than runs/D (a second training seed) is given as D:DIR:SEED.
# Raw output: results/reproduce/<D|DIR>_{val,test}.{json,txt}, shipped_<D>_{val,test}.*, and
# results/reproduce/<D|DIR>_train.log with the wall time; table: scripts/tables.py reproduce.
#   bash scripts/reproduce.sh [DATA_ROOT] sdd zara2 zara2:runs/zara2_seed2:2 ...
set -euo pipefail
ROOT=${1:-${DPIU_DATA:-../shared/data}}
shift || true
source "$(dirname "$0")/_common.sh"
OUT=results/reproduce
mkdir -p "$OUT"
for spec in "${@:-sdd}"; do
  IFS=: read -r d wd seed <<< "$spec"
  wd=${wd:-runs/$d}
  tag=$(basename "$wd")
  seed_args=${seed:+--seed $seed}
  if [ ! -d "$wd/model" ]; then
    start=$(date +%s)
    # shellcheck disable=SC2086
    "$PY" train.py --dataset "$d" --data-root "$ROOT" --workdir "$wd" --no-progress $seed_args \
        2>&1 | grep --line-buffered -v '^WARNING:absl' | tee -a "$OUT/${tag}_train.log"
    echo "[wall] $d trained in $(( $(date +%s) - start )) s on $(nproc) cores" | tee -a "$OUT/${tag}_train.log"
  fi
  for split in val test; do
    # shellcheck disable=SC2046,SC2086
    evaluate_to "$d" "$wd" "$OUT/${tag}_$split" --split "$split" $(key_args $SHIPPED_KEYS) --no-calibration
    [ -f "$OUT/shipped_${d}_$split.json" ] || \
      evaluate_to "$d" "checkpoints/$d" "$OUT/shipped_${d}_$split" --split "$split" $(key_args $SHIPPED_KEYS) --no-calibration
  done
done
