"""Validation-only probe: fine-tune the addresser of a trained model with another loss
("listwise": cross-entropy between softmax(score / tau) over the raw-cosine candidates and
softmax(-d^2 / 2 sigma^2) of their destination distance d to the truth; "all": the MemoNet
pseudo-label regressed on every candidate, far ones towards 0) and report the validation
intention minFDE_20 after every epoch at several prefilter widths (x the configured prefilter).
The shipped networks are not changed. Output quoted in docs/experiments.md: results/explore/addr_listwise_zara1.jsonl

  python experiments/addr_probe.py --checkpoint checkpoints/zara1 --data-root ../shared/data \
      --loss listwise --epochs 2 --lr 1e-3 --train-prefilter 1000 --eval-prefilter 1 2 4
"""
import argparse
import dataclasses
import functools
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--data-root")
    ap.add_argument("--loss", default="listwise")
    ap.add_argument("--epochs", type=int, default=1)
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--tau", type=float, default=0.1)
    ap.add_argument("--sigma", type=float, default=0.5, help="target width, x addr_label_thresh")
    ap.add_argument("--train-prefilter", type=int, default=1000)
    ap.add_argument("--eval-prefilter", type=float, nargs="+", default=[1.0])
    ap.add_argument("--out")
    args = ap.parse_args()

    import jax
    import jax.numpy as jnp
    import numpy as np

    from dpiu_jax import memory, model
    from dpiu_jax import models
    from dpiu_jax.data import iterate_batches
    from dpiu_jax.train import loop, stages

    cfg, params, banks, _ = models.load_checkpoint(args.checkpoint)
    train, val = loop.load_training_data(cfg, args.data_root)
    mods = model.modules(cfg)
    thr = cfg.train.addr_label_thresh

    def loss_fn(addr_params, batch):
        inputs, fut, _ = stages.prepare(batch, cfg)
        mask = jnp.asarray(batch.mask)
        feats = model.encode(params, inputs, cfg)
        total = 0.0
        for r, (q, bank) in enumerate(zip(feats, banks)):
            _, cand = memory.retrieve(q, bank.keys, bank.valid, args.train_prefilter)
            s = model.address(mods.addr[r], addr_params[r], q, bank, cand)
            d = jnp.linalg.norm(bank.dests[jnp.maximum(cand, 0)] - fut[:, None, -1], axis=-1)
            ok = (cand >= 0) & bank.valid[jnp.maximum(cand, 0)] & mask[:, None]
            if args.loss == "all":
                label = jnp.maximum(0.0, 1 - d / thr)
                total = total + jnp.sum(ok * (s - label) ** 2) / jnp.maximum(ok.sum(), 1.0)
            else:   # listwise: KL(softmax(-d^2 / 2 sigma^2) || softmax(s / tau)) over candidates
                sig = args.sigma * thr
                tgt = jax.nn.softmax(jnp.where(ok, -d ** 2 / (2 * sig ** 2), -jnp.inf), -1)
                logp = jax.nn.log_softmax(jnp.where(ok, s / args.tau, -jnp.inf), -1)
                per = -jnp.sum(jnp.where(ok, tgt * logp, 0.0), -1)
                total = total + stages.masked_mean(per, mask)
        return total

    @jax.jit
    def step(state, batch):
        loss, g = jax.value_and_grad(loss_fn)(state.params, batch)
        return state.apply_gradients(grads=g), loss

    def val_err(addr_params, mult):
        ic = cfg.intent
        pf = tuple(int(max(l, round(p * mult))) for p, l in zip(ic.prefilter, ic.num_retrieved))
        c = dataclasses.replace(cfg, intent=dataclasses.replace(ic, prefilter=pf))
        fn = _ie(c)
        key = jax.random.key(cfg.train.eval_seed)
        p = dict(params, addr=addr_params)
        (err,) = loop.map_rows(val, cfg.train.batch_size,
                                 lambda b, i: fn(p, banks, b, jax.random.fold_in(key, i)))
        return float(err.mean()), pf

    @functools.lru_cache(maxsize=None)
    def _ie(c):
        return jax.jit(functools.partial(stages.intention_eval, cfg=c, k=c.intent.num_intentions))

    def report(ep, ap_):
        for m in args.eval_prefilter:
            e, pf = val_err(ap_, m)
            rec = dict(checkpoint=args.checkpoint, loss=args.loss, lr=args.lr, tau=args.tau,
                       sigma=args.sigma, train_prefilter=args.train_prefilter, epoch=ep,
                       prefilter=pf, val_intent_minFDE=e)
            print(json.dumps(rec), flush=True)
            if args.out:
                with open(args.out, "a") as f:
                    f.write(json.dumps(rec) + "\n")

    if args.out:
        open(args.out, "w").close()
    report(0, params["addr"])
    state = stages.make_state(params["addr"], args.lr, cfg.train.clip)
    for ep in range(args.epochs):
        t0, ls = time.time(), []
        for b in iterate_batches(train, cfg.train.batch_size, shuffle=True, seed=0, epoch=ep):
            state, l = step(state, b)
            ls.append(l)
        print(f"epoch {ep + 1} loss {float(np.mean([float(x) for x in ls])):.4f} "
              f"{time.time() - t0:.0f}s", flush=True)
        report(ep + 1, state.params)


if __name__ == "__main__":
    main()
