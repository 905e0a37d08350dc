#!/usr/bin/env bash
# Train every dataset in turn (each run resumes where it stopped), ship the exported model
# under checkpoints/<dataset>/ and evaluate it with the README's command (evaluate_all.sh's keys).
#   bash scripts/train_all.sh [DATA_ROOT] [datasets...]
set -euo pipefail
ROOT=${1:-${DPIU_DATA:-../shared/data}}
shift || true
SETS=${*:-"sdd eth hotel univ zara1 zara2 apolloscape"}
source "$(dirname "$0")/_common.sh"
mkdir -p results/models results/train_logs
for d in $SETS; do
  start=$(date +%s)
  "$PY" train.py --dataset "$d" --data-root "$ROOT" --workdir "runs/$d" --no-progress \
      2>&1 | grep -v -e '^WARNING:absl' | tee -a "results/train_logs/$d.log"
  echo "[wall] $d trained in $(( $(date +%s) - start )) s on $(nproc) cores" | tee -a "results/train_logs/$d.log"
  rm -rf "checkpoints/$d" && mkdir -p checkpoints && cp -r "runs/$d/model" "checkpoints/$d"
  # shellcheck disable=SC2046,SC2086
  evaluate_to "$d" "checkpoints/$d" "results/models/$d" $(key_args $SHIPPED_KEYS)
done
