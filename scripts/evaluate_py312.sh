#!/usr/bin/env bash
# The headline table under the newer stack (Python 3.12, requirements/py312.txt):
#   make install PY=python3.12 && bash scripts/evaluate_py312.sh [DATA_ROOT]   # DATASETS="zara1 zara2" for some
# -> results/models_py312/<d>.{json,txt}, compared with results/models/ by scripts/tables.py (table:py312).
set -euo pipefail
ROOT=${1:-${DPIU_DATA:-../shared/data}}
PY=${PY:-.venv312/bin/python}
source "$(dirname "$0")/_common.sh"
mkdir -p results/models_py312
for d in ${DATASETS:-eth hotel univ zara1 zara2 sdd apolloscape}; do
  evaluate_to "$d" "checkpoints/$d" "results/models_py312/$d" --no-calibration
done
