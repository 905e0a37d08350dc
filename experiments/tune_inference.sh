#!/usr/bin/env bash
# Per-scene inference settings of eq. 12-16 chosen on VALIDATION (shipped ETH-UCY checkpoints as
# shipped, exported banks included): the sharper inclination softmax (omega x 10), fewer coarse
# intentions (L^r = 120/180/240, as on SDD), and both, against the paper's ETH-UCY settings -> results/explore/tune/<d>_<variant>.json.
# A variant is adopted in configs/_eth_ucy.py where it lowers validation minFDE_20 by more than 1 %.
#   bash experiments/tune_inference.sh [DATA_ROOT] [datasets...]
set -euo pipefail
ROOT=${1:-${DPIU_DATA:-../shared/data}}
shift || true
SETS=${*:-"zara1 hotel zara2 eth univ"}
PY=${PY:-.venv/bin/python}
OUT=results/explore/tune
mkdir -p "$OUT"
PAPER_L="intent.num_retrieved=(320, 400, 480);intent.prefilter=(400, 500, 600)"
L120="intent.num_retrieved=(120, 180, 240);intent.prefilter=(150, 225, 300)"
W1="intent.omega=(0.8, 0.7, 0.6)"
W10="intent.omega=(8.0, 7.0, 6.0)"
# every variant names all three settings, so it does not depend on the checkpoint's own
declare -A VAR=(
  [base]="$W1;$PAPER_L"
  [w10]="$W10;$PAPER_L"
  [n120]="$W1;$L120"
  [w10n120]="$W10;$L120"
)
for d in $SETS; do
  for v in base w10 n120 w10n120; do
    [ -f "$OUT/${d}_$v.json" ] && continue
    args=()
    IFS=';' read -ra kvs <<< "${VAR[$v]}"
    for kv in "${kvs[@]}"; do args+=(--set "$kv"); done
    "$PY" evaluate.py --dataset "$d" --data-root "$ROOT" --checkpoint "checkpoints/$d" --k 20 \
        --split val "${args[@]}" --json "$OUT/${d}_$v.json" 2>&1 | grep -v -e '^WARNING' -e 'Warn'
  done
done
