#!/usr/bin/env bash
# Evaluate every shipped checkpoint with the README's command -> results/models/<d>.{json,txt}
#   bash scripts/evaluate_all.sh [DATA_ROOT] [datasets...]
# OUT=<dir> writes elsewhere and SET=<key=value> adds one inference override, e.g.
#   OUT=/tmp/no_prior SET=intent.use_prior=False bash scripts/evaluate_all.sh
set -euo pipefail
ROOT=${1:-${DPIU_DATA:-../shared/data}}
shift || true
SETS=${*:-"eth hotel univ zara1 zara2 sdd apolloscape"}
OUT=${OUT:-results/models}
source "$(dirname "$0")/_common.sh"
mkdir -p "$OUT"
for d in $SETS; do
  evaluate_to "$d" "checkpoints/$d" "$OUT/$d" ${SET:+--set "$SET"}
done
