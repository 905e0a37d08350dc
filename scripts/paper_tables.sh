#!/usr/bin/env bash
# Every result table of the README from the shipped checkpoints, in one command (raw outputs
# under results/; SKIP_HEADLINE=1 skips the Tables I-III / baseline evaluations, SKIP_K=1 Table IV):
#   Tables I-III - scripts/baselines.sh + scripts/evaluate_all.sh -> results/{baselines,models}/,
#   Table IV  - SDD at K = 20, 14, 8, 2 (with the decline rates; K < 20 also ranked by probability;
#               KSETS="sdd eth ..." adds other datasets),
#   Table VI  - ablations (multiscale, inclination, coarse-intention dropout; the KDE prior on
#               the PRIOR list only: at K = 20 it can only re-order the intentions),
#   mean ± std over 3 evaluation keys for the headline numbers
#   (those two without the calibration, which their tables do not use).
# The "full" row of Table VI is the shipped models' record under the ablations' one key,
# results/models_key1234/<d>.json (scripts/evaluate_all.sh with KEYS=, the same command);
# results/models/ holds the five-key records of the headline.
#   ABLATE="sdd eth hotel univ zara1 zara2" SEEDS="sdd eth hotel univ zara1 zara2 apolloscape" bash scripts/paper_tables.sh [DATA_ROOT]
set -euo pipefail
ROOT=${1:-${DPIU_DATA:-../shared/data}}
ABLATE=${ABLATE-"sdd eth hotel univ zara1 zara2"}   # ABLATE= (empty): none
SEEDS=${SEEDS-"sdd eth hotel univ zara1 zara2 apolloscape"}   # SEEDS=: none
PRIOR=${PRIOR:-"sdd"}
source "$(dirname "$0")/_common.sh"
OUT=results/paper
mkdir -p "$OUT"

# Tables I-III (every shipped checkpoint, K = 20) and the constant-velocity rows
if [[ -z "${SKIP_HEADLINE:-}" ]]; then
  PY="$PY" bash scripts/baselines.sh "$ROOT"
  PY="$PY" bash scripts/evaluate_all.sh "$ROOT"
  OUT=results/models_key1234 KEYS= PY="$PY" bash scripts/evaluate_all.sh "$ROOT"
fi
if [[ -z "${SKIP_K:-}" ]]; then
  for d in ${KSETS:-sdd}; do
    "$PY" evaluate.py --data-root "$ROOT" --dataset "$d" --checkpoint "checkpoints/$d" --k 20 14 8 2 \
        --json "$OUT/${d}_k.json" | tee "$OUT/${d}_k.txt"
    # the same K < 20 ranked by probability, as the paper (the shipped models
    # choose for coverage)
    "$PY" evaluate.py --data-root "$ROOT" --dataset "$d" --checkpoint "checkpoints/$d" --k 14 8 2 \
        --no-calibration --set intent.cover_rank_k=0 --json "$OUT/${d}_k_by_probability.json" \
        | tee "$OUT/${d}_k_by_probability.txt"
  done
fi

declare -A VARIANT=(
  [no_multiscale]="--set intent.use_multiscale=False"
  [no_inclination]="--set intent.use_inclination=False"
  [no_dropout]="--set intent.use_dropout=False"
  [no_prior]="--set intent.use_prior=False"
)
for d in $ABLATE; do
  vs="no_multiscale no_inclination no_dropout"
  [[ " $PRIOR " == *" $d "* ]] && vs="$vs no_prior"
  for v in $vs; do
    # shellcheck disable=SC2086
    evaluate_to "$d" "checkpoints/$d" "$OUT/ablation_${v}_$d" ${VARIANT[$v]} --no-calibration
  done
done
for d in $SEEDS; do
  for s in 1 2 3; do
    evaluate_to "$d" "checkpoints/$d" "$OUT/seed_${s}_$d" --seed "$s" --no-calibration
  done
done
"$PY" scripts/tables.py > "$OUT/tables.md"
"$PY" scripts/tables.py --readme
