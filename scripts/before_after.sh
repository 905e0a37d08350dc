#!/usr/bin/env bash
# The shipped models before the intent chain was trained (the version of 2026-12-18 that first
# measured the inclination's calibration, BEFORE_REV), evaluated by their own code in their own
# checkout, for the before / after tables of docs/results.md: the validation split at K = 20
# with the calibration (p against uniform weights, the oracle gap), the test split at K = 20,
# 14, 8, 2, and the test split at K = 20 with each of Table VI's inference switches. Today's
# side is the shipped models' own raw output (results/calibration/, results/paper/D_k.json or
# results/models/D.json, results/paper/ablation_*).
# Raw output: results/before_after/before_<D>_{val,test,no_inclination,no_dropout,no_multiscale}.*;
# the older checkout is a git worktree in runs/before_tree. Re-running skips what exists.
#   bash scripts/before_after.sh [DATA_ROOT] [datasets...]
set -euo pipefail
ROOT=$(realpath "${1:-${DPIU_DATA:-../shared/data}}")
shift || true
SETS=${*:-"eth hotel univ zara1 zara2 sdd apolloscape"}
BEFORE_REV=${BEFORE_REV:-fc45473}
HERE=$(pwd)
PY=${PY:-.venv/bin/python}
[[ $PY = /* ]] || PY=$HERE/$PY
source "$(dirname "$0")/_common.sh"   # evaluate_to, run from inside the older checkout
OUT=${OUT:-$HERE/results/before_after}
TREE=$HERE/runs/before_tree
mkdir -p "$OUT" runs
[ -d "$TREE" ] || git worktree add -q --detach "$TREE" "$BEFORE_REV"
run() {   # run DATASET NAME evaluate.py-args...: one evaluation in the older checkout
  local d=$1 name=$2
  shift 2
  [ -f "$OUT/before_${d}_$name.json" ] && return 0
  (cd "$TREE" && evaluate_to "$d" "checkpoints/$d" "$OUT/before_${d}_$name" "$@") | tail -1
}
for d in $SETS; do
  run "$d" val --split val
  run "$d" test --k 20 14 8 2
  for part in inclination dropout multiscale; do
    run "$d" "no_$part" --no-calibration --set "intent.use_$part=False"
  done
done
