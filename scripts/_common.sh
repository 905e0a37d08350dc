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
# The evaluation keys of the shipped models' test records (results/models/, mean ± std over
# them): KEYS="0 1 2 3 4" unless set; KEYS= (empty) the config's one fixed key
# (train.eval_seed), KEYS=N the key N alone.
SHIPPED_KEYS=${KEYS-0 1 2 3 4}
key_args() {   # key_args KEY...: evaluate.py's arguments for these keys (none, --seed N, --seeds ...)
  case $# in
    0) ;;
    1) echo "--seed $1" ;;
    *) echo "--seeds $*" ;;
  esac
}
