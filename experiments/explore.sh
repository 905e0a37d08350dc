#!/usr/bin/env bash
# The validation-only explorations quoted in docs/experiments.md ("What was tried") -> results/explore/
# (the training variants, width 64, batch 64 and rotation on zara1, are single train.py
# commands: first line of results/explore/{w64,b64}_zara1.log, results/explore/rotate/zara1_rotate.log).
# Several explorations ran on earlier checkpoints (before the bigger banks and the per-split
# inference settings), as docs/experiments.md says; re-running them on the shipped ones gives other numbers.
#   bash experiments/explore.sh [DATA_ROOT]
set -euo pipefail
ROOT=${1:-${DPIU_DATA:-../shared/data}}
PY=${PY:-.venv/bin/python}
mkdir -p results/explore
"$PY" experiments/explore.py --checkpoint checkpoints/sdd --data-root "$ROOT" --capacity 8192 16384 \
  --variant "intent.kmeans_iters=30" \
  --variant "intent.omega=(2.4, 2.1, 1.8)" \
  --variant "intent.omega=(8.0, 7.0, 6.0)" \
  --variant "intent.num_retrieved=(60, 90, 120)" \
  --variant "intent.num_retrieved=(200, 225, 300)" \
  --variant "intent.prefilter=(120, 180, 240)" \
  --variant "intent.prefilter=(300, 400, 500)" \
  --variant "intent.keep_frac=1.0" \
  --variant "intent.keep_frac=0.5" \
  --variant "intent.kde_bandwidth=0.4" \
  --out results/explore/sdd.jsonl 2>&1 | grep -v -e '^WARNING' -e 'Warn'
# ETH-UCY: the number of retrieved items, dropout, inclination sharpness, one scale (zara1, hotel)
for d in zara1 hotel; do
  "$PY" experiments/explore.py --checkpoint "checkpoints/$d" --data-root "$ROOT" \
    --variant "intent.num_retrieved=(120, 180, 240);intent.prefilter=(150, 225, 300)" \
    --variant "intent.num_retrieved=(200, 250, 300);intent.prefilter=(250, 310, 375)" \
    --variant "intent.num_retrieved=(640, 800, 960);intent.prefilter=(800, 1000, 1200)" \
    --variant "intent.keep_frac=1.0" \
    --variant "intent.omega=(8.0, 7.0, 6.0)" \
    --variant "intent.use_multiscale=False;intent.num_retrieved=(320, 400, 480)" \
    --out "results/explore/$d.jsonl" 2>&1 | grep -v -e '^WARNING' -e 'Warn'
done
# A retrained addresser (listwise pseudo-label over 1,000 raw-cosine candidates), zara1
"$PY" experiments/addr_probe.py --checkpoint checkpoints/zara1 --data-root "$ROOT" --loss listwise \
  --epochs 2 --lr 1e-3 --train-prefilter 1000 --eval-prefilter 1 2.5 10 \
  --out results/explore/addr_listwise_zara1.jsonl 2>&1 | grep -v -e '^WARNING' -e 'Warn'
# Memory size: banks from a random 25/50/75 % of the training samples, and banks doubled with
# time-reversed and/or mirrored copies (memory.export_augment is chosen from these)
for d in zara1 sdd; do
  "$PY" experiments/explore.py --checkpoint "checkpoints/$d" --data-root "$ROOT" --train-fraction 0.25 0.5 0.75 \
    --out "results/explore/bank_size_$d.jsonl" 2>&1 | grep -v -e '^WARNING' -e 'Warn'
done
for d in zara1 hotel eth univ; do
  "$PY" experiments/explore.py --checkpoint "checkpoints/$d" --data-root "$ROOT" \
    --bank-augment reverse mirror reverse,mirror \
    --out "results/explore/bank_augment_$d.jsonl" 2>&1 | grep -v -e '^WARNING' -e 'Warn'
done
"$PY" experiments/explore.py --checkpoint checkpoints/zara2 --data-root "$ROOT" --bank-augment reverse \
  --out results/explore/bank_augment_zara2.jsonl 2>&1 | grep -v -e '^WARNING' -e 'Warn'
"$PY" experiments/explore.py --checkpoint checkpoints/sdd --data-root "$ROOT" --bank-augment mirror \
  --out results/explore/bank_augment_sdd.jsonl 2>&1 | grep -v -e '^WARNING' -e 'Warn'
# Per-split inference settings on the shipped ETH-UCY models (configs/_eth_ucy.py INTENT)
bash experiments/tune_inference.sh "$ROOT"
# SDD (already L^r = 120/180/240): omega x 10 on validation
for v in base w10; do
  o=(); [ "$v" = w10 ] && o=(--set "intent.omega=(8.0, 7.0, 6.0)")
  "$PY" evaluate.py --dataset sdd --data-root "$ROOT" --checkpoint checkpoints/sdd --k 20 --split val \
    "${o[@]}" --json "results/explore/tune/sdd_$v.json" 2>&1 | grep -v -e '^WARNING' -e 'Warn'
done
