# Shared by the scripts/*.sh drivers (source it): the README's evaluate command.
#   evaluate_to DATASET CHECKPOINT OUT_BASE [extra evaluate.py args...]
# writes OUT_BASE.json (raw metrics) and OUT_BASE.txt (the printed table).
PY=${PY:-.venv/bin/python}
evaluate_to() {
  local d=$1 ckpt=$2 out=$3
  shift 3
  "$PY" evaluate.py --dataset "$d" --data-root "$ROOT" --checkpoint "$ckpt" --k 20 "$@" \
      --json "$out.json" | tee "$out.txt"
}
