#!/usr/bin/env bash
# The paper's tables from the shipped checkpoints (raw outputs under results/paper/):
#   Table IV  - SDD at K = 20, 14, 8, 2 (with the decline rates),
#   Table VI  - ablations (multiscale, inclination, coarse-intention dropout, KDE prior),
#   mean ± std over 3 evaluation keys for the headline numbers.
#   ABLATE="sdd eth hotel univ zara1 zara2" SEEDS="sdd eth hotel" bash scripts/paper_tables.sh [DATA_ROOT]
set -euo pipefail
ROOT=${1:-${DPIU_DATA:-../shared/data}}
ABLATE=${ABLATE:-"sdd eth hotel univ zara1 zara2"}
SEEDS=${SEEDS:-"sdd eth hotel univ zara1 zara2 apolloscape"}
PY=${PY:-.venv/bin/python}
OUT=results/paper
mkdir -p "$OUT"
ev() { "$PY" evaluate.py --data-root "$ROOT" "$@"; }

ev --dataset sdd --checkpoint checkpoints/sdd --k 20 14 8 2 --json "$OUT/sdd_k.json" | tee "$OUT/sdd_k.txt"

declare -A VARIANT=(
  [full]=""
  [no_multiscale]="--set intent.use_multiscale=False"
  [no_inclination]="--set intent.use_inclination=False"
  [no_dropout]="--set intent.use_dropout=False"
  [no_prior]="--set intent.use_prior=False"
)
for d in $ABLATE; do
  for v in full no_multiscale no_inclination no_dropout no_prior; do
    # shellcheck disable=SC2086
    ev --dataset "$d" --checkpoint "checkpoints/$d" --k 20 ${VARIANT[$v]} \
       --json "$OUT/ablation_${v}_$d.json" | tee "$OUT/ablation_${v}_$d.txt"
  done
done
for d in $SEEDS; do
  for s in 1 2 3; do
    ev --dataset "$d" --checkpoint "checkpoints/$d" --k 20 --seed "$s" \
       --json "$OUT/seed_${s}_$d.json" | tee "$OUT/seed_${s}_$d.txt"
  done
done
"$PY" scripts/tables.py > "$OUT/tables.md"
