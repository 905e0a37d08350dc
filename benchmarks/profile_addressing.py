"""The addresser's cosine (eq. 10) before and after its bank side was normalised once.

    python benchmarks/profile_addressing.py --json results/profile/addressing.json

Random queries, bank and candidates of SDD's shapes (D = 64; SDD's export banks hold 24,576 rows
per scale, its training banks 16,384), each form jitted on its own, median of 20 calls after a
warm-up; run it with nothing else on the machine.
- `inference_ms` (batch 512, P = 200 / 225 / 300 candidates per scale): `nn.cosine` of the
  gathered W_m rows, each divided by its norm (the code before), against the product with rows
  normalised once in `prepare_banks` (`model.unit_cosine`, now), and whether the scores are the
  same floats.
- `training_ms` (batch 1024, P = 300, the addresser's MLPs): forward + backward of a squared
  loss on `model.address` as before (the gathered rows normalised inside the cosine), with the
  rows normalised first (`contract=False`) and as one contraction (`contract=True`, the
  training step's form), with the largest relative difference of the gradients.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", required=True)
    args = ap.parse_args(argv)
    import jax
    import jax.numpy as jnp

    from dpiu_jax import memory, model
    from bench import machine_info, median_ms
    from dpiu_jax.nn import Addresser, cosine

    d = 64
    ks = jax.random.split(jax.random.key(0), 6)
    out = {"inference_ms": {}, "training_ms": {}}
    m = 24576
    eq, em = jax.random.normal(ks[0], (512, d)), jax.random.normal(ks[1], (m, d))
    emu = memory.unit(em)
    before = jax.jit(lambda eq, em, c: cosine(eq[:, None], em[c]))
    now = jax.jit(lambda eq, emu, c: (memory.unit(eq)[:, None] * emu[c]).sum(-1))
    for p in (200, 225, 300):
        cand = jax.random.randint(ks[2], (512, p), 0, m)
        out["inference_ms"][f"P_{p}"] = {
            "before": median_ms(before, eq, em, cand), "now": median_ms(now, eq, emu, cand),
            "same_floats": bool((before(eq, em, cand) == now(eq, emu, cand)).all())}
    print(out["inference_ms"], flush=True)

    b, m, p = 1024, 16384, 300
    addr = Addresser(dim=d, hidden=(128, 128))
    q, keys = jax.random.normal(ks[3], (b, d)), jax.random.normal(ks[4], (m, d))
    cand = jax.random.randint(ks[5], (b, p), 0, m)
    bank = memory.Bank(keys, keys[:, : d // 2], None, None, None)   # address reads keys (values)
    label = jax.random.uniform(ks[2], (b, p))
    params = addr.init(ks[0], q, keys[:2][None].repeat(b, 0))

    def old_scores(pa):
        e = addr.apply(pa, keys, method=Addresser.embed_memory)[cand]
        return cosine(addr.apply(pa, q, method=Addresser.embed_query)[:, None], e)
    forms = {"before": old_scores,
             "rows_normalised_first": lambda pa: model.address(addr, pa, q, bank, cand),
             "contraction": lambda pa: model.address(addr, pa, q, bank, cand, contract=True)}
    grads = {}
    for name, f in forms.items():
        g = jax.jit(jax.grad(lambda pa, f=f: ((f(pa) - label) ** 2).sum()))
        out["training_ms"][name] = median_ms(g, params)
        grads[name] = g(params)
    ref = jax.tree.leaves(grads["before"])
    out["training_ms"]["max_relative_gradient_difference"] = {
        name: max(float(jnp.abs(x - y).max() / jnp.abs(x).max()) for x, y in zip(ref, jax.tree.leaves(gr)))
        for name, gr in grads.items() if name != "before"}
    print(out["training_ms"], flush=True)
    out["machine"], out["jax"] = machine_info(), jax.__version__
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
