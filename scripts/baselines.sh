#!/usr/bin/env bash
# Constant-velocity baseline on all seven test sets: raw lines in results/baselines/cv.txt,
# one JSON per dataset, and the markdown table results/baselines/cv.md.
set -euo pipefail
ROOT=${1:-${DPIU_DATA:-../shared/data}}
PY=${PY:-.venv/bin/python}
OUT=results/baselines
mkdir -p "$OUT"
: > "$OUT/cv.txt"
for d in eth hotel univ zara1 zara2 sdd apolloscape; do
  "$PY" evaluate.py --dataset "$d" --data-root "$ROOT" --baseline constant-velocity --k 1 \
      --json "$OUT/cv_$d.json" | tee -a "$OUT/cv.txt"
done
"$PY" scripts/tables.py > "$OUT/tables.md"

