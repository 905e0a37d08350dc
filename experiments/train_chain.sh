#!/usr/bin/env bash
# The chain stage on one dataset from its shipped model: each variant (addresser kind, the
# three loss weights) fine-tunes the addressers through the intent chain with the other
# networks frozen (the joint_* variants: every module, the joint stage), selected per epoch on
# validation, then evaluated on validation at K = 20, 8, 2
# beside the shipped model and the shipped model with uniform weights (the inclination off).
# Raw output: results/chain/<dataset>_<variant>_{val.json,val.txt,train.log}; runs in runs/chain/
# (resumable: re-run the same command). EPOCHS sets the stage's epochs (6); INIT a model to
# start from other than checkpoints/<dataset>.
#   bash experiments/train_chain.sh [DATA_ROOT] [DATASET] [variants...]
set -euo pipefail
ROOT=${1:-${DPIU_DATA:-../shared/data}}
D=${2:-zara1}
shift 2 || true
VARIANTS=${*:-"nll mix best att_mix"}
source "$(dirname "$0")/../scripts/_common.sh"
EPOCHS=${EPOCHS:-6}
JOINT_EPOCHS=${JOINT_EPOCHS:-2}
mkdir -p results/chain runs/chain
settings() {
  case $1 in
    nll)      echo "model.addresser='scaled' run.weights=(1.0,0.0,0.0)" ;;
    mix)      echo "model.addresser='scaled' run.weights=(1.0,1.0,1.0)" ;;
    best)     echo "model.addresser='scaled' run.weights=(0.0,0.0,1.0)" ;;
    nll_best) echo "model.addresser='scaled' run.weights=(1.0,0.0,1.0)" ;;
    att_mix)  echo "model.addresser='attention' run.weights=(1.0,1.0,1.0)" ;;
    att_nll)  echo "model.addresser='attention' run.weights=(1.0,0.0,0.0)" ;;
    cand_nll) echo "model.addresser='scaled' model.candidate_hidden=(64,64) run.weights=(1.0,0.0,0.0)" ;;
    cand_mix) echo "model.addresser='scaled' model.candidate_hidden=(64,64) run.weights=(1.0,1.0,1.0)" ;;
    cand_cover) echo "model.addresser='scaled' model.candidate_hidden=(64,64) run.weights=(0.0,0.0,0.0,1.0)" ;;
    cand_nll_cover) echo "model.addresser='scaled' model.candidate_hidden=(64,64) run.weights=(1.0,0.0,0.0,1.0)" ;;
    cand_nll_st) echo "model.addresser='scaled' model.candidate_hidden=(64,64) run.weights=(1.0,0.0,0.0) train.chain_holdout='scene_time'" ;;
    cand_nll_st_whole) echo "model.addresser='scaled' model.candidate_hidden=(64,64) run.weights=(1.0,0.0,0.0) train.chain_holdout='scene_time' run.val_max=0" ;;
    # the same at a 10x learning rate, a kernel a third as wide (h = 0.25 model units), and
    # with the coverage term beside the likelihood
    cand_nll_st_whole_lr10) echo "$(settings cand_nll_st_whole) run.lr=0.01" ;;
    cand_nll_st_whole_h025) echo "$(settings cand_nll_st_whole) intent.kde_bandwidth=0.25" ;;
    # run again from a model that has been through it already (more epochs, a fresh Adam state)
    # (INIT=MODEL starts it from another model than the shipped one)
    cand_nll_st_whole_more|cand_nll_st_whole_more2) settings cand_nll_st_whole ;;
    # SDD's shipped variant again, its epochs kept by the validation likelihood
    # (run.select='nll'), at the same and at three times the learning rate
    cand_nll_cover_st_whole_nllsel) echo "$(settings cand_nll_cover_st_whole) run.select='nll'" ;;
    cand_nll_cover_st_whole_nllsel_lr3) echo "$(settings cand_nll_cover_st_whole_nllsel) run.lr=0.003" ;;
    cand_nll_st_whole_nllsel_lr3) echo "$(settings cand_nll_st_whole) run.select='nll' run.lr=0.003" ;;
    cand_nll_cover_st_whole) echo "$(settings cand_nll_st_whole) run.weights=(1.0,0.0,0.0,1.0)" ;;
    cand_cover_st) echo "model.addresser='scaled' model.candidate_hidden=(64,64) run.weights=(0.0,0.0,0.0,1.0) train.chain_holdout='scene_time'" ;;
    nll_slow) echo "model.addresser='scaled' run.weights=(1.0,0.0,0.0) run.lr=0.0001" ;;
    best_slow) echo "model.addresser='scaled' run.weights=(0.0,0.0,1.0) run.lr=0.0001" ;;
    # the joint stage alone (every module, the shipped addresser kind): the paper's (L_int,
    # L_traj, L_adv at 1e-6), and with the chain loss at 1e-6 and 1e-5
    joint_paper) echo "run.none=1 train.joint_epochs=$JOINT_EPOCHS train.joint_weights=(1.0,0.0,1.0)" ;;
    joint_mix)  echo "run.none=1 train.joint_epochs=$JOINT_EPOCHS run.weights=(1.0,1.0,1.0)" ;;
    joint_mix_fast) echo "run.none=1 train.joint_epochs=$JOINT_EPOCHS run.weights=(1.0,1.0,1.0) train.joint_lr=1e-05" ;;
    joint_best_fast) echo "run.none=1 train.joint_epochs=$JOINT_EPOCHS run.weights=(0.0,0.0,1.0) train.joint_lr=1e-05" ;;
    # the paper's objective, six epochs, each kept on the whole validation split (run.val_max=0)
    joint_paper_whole) echo "run.none=1 train.joint_epochs=6 train.joint_weights=(1.0,0.0,1.0) run.val_max=0" ;;
    *) echo "unknown variant $1" >&2; exit 2 ;;
  esac
}
[ -f "results/chain/${D}_shipped_val.json" ] || \
  evaluate_to "$D" "checkpoints/$D" "results/chain/${D}_shipped_val" --split val --k 20 8 2
[ -f "results/chain/${D}_shipped-uniform_val.json" ] || \
  evaluate_to "$D" "checkpoints/$D" "results/chain/${D}_shipped-uniform_val" --split val --k 20 8 2 \
      --set intent.use_inclination=False
for v in $VARIANTS; do
  wd=runs/chain/${D}_$v
  # run.* settings make the one train.chain run (ChainRun); the others go to --set as they are
  sets=() run="'epochs': $EPOCHS" stop="'eval_every': 1, 'patience': 3" none=
  for s in $(settings "$v"); do
    case $s in
      run.none=*) none=1 ;;   # no chain epochs (a 0-epoch run: its weights are the joint loss's)
      run.val_max=*) stop+=", 'val_max': ${s#run.val_max=}" ;;
      run.*) k=${s%%=*}; run+=", '${k#run.}': ${s#*=}" ;;
      *) sets+=(--set "$s") ;;
    esac
  done
  [[ $stop == *val_max* ]] || stop+=", 'val_max': 1024"
  [[ -z $none ]] || run="'epochs': 0${run#\'epochs\': $EPOCHS}"
  sets+=(--set "train.chain=({$run, 'stopping': {$stop}},)")
  [ -d "$wd/model" ] || "$PY" train.py --dataset "$D" --data-root "$ROOT" --workdir "$wd" \
      --init-from "${INIT:-$D}" --no-progress "${sets[@]}" 2>&1 | tee "results/chain/${D}_${v}_train.log"
  evaluate_to "$D" "$wd" "results/chain/${D}_${v}_val" --split val --k 20 8 2
done
