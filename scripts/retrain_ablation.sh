#!/usr/bin/env bash
# Table VI's retrained rows: each part of the eq. 12-21 chain switched off in training as well
# as at inference, each model trained by the dataset's recipe (configs/<D>.py, the shipped
# model's) with that part off (scripts/ablation_args.py prints the arguments):
#   no_multiscale  - every stage trained again from scratch on the full window alone,
#   no_inclination - the addresser and cGAN stages trained again from fresh networks on the
#                    shipped autoencoders with uniform weights, and no chain run,
#   no_dropout     - the same keeping every coarse intention, with the recipe's chain runs.
# Each is evaluated with the part off at K = 20 on the test split and on validation, beside the
# shipped model on validation, whole and with the part switched off at inference (the test
# split's are scripts/paper_tables.sh's).
# Raw output: results/paper/retrained_<variant>_<D>{,_val}.{json,txt}, the training logs
# results/paper/retrained_<variant>_<D>_train.log, results/paper/ablation_{full,<variant>}_<D>_val.*;
# models in runs/ablation/ (resumable: re-run the same command).
# SKIP_VAL=1 re-runs only the test evaluations.
#   DATASETS="sdd univ" VARIANTS="no_multiscale no_inclination no_dropout" bash scripts/retrain_ablation.sh [DATA_ROOT]
set -euo pipefail
ROOT=${1:-${DPIU_DATA:-../shared/data}}
source "$(dirname "$0")/_common.sh"
OUT=results/paper
mkdir -p "$OUT" runs/ablation
for d in ${DATASETS:-sdd univ}; do
  [[ -n ${SKIP_VAL:-} ]] || evaluate_to "$d" "checkpoints/$d" "$OUT/ablation_full_${d}_val" --split val --no-calibration
  for v in ${VARIANTS:-no_multiscale no_inclination no_dropout}; do
    off=$("$PY" scripts/ablation_args.py "$d" "$v" off)
    [[ -n ${SKIP_VAL:-} ]] || evaluate_to "$d" "checkpoints/$d" "$OUT/ablation_${v}_${d}_val" \
        --split val --set "$off" --no-calibration
    wd=runs/ablation/${d}_$v
    mapfile -t train < <("$PY" scripts/ablation_args.py "$d" "$v" train)
    [ -d "$wd/model" ] || "$PY" train.py --data-root "$ROOT" --workdir "$wd" --no-progress \
        "${train[@]}" 2>&1 | tee "$OUT/retrained_${v}_${d}_train.log"
    evaluate_to "$d" "$wd/model" "$OUT/retrained_${v}_$d" --set "$off" --no-calibration
    [[ -n ${SKIP_VAL:-} ]] || evaluate_to "$d" "$wd/model" "$OUT/retrained_${v}_${d}_val" \
        --split val --set "$off" --no-calibration
  done
done
