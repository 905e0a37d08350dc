#!/usr/bin/env bash
# Evaluate every shipped checkpoint with the README's command -> results/models/<d>.{json,txt},
# under the evaluation keys 0 1 2 3 4 (mean, sample std and the value of each key).
#   bash scripts/evaluate_all.sh [DATA_ROOT] [datasets...]
# OUT=<dir> writes elsewhere, SET=<key=value> adds one inference override and KEYS=<keys> sets
# the keys (KEYS= : the config's one fixed key, as the single-key records of
# results/models_key1234/), e.g.
#   OUT=/tmp/no_prior SET=intent.use_prior=False bash scripts/evaluate_all.sh
#   OUT=results/models_key1234 KEYS= bash scripts/evaluate_all.sh
set -euo pipefail
ROOT=${1:-${DPIU_DATA:-../shared/data}}
shift || true
SETS=${*:-"eth hotel univ zara1 zara2 sdd apolloscape"}
OUT=${OUT:-results/models}
source "$(dirname "$0")/_common.sh"
mkdir -p "$OUT"
for d in $SETS; do
  start=$(date +%s)
  # shellcheck disable=SC2046,SC2086
  evaluate_to "$d" "checkpoints/$d" "$OUT/$d" $(key_args $SHIPPED_KEYS) ${SET:+--set "$SET"}
  echo "[wall] $d evaluated in $(( $(date +%s) - start )) s on $(nproc) cores" >&2
done
