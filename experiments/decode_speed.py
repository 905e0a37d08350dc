"""Back to back in one process: the SDD test split (K = 20) with every kept coarse intention
decoded and with intent.decode_frac = 0.2 (a quarter, chosen by coverage), three alternating
rounds.

    python experiments/decode_speed.py > results/rank/speed_sdd_decode_frac.txt
"""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from dpiu_jax import config as config_lib, models  # noqa: E402
from dpiu_jax.data import load_split  # noqa: E402
from dpiu_jax.evaluation import predict_split  # noqa: E402

cfg, params, banks, _ = models.load_checkpoint("checkpoints/sdd")
test = load_split("sdd", "test", sys.argv[1] if len(sys.argv) > 1 else "../shared/data", cfg.data)
cfgs = {f: config_lib.replace(cfg, **{"intent.decode_frac": f}) for f in (0.0, 0.2)}
out = {0.0: [], 0.2: []}
for rnd in range(3):
    for f, c in cfgs.items():
        _, sec = predict_split(c, params, banks, test, 20)
        out[f].append(sec)
for f, v in out.items():
    print(f"decode_frac {f}: SDD test split (2,829 agents, K = 20) {sorted(v)[1]:.2f} s median of {['%.2f' % x for x in v]}")
