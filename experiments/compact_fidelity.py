"""How much an int8 bank changes the predictions, against the pipeline's own sensitivity
(issue 13, item 4), on validation: the shipped model with its banks as stored (float16),
with int8 keys only, int8 values only, both (one float16 scale per row, `compact_banks.int8_rows`),
and, as the control, with the values multiplied by 1 + 2e-7 N(0, 1) (a last-bit change, four
seeds): what any change of floating-point results does to the metrics through the top-k and
k-means decisions.

    python experiments/compact_fidelity.py --data-root ../shared/data sdd eth zara1
    -> results/compact_fidelity/<dataset>.json (--split test: test_<dataset>.json, the
    headline protocol, for the record; nothing is chosen on it)
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from compact_banks import int8_rows  # noqa: E402

from dpiu_jax.data import load_split  # noqa: E402
from dpiu_jax.evaluation import evaluate_model  # noqa: E402
from dpiu_jax.models import load_checkpoint  # noqa: E402


def int8_round_trip(x, n):
    """The first n rows of x [M, D] through int8 with a per-row scale; the rest unchanged."""
    x = np.asarray(x, np.float32).copy()
    q, s = int8_rows(x[:n])
    x[:n] = q * s.astype(np.float32)[:, None]
    return jnp.asarray(x)


def variants(banks):
    n = [int(np.asarray(b.valid).sum()) for b in banks]
    yield "int8_keys", tuple(b._replace(keys=int8_round_trip(b.keys, m)) for b, m in zip(banks, n))
    yield "int8_values", tuple(b._replace(values=int8_round_trip(b.values, m)) for b, m in zip(banks, n))
    yield "int8_both", tuple(b._replace(keys=int8_round_trip(b.keys, m), values=int8_round_trip(b.values, m))
                             for b, m in zip(banks, n))
    for seed in range(4):
        rng = np.random.default_rng(seed)
        last_bit = lambda x: jnp.asarray(np.asarray(x, np.float32) * (
            1 + 2e-7 * rng.standard_normal(x.shape).astype(np.float32)))
        yield f"last_bit_values_seed{seed}", tuple(b._replace(values=last_bit(b.values)) for b in banks)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data-root", default="../shared/data")
    ap.add_argument("--split", default="val")
    ap.add_argument("datasets", nargs="+")
    args = ap.parse_args()
    for d in args.datasets:
        cfg, params, banks, _ = load_checkpoint(f"checkpoints/{d}")
        samples = load_split(cfg.data.dataset, args.split, args.data_root, cfg.data)
        base, _ = evaluate_model(cfg, params, banks, samples, [20])
        base.pop("seconds", None)
        rec = {"dataset": d, "split": args.split, "agents": len(samples), "stored": base, "variants": {}}
        for name, vb in variants(banks):
            r, _ = evaluate_model(cfg, params, vb, samples, [20])
            rec["variants"][name] = {k: r[k] / base[k] - 1 for k in base}
            print(d, name, {k: f"{100 * v:+.2f}%" for k, v in rec["variants"][name].items()}, flush=True)
        out = Path("results/compact_fidelity") / (f"{d}.json" if args.split == "val"
                                         else f"{args.split}_{d}.json")
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(rec, indent=2) + "\n")


if __name__ == "__main__":
    main()
