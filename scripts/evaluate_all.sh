#!/usr/bin/env bash
# Evaluate every shipped checkpoint with the README's command -> results/models/<d>.{json,txt}
#   bash scripts/evaluate_all.sh [DATA_ROOT] [datasets...]
set -euo pipefail
ROOT=${1:-${DPIU_DATA:-../shared/data}}
shift || true
SETS=${*:-"eth hotel univ zara1 zara2 sdd apolloscape"}
source "$(dirname "$0")/_common.sh"
mkdir -p results/models
for d in $SETS; do
  evaluate_to "$d" "checkpoints/$d" "results/models/$d"
done
