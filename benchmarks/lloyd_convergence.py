"""How many of its Lloyd iterations each k-means of the intent chain needs (issue 14: would a
loop that stops at the fixed point save time?), on the first batch of a shipped model's test split.

    python benchmarks/lloyd_convergence.py --checkpoint checkpoints/sdd --data-root ../shared/data \
        --json results/profile/lloyd_convergence.json

Every k-means of `model.intention_points` is replaced (rows "intent": eq. 17 per scale, and
eq. 15-16 too when the config runs one plain k-means there; "selection": eq. 15-16 in
`selection.select_centers` with its restarts) by the same k-means++ seeding and Lloyd
iterations, one `kmeans.lloyd` step at a time, counting the iterations that still moved a centre
(any bit). A stopping loop run under `vmap` ends when every clustering of the batch has
stopped, so what it could save is set by the largest count of each vmapped group.
"""
from __future__ import annotations

import argparse
import collections
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def counting_kmeans(tag, record):
    import jax
    import jax.numpy as jnp

    from dpiu_jax import kmeans as km

    def kmeans(points, weights, key, num_clusters, num_iters):
        init = km.kmeans_init(points, weights, key, num_clusters)

        def body(i, carry):
            c, last = carry
            new = km.lloyd(points, weights, c, 1)[0]
            return new, jnp.where(jnp.any(new != c), i + 1, last)

        _, last = jax.lax.fori_loop(0, num_iters, body, (init, jnp.int32(0)))
        jax.debug.callback(lambda v: record[tag].append(int(v)), last)
        return km.lloyd(points, weights, init, num_iters)
    return kmeans


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", default="checkpoints/sdd")
    ap.add_argument("--data-root", default="../shared/data")
    ap.add_argument("--batch", type=int, default=512)
    ap.add_argument("--json")
    args = ap.parse_args()

    import jax
    import numpy as np

    from dpiu_jax import intent, model, selection
    from dpiu_jax.data import iterate_batches, load_split
    from dpiu_jax.models import load_checkpoint

    record = collections.defaultdict(list)
    intent.kmeans = counting_kmeans("intent", record)
    selection.kmeans = counting_kmeans("selection", record)
    cfg, params, banks, _ = load_checkpoint(args.checkpoint)
    batch = next(iterate_batches(load_split(cfg.data.dataset, "test", args.data_root, cfg.data), args.batch))
    f = jax.jit(model.intention_points, static_argnames=("cfg", "k"))
    jax.block_until_ready(f(params, banks, batch, jax.random.key(0), cfg=cfg, k=20))
    rec = {"checkpoint": args.checkpoint, "dataset": cfg.data.dataset, "agents": int(batch.obs.shape[0]),
           "kmeans_iters": cfg.intent.kmeans_iters, "selection_restarts": cfg.intent.selection_restarts}
    for tag, v in sorted(record.items()):
        v = np.asarray(v)
        rec[tag] = {"clusterings": int(v.size),
                    "histogram_of_moving_iterations": np.bincount(v, minlength=cfg.intent.kmeans_iters + 1).tolist(),
                    "share_still_moving_at_the_last": float(np.mean(v == cfg.intent.kmeans_iters)),
                    "mean_moving_iterations": float(v.mean()),
                    # iterations saved by stopping each clustering on its own at its fixed point
                    "saved_if_each_stopped_alone": float(1 - v.mean() / cfg.intent.kmeans_iters),
                    "max": int(v.max())}
        print(tag, rec[tag])
    if args.json:
        Path(args.json).write_text(json.dumps(rec, indent=1) + "\n")


if __name__ == "__main__":
    main()
