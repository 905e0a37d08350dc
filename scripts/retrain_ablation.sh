#!/usr/bin/env bash
# Table VI's retrained rows: each part of the eq. 12-21 chain switched off in training as well
# as at inference, each model made the way the shipped model D was (scripts/ablation_args.py):
#   no_multiscale  - every stage trained again from scratch on the full window alone
#                    (model.windows=(8,): "only the entire history trajectory"),
#   no_inclination - the addresser and cGAN stages trained again from fresh networks on the
#                    shipped autoencoders (train.init_stage=addr_warm) with uniform weights in
#                    every validation that picks their best epoch, and no chain stage (it
#                    trains the inclination, which is off),
#   no_dropout     - the same keeping every coarse intention;
# where D ships a chain stage, no_multiscale and no_dropout run it on top (a second run,
# runs/ablation/D_V on runs/ablation/D_V/base; where D's went through it twice, SDD's, a
# third, runs/ablation/D_V/again on runs/ablation/D_V). Each is evaluated with the part off at K = 20
# on the test split and on validation (with the shipped model's model.kinematic_weight), beside
# the shipped model on validation, whole and with the part switched off at inference (the test split's are scripts/paper_tables.sh's).
# Raw output: results/paper/retrained_<variant>_<D>{,_val}.{json,txt}, the training logs
# results/paper/retrained_<variant>_<D>{,_base}_train.log, results/paper/ablation_{full,<variant>}_<D>_val.*;
# models in runs/ablation/ (resumable: re-run the same command).
# SKIP_VAL=1 re-runs only the test evaluations (the validation columns are minFDE_20, which an
# inference setting of the trajectories alone, such as model.kinematic_weight, leaves unchanged).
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
    infer=$("$PY" scripts/ablation_args.py "$d" "$v" infer)
    [[ -n ${SKIP_VAL:-} ]] || evaluate_to "$d" "checkpoints/$d" "$OUT/ablation_${v}_${d}_val" \
        --split val --set "$off" --no-calibration
    wd=runs/ablation/${d}_$v
    mapfile -t base < <("$PY" scripts/ablation_args.py "$d" "$v" base)
    mapfile -t chain < <("$PY" scripts/ablation_args.py "$d" "$v" chain)
    mapfile -t chain2 < <("$PY" scripts/ablation_args.py "$d" "$v" chain2)
    b=$wd${chain[0]:+/base}
    [ -d "$b/model" ] || "$PY" train.py --data-root "$ROOT" --workdir "$b" --no-progress \
        "${base[@]}" 2>&1 | tee "$OUT/retrained_${v}_${d}${chain[0]:+_base}_train.log"
    if [[ -n ${chain[0]:-} ]]; then
      [ -d "$wd/model" ] || "$PY" train.py --data-root "$ROOT" --workdir "$wd" --no-progress \
          --init-from "$b/model" "${chain[@]}" 2>&1 | tee "$OUT/retrained_${v}_${d}_train.log"
    fi
    final=$wd
    if [[ -n ${chain2[0]:-} ]]; then
      final=$wd/again
      [ -d "$final/model" ] || "$PY" train.py --data-root "$ROOT" --workdir "$final" --no-progress \
          --init-from "$wd/model" "${chain2[@]}" 2>&1 | tee "$OUT/retrained_${v}_${d}_again_train.log"
    fi
    evaluate_to "$d" "$final/model" "$OUT/retrained_${v}_$d" --set "$off" --set "$infer" \
        --no-calibration
    [[ -n ${SKIP_VAL:-} ]] || evaluate_to "$d" "$final/model" "$OUT/retrained_${v}_${d}_val" \
        --split val --set "$off" --set "$infer" --no-calibration
  done
done
