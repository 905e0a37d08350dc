"""Validation-only exploration of inference settings for a trained model (never the test split).

Rebuilds the memory banks at each --capacity from the checkpoint's own autoencoders, then
evaluates the validation split at K = 20 for every --variant (config overrides, as for
evaluate.py --set), and reports the oracle: the best of all decoded coarse intentions.
One JSON line per run goes to stdout and to --out.

  python experiments/explore.py --checkpoint checkpoints/sdd --data-root ../shared/data \\
      --capacity 8192 16384 --variant "intent.kmeans_iters=30" \\
      --variant "intent.num_retrieved=(60, 90, 120);intent.prefilter=(200, 225, 300)" --out results/explore/sdd.jsonl
"""
import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--data-root")
    ap.add_argument("--capacity", type=int, nargs="+", help="bank sizes to rebuild (default: as trained)")
    ap.add_argument("--variant", action="append", default=[],
                    help="KEY=VALUE overrides separated by ';' (one run), at the largest capacity")
    ap.add_argument("--train-fraction", type=float, nargs="+", default=[],
                    help="also rebuild the banks from a fixed random part of the training "
                         "samples (how accuracy grows with the memory size)")
    ap.add_argument("--bank-augment", nargs="+", default=[], metavar="KINDS",
                    help="also rebuild the banks from the training samples plus augmented copies, "
                         "e.g. reverse mirror reverse,mirror (loop.bank_samples)")
    ap.add_argument("--out", required=True)
    args = ap.parse_args()

    import jax
    import jax.numpy as jnp
    import numpy as np

    from dpiu_jax import config as config_lib
    from dpiu_jax import models
    from dpiu_jax import evaluation, model
    from dpiu_jax.data import load_split
    from dpiu_jax import checkpoint
    from dpiu_jax.train import loop, stages

    cfg, params, _, _ = models.load_checkpoint(args.checkpoint)
    val = load_split(cfg.data.dataset, "val", args.data_root, cfg.data)
    out = open(args.out, "w")

    def emit(rec):
        line = json.dumps(dict(dataset=cfg.data.dataset, split="val", n=len(val), **rec))
        print(line, flush=True)
        out.write(line + "\n")

    caps = args.capacity or [cfg.memory.capacity]
    train, _ = loop.load_training_data(cfg, args.data_root)
    store = cfg.memory.store_dtype

    def build(cap, samples=train):
        bs, _ = loop.build_banks(cfg, params["ae"], samples, capacity=cap)
        # the same float round-off as a shipped checkpoint
        return checkpoint.cast_banks(checkpoint.cast_banks(bs, store), jnp.float32)

    @jax.jit
    def oracle(banks, batch):
        inputs, fut, frame = stages.prepare(batch, cfg)
        coarse, _, _ = model.coarse_intentions(params, banks, inputs, cfg)
        err = jnp.linalg.norm(jnp.concatenate(coarse, 1) - fut[:, None, -1], axis=-1).min(-1)
        return err * frame.scale

    def run(banks, cap, overrides, **extra):
        c = config_lib.replace(cfg, **overrides) if overrides else cfg
        res, _ = evaluation.evaluate_model(c, params, banks, val, [20])
        items = int(sum(np.asarray(b.valid).sum() for b in banks))
        emit(dict(capacity=cap, bank_items=items, overrides=overrides, **extra,
                  **{k: res[k] for k in ("minADE_20", "minFDE_20", "ADE_at_minFDE_20")}))

    for cap in caps:
        banks = build(cap)
        run(banks, cap, {})
    order = np.random.default_rng(0).permutation(len(train))
    for frac in args.train_fraction:
        part = train.subset(np.sort(order[:int(round(frac * len(train)))]))
        run(build(caps[-1], part), caps[-1], {}, train_fraction=frac)
    for kinds in args.bank_augment:
        aug = tuple(kinds.split(","))
        part = loop.bank_samples(train, aug)
        run(build(max(caps[-1], 2 ** int(np.ceil(np.log2(len(part))))), part), caps[-1], {},
            bank_augment=aug)
    (orc,) = loop.map_rows(val, 512, lambda b, i: oracle(banks, b))
    emit(dict(capacity=caps[-1], oracle_min_over_all_coarse_intentions=float(orc.mean())))
    for v in args.variant:
        run(banks, caps[-1], config_lib.parse_overrides(v.split(";")))
    out.close()


if __name__ == "__main__":
    main()
