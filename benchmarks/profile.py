"""Where the inference time goes: every piece of `model.predict` jitted and timed on its own at
the evaluation batch size (512 agents) and at batch 1, on a shipped checkpoint.

    python benchmarks/profile.py --checkpoint checkpoints/sdd --data-root ../shared/data \
        --json results/profile/sdd.json

Each row is the median of `--calls` calls after compilation and one warm-up call. The rows
split the pipeline into: encoders, per scale the raw-cosine scores (matmul) and their top-k,
the addresser (query and memory halves), the decoder of the L^r items, the intent chain
(eq. 12-21) with its k-means parts and with 8 / 2 restarts of 10 / 6 Lloyd iterations, and the
generator.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def timed(fn, *args, calls=10):
    """(median ms of `calls` calls after compilation and one warm-up, the output): the
    benchmark's own helpers (`benchmarks/bench.py`)."""
    from bench import _compile, _pct, _times
    c, _ = _compile(fn, *args)
    return 1e3 * _pct(_times(c, args, calls, warmup=1), 50), c(*args)


def profile(cfg, params, banks, batch, key, k, calls):
    import jax
    import jax.numpy as jnp

    from dpiu_jax import intent, kmeans, memory, model
    from dpiu_jax.nn import Addresser, IntentionNet
    from dpiu_jax.transforms import normalize

    mods, ic, rows = model.modules(cfg), cfg.intent, {}

    def row(name, fn, *args):
        ms, out = timed(fn, *args, calls=calls)
        rows[name] = round(ms, 3)
        return out

    inputs = row("normalize", lambda b: normalize(b, cfg.data)[0], batch)
    feats = row("encoders (3 scales)", lambda p, i: model.encode(p, i, cfg), params, inputs)
    coarse, scores = [], []
    for r, (net, addr, bank, q) in enumerate(zip(mods.ae, mods.addr, banks, feats)):
        P, L = ic.prefilter[r], ic.num_retrieved[r]
        sims = row(f"scale {r}: raw cosine scores [B, M] (matmul)",
                   lambda q, kk, v: jnp.where(v, memory._normalize(q) @ memory._normalize(kk).T, -jnp.inf),
                   q, bank.keys, bank.valid)
        row(f"scale {r}: top-{P} of the scores (lax.top_k)", lambda s: jax.lax.top_k(s, P), sims)
        _, cand = row(f"scale {r}: memory.retrieve (scores + top-k, chunked)",
                      lambda q, kk, v: memory.retrieve(q, kk, v, P), q, bank.keys, bank.valid)
        row(f"scale {r}: addresser W_m over the bank",
            lambda p, kk, vv: addr.apply(p, kk, vv, method=Addresser.memory_side), params["addr"][r],
            bank.keys, bank.values)
        s = row(f"scale {r}: addresser scores (model.address)",
                lambda p, q, bk, c: model.address(addr, p, q, bk, c), params["addr"][r], q, bank, cand)
        s = jnp.where((cand >= 0) & bank.valid[cand], s, -jnp.inf)
        s_top, j = row(f"scale {r}: top-{L} of the addresser scores", lambda s: jax.lax.top_k(s, L), s)
        n = intent.num_kept(L, ic)                           # A6: only the kept are decoded
        idx = jnp.take_along_axis(cand, j[:, :n], 1)
        past = model.scale_inputs(inputs, net.window).past
        coarse.append(row(f"scale {r}: decode the {n} kept items (decode_dest)",
                          lambda p, q, vals, i, pa: net.apply(p, q, vals, i, pa,
                                                              method=IntentionNet.decode_dest),
                          params["ae"][r], q, bank.values, idx, past))
        if cfg.model.candidate_hidden:                       # added to the addresser's scores
            s_top = s_top[:, :n] + row(
                f"scale {r}: candidate head over the {n} decoded",
                lambda p, q, d: addr.apply(p, q, d, method=Addresser.candidate_score),
                params["addr"][r], q, coarse[-1])
        scores.append(s_top[:, :n])
    row("coarse_intentions (all scales, one jit)", lambda p, bk, i: model.coarse_intentions(p, bk, i, cfg)[:2],
        params, banks, inputs)
    coarse, scores = tuple(coarse), tuple(scores)
    ints, _ = row("intent chain (eq. 12-21)",
                  lambda c, s, kk: intent.predict_intentions(c, s, kk, model.chain_config(cfg), k),
                  coarse, scores, key)
    n_all = sum(c.shape[1] for c in coarse)
    pts = jnp.concatenate(coarse, 1)
    w = jnp.ones(pts.shape[:2]) / n_all
    keys = jax.random.split(key, pts.shape[0])
    init = row(f"  k-means++ init, {ic.num_intentions - 1} clusters of {n_all} items",
               jax.vmap(lambda p, w, kk: kmeans.kmeans_init(p, w, kk, ic.num_intentions - 1)), pts, w, keys)
    row(f"  {ic.kmeans_iters} Lloyd iterations, same",
        jax.vmap(lambda p, w, c: kmeans.lloyd(p, w, c, ic.kmeans_iters)), pts, w, init)
    from dpiu_jax import config as config_lib
    for r, it in ((8, 10), (2, 10), (2, 6)):     # eq. 15-16's restarts x Lloyd iterations
        cc = config_lib.replace(model.chain_config(cfg), selection_restarts=r, kmeans_iters=it)
        row(f"intent chain with {r} k-means restarts of {it} Lloyd iterations",
            lambda c, s, kk, cc=cc: intent.predict_intentions(c, s, kk, cc, k), coarse, scores, key)
    row("generator", lambda p, f, i, kk: model.generate(p, f, i, kk, cfg), params, feats[0], ints, key)
    row("model.predict (the whole pipeline)",
        lambda p, bk, b, kk: model.predict(p, bk, b, kk, cfg=cfg, k=k), params, banks, batch, key)
    if hasattr(model, "prepare_banks"):    # absent before the ReadyBank change
        ready = model.prepare_banks(params, banks, cfg)
        row("coarse_intentions with ReadyBanks (model.prepare_banks)",
            lambda p, bk, i: model.coarse_intentions(p, bk, i, cfg)[:2], params, ready, inputs)
        row("model.predict with ReadyBanks (what evaluate.py and Predictor run)",
            lambda p, bk, b, kk: model.predict(p, bk, b, kk, cfg=cfg, k=k), params, ready, batch, key)
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", default="checkpoints/sdd")
    ap.add_argument("--data-root", default="../shared/data")
    ap.add_argument("--split", default="test")
    ap.add_argument("--calls", type=int, default=10)
    ap.add_argument("--batch", type=int, nargs="+", default=[512, 1])
    ap.add_argument("--json")
    args = ap.parse_args(argv)
    import jax

    from dpiu_jax.data import batch_from_samples, load_split
    from dpiu_jax.models import load_checkpoint
    cfg, params, banks, _ = load_checkpoint(args.checkpoint)
    samples = load_split(cfg.data.dataset, args.split, args.data_root, cfg.data)
    out = {"checkpoint": args.checkpoint, "dataset": cfg.data.dataset, "calls": args.calls,
           "jax": jax.__version__, "ms": {}}
    for b in args.batch:
        batch = batch_from_samples(samples, list(range(b)), b)
        out["ms"][f"batch_{b}"] = rows = profile(cfg, params, banks, batch, jax.random.key(0), 20, args.calls)
        print(f"batch {b}:")
        for name, ms in rows.items():
            print(f"  {ms:10.2f} ms  {name}")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
