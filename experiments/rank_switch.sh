#!/usr/bin/env bash
# Validation at K < 20 with and without one inference setting of the intentions' ranking,
# three evaluation keys per dataset -> results/selection/<NAME>/<d>_<on|off>_<key>.json
#   bash experiments/rank_switch.sh NAME SETTING [DATA_ROOT] [datasets...]
# e.g. NAME = cover_rank, SETTING = intent.cover_rank_k=19 (experiments/cover_rank.sh).
# Environment: KS (the K evaluated, default "8 2"), KEYS (default "1 2 3"), BASE (a setting for
# both runs), OFF (a setting for the "off" run only, where the checkpoint itself ships SETTING).
set -euo pipefail
NAME=$1
SETTING=$2
ROOT=${3:-${DPIU_DATA:-../shared/data}}
shift 3 || shift $#
PY=${PY:-.venv/bin/python}
KS=${KS:-"8 2"}
OUT=results/selection/$NAME
mkdir -p "$OUT"
both=()
[ -n "${BASE:-}" ] && both=(--set "$BASE")
off=("${both[@]}")
[ -n "${OFF:-}" ] && off+=(--set "$OFF")
for d in ${*:-sdd zara1}; do
  for s in ${KEYS:-1 2 3}; do
    [ -f "$OUT/${d}_off_$s.json" ] || "$PY" evaluate.py --dataset "$d" --data-root "$ROOT" \
        --checkpoint "$d" --split val --k $KS --no-calibration --seed "$s" "${off[@]}" \
        --json "$OUT/${d}_off_$s.json"
    [ -f "$OUT/${d}_on_$s.json" ] || "$PY" evaluate.py --dataset "$d" --data-root "$ROOT" \
        --checkpoint "$d" --split val --k $KS --no-calibration --seed "$s" "${both[@]}" \
        --set "$SETTING" --json "$OUT/${d}_on_$s.json"
  done
done
