"""What a compact checkpoint format would cost (issue 13, item 4), measured on the shipped
checkpoints: the size of an inference-only checkpoint (no discriminator, no optimizer state,
no eq. 9 start/destination columns, only the valid bank rows) with the banks as float16
(lossless against today's files) or as int8 with one float16 scale per row, and the test
metrics of the int8 banks against today's.

    python experiments/compact_banks.py --data-root ../shared/data [datasets...]
    -> results/compact/<dataset>.json

Nothing here is shipped: the checkpoints are not rewritten.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from dpiu_jax.data import load_split  # noqa: E402
from dpiu_jax.evaluation import evaluate_model  # noqa: E402
from dpiu_jax.models import load_checkpoint  # noqa: E402
from dpiu_jax import checkpoint  # noqa: E402


def int8_rows(x):
    """[n, D] -> int8 [n, D] and float16 scales [n] (x ~ q * scale). The host-side NumPy form of
    `checkpoint.int8_rows`, which made results/compact/; the two differ at a handful of exact .5
    ties (XLA's division), so the measurement keeps its own."""
    x = np.asarray(x, np.float32)
    s = (np.abs(x).max(1) / 127).astype(np.float16)
    s = np.where(s == 0, np.float16(1), s)
    return np.clip(np.round(x / s.astype(np.float32)[:, None]), -127, 127).astype(np.int8), s


def du_mb(path):
    return int(subprocess.run(["du", "-sk", str(path)], capture_output=True, text=True).stdout.split()[0]) / 1024


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data-root", default="../shared/data")
    ap.add_argument("datasets", nargs="*", default=["eth", "hotel", "univ", "zara1", "zara2", "sdd", "apolloscape"])
    args = ap.parse_args()
    out_dir = Path("results/compact")
    out_dir.mkdir(parents=True, exist_ok=True)
    for d in args.datasets:
        cfg, params, banks, meta = load_checkpoint(f"checkpoints/{d}")
        infer_params = {k: v for k, v in params.items() if k != "disc"}
        n = [int(np.asarray(b.valid).sum()) for b in banks]
        f16 = tuple({"keys": np.asarray(b.keys[:m], np.float16), "values": np.asarray(b.values[:m], np.float16)}
                    for b, m in zip(banks, n))
        q8 = []
        for b, m in zip(banks, n):
            kq, ks = int8_rows(b.keys[:m])
            vq, vs = int8_rows(b.values[:m])
            q8.append({"keys": kq, "key_scale": ks, "values": vq, "value_scale": vs})
        sizes = {"today_mb": du_mb(f"checkpoints/{d}")}
        with tempfile.TemporaryDirectory() as tmp:
            for name, tree in (("float16_valid_rows_mb", f16), ("int8_valid_rows_mb", tuple(q8))):
                m = checkpoint.Manager(Path(tmp) / name, max_to_keep=1)
                m.save(1, {"params": infer_params, "banks": tree}, {"note": name})
                m.close()
                sizes[name] = du_mb(Path(tmp) / name)
        deq = tuple(b._replace(keys=jnp.asarray(np.concatenate([q["keys"] * q["key_scale"].astype(np.float32)[:, None],
                                                                  np.zeros((b.keys.shape[0] - m, b.keys.shape[1]), np.float32)])),
                               values=jnp.asarray(np.concatenate([q["values"] * q["value_scale"].astype(np.float32)[:, None],
                                                                    np.zeros((b.values.shape[0] - m, b.values.shape[1]), np.float32)])))
                    for b, q, m in zip(banks, q8, n))
        samples = load_split(cfg.data.dataset, "test", args.data_root, cfg.data)
        before, _ = evaluate_model(cfg, params, banks, samples, [20])
        after, _ = evaluate_model(cfg, params, deq, samples, [20])
        rec = {"dataset": d, "bank_rows": n, "sizes_mb": sizes, "int8": after, "today": before,
               "relative_change": {k: after[k] / before[k] - 1 for k in before if k != "seconds"}}
        (out_dir / f"{d}.json").write_text(json.dumps(rec, indent=2) + "\n")
        print(d, json.dumps(sizes), {k: f"{100 * v:+.2f}%" for k, v in rec["relative_change"].items()}, flush=True)


if __name__ == "__main__":
    main()
