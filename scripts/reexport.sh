#!/usr/bin/env bash
# Re-export trained workdirs with the memory.export_* settings of the committed configs
# (networks unchanged; banks rebuilt by scripts/export_banks.py, the function Trainer.export
# uses) and evaluate them, as done for the shipped models whose config gained an exported-bank
# augmentation after they were trained. A fresh train.py run exports the same banks itself.
#   bash scripts/reexport.sh DATA_ROOT DATASET WORKDIR OUT_BASE   # -> WORKDIR_export/, OUT_BASE.{json,txt}
set -euo pipefail
ROOT=$1; d=$2; w=$3; out=$4
source "$(dirname "$0")/_common.sh"
rm -rf "${w}_export"
"$PY" scripts/export_banks.py --checkpoint "$w" --dataset "$d" --data-root "$ROOT" --out "${w}_export" \
    2>&1 | grep -v -e '^WARNING' -e 'Warn'
evaluate_to "$d" "${w}_export" "$out"
