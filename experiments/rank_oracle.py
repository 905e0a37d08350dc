"""Validation-only probe: how good can a ranking before decoding be? Decode the coarse
intentions A6 keeps today (floor(keep_frac L^r) per scale), then keep only the top `--frac` of
L^r per scale by (a) the addresser's pre-decode score (today's ranking), (b) the score after
decoding, with the candidate head (what a perfectly distilled pre-decode ranking would keep),
(c) the distance of the decoded intention to the truth (an oracle), (d) greedy coverage
(`selection.greedy_cover`) of the addresser-weighted items by their stored destinations (known
before decoding, "cover_proxy") or by their decoded intentions ("cover_decoded"), and run the intent chain
(eq. 12-21, the full scores) on what is kept. Prints minFDE_20 of the intentions (the
trajectories' endpoints) mean ± std over the evaluation keys.

  python experiments/rank_oracle.py --checkpoint checkpoints/sdd --data-root ../shared/data \
      --frac 0.2 --json results/rank/sdd_oracle_kf0.2.json
"""
import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--data-root")
    ap.add_argument("--frac", type=float, default=0.2)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    ap.add_argument("--rules", nargs="+", default=["all", "pre", "full", "truth", "cover_proxy",
                                                     "cover_decoded"])
    ap.add_argument("--pool-frac", type=float, help="items decoded and chosen from, x L^r "
                    "(default: those A6 keeps, keep_frac)")
    ap.add_argument("--weight-temperature", type=float, default=1.0,
                    help="the cover rules weight the items by softmax(score x omega^r / this)")
    ap.add_argument("--json")
    args = ap.parse_args()

    import functools
    import math

    import jax
    import jax.numpy as jnp
    import numpy as np

    from dpiu_jax import intent, memory, model, models
    from dpiu_jax.data import iterate_batches, load_split
    from dpiu_jax.kde import masked_softmax
    from dpiu_jax.nn import Addresser, IntentionNet
    from dpiu_jax.selection import greedy_cover
    from dpiu_jax.transforms import future_to_frame, normalize

    cfg, params, banks, _ = models.load_checkpoint(args.checkpoint)
    val = load_split(cfg.data.dataset, "val", args.data_root, cfg.data)
    mods, ic = model.modules(cfg), cfg.intent
    keep = [intent.num_kept(L, ic) if args.pool_frac is None else
            max(1, int(math.floor(args.pool_frac * L + 1e-9))) for L in ic.num_retrieved]
    m = [max(1, int(math.floor(args.frac * L + 1e-9))) for L in ic.num_retrieved]

    @functools.partial(jax.jit, static_argnames=("rule",))
    def run(batch, key, rule):
        inputs, frame = normalize(batch, cfg.data)
        truth = future_to_frame(jnp.asarray(batch.fut), frame)[:, -1]
        feats = model.encode(params, inputs, cfg)
        coarse, scores = [], []
        for r, (net, addr, bank, q) in enumerate(zip(mods.ae, mods.addr, banks, feats)):
            _, cand = memory.retrieve(q, bank.keys, bank.valid, ic.prefilter[r])
            s = model.address(addr, params["addr"][r], q, bank, cand)
            s = jnp.where((cand >= 0) & bank.valid[cand], s, -jnp.inf)
            s_top, j = jax.lax.top_k(s, max(keep[r], ic.num_retrieved[r]))
            s_top, idx = s_top[:, :keep[r]], jnp.take_along_axis(cand, j[:, :keep[r]], 1)
            past = model.scale_inputs(inputs, net.window).past
            dest = net.apply(params["ae"][r], q, bank.values, idx, past, method=IntentionNet.decode_dest)
            full = s_top
            if cfg.model.candidate_hidden:
                full = s_top + addr.apply(params["addr"][r], q, dest, method=Addresser.candidate_score)
            ok = jnp.isfinite(s_top)
            if rule == "all":                # today: every decoded item
                coarse.append(dest), scores.append(full)
                continue
            if rule.startswith("cover"):     # the items whose points cover the p-weighted rest
                pts = dest if rule == "cover_decoded" else bank.dests[idx]
                z = s_top
                if rule == "cover_proxy_head":   # the candidate head on the stored destinations
                    z = s_top + addr.apply(params["addr"][r], q, pts, method=Addresser.candidate_score)
                w = jax.vmap(lambda z, v: masked_softmax(z, v))(jnp.where(ok, z * ic.omega[r] / args.weight_temperature, 0.0), ok)
                sel = jax.vmap(lambda y, ww, v: greedy_cover(y, ww, y, v, m[r]))(pts, w, ok)
            else:
                rank = {"pre": s_top, "full": full,
                        "truth": -jnp.linalg.norm(dest - truth[:, None], axis=-1)}[rule]
                _, sel = jax.lax.top_k(jnp.where(ok, rank, -jnp.inf), m[r])
            coarse.append(jnp.take_along_axis(dest, sel[..., None], 1))
            scores.append(jnp.take_along_axis(full, sel, 1))
        ints, _ = intent.predict_intentions(tuple(coarse), tuple(scores), key,
                                            model.chain_config(cfg), ic.num_intentions)
        return jnp.linalg.norm(ints - truth[:, None], axis=-1).min(-1) * frame.scale

    out = {"checkpoint": args.checkpoint, "frac": args.frac, "pool_frac": args.pool_frac,
           "weight_temperature": args.weight_temperature, "decoded_today": sum(keep),
           "kept": sum(m), "eval_seeds": args.seeds}
    rules = args.rules
    for rule in rules:
        per_key = []
        for s in args.seeds:
            key = jax.random.key(s)
            errs = [np.asarray(run(b, jax.random.fold_in(key, i), rule))[np.asarray(b.mask)]
                    for i, b in enumerate(iterate_batches(val, 512))]
            per_key.append(float(np.concatenate(errs).mean()))
        out[rule] = {"minFDE_20": float(np.mean(per_key)), "std": float(np.std(per_key, ddof=1)),
                     "per_key": per_key}
        print(f"{rule}: minFDE_20 {np.mean(per_key):.4f} ± {np.std(per_key, ddof=1):.4f} "
              f"({sum(m)} of {sum(keep)} decoded kept)", flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
