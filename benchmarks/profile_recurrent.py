"""What the cGAN step is made of, and what its GRUs cost in other formulations (issues 14, 15).

    python benchmarks/profile_recurrent.py --json results/profile/recurrent.json

Random inputs of SDD's shapes, SDD's network widths, each piece jitted on its own, median of 20
calls after a warm-up; run it with nothing else on the machine. Four parts:
- `gan_step_ms`: the pieces of `stages.gan_step` at batch 256: the generator forward, forward +
  backward (its vjp), the discriminator loss with its gradient (real and fake continuations after
  the shared past) and the generator's adversarial gradient through the discriminator.
- `generator_ms`: the generator's GRU, which reads the same f_traj at every step, as flax's
  `nn.RNN(nn.GRUCell)` over the broadcast inputs (the code before) and as
  `gan.gru_constant_input` (input projections once), at training (256 rows, forward + backward)
  and inference size (512 agents x K = 20, forward), and whether their outputs are the same floats.
- `gru_variants_ms`: forward + backward of one GRU at the training shapes (the autoencoder's
  node encoder over 9 x 256 windows of 8 steps; the discriminator's continuation [512, 12] and
  whole sequence [256, 20]) as flax's scanned cell, unrolled (2 and all steps), rematerialised
  (`nn.remat`, saving nothing), with the input projections of all steps hoisted before the scan,
  and with a hand-written backward pass (`jax.custom_vjp`: fused gates, one recurrent matmul per
  step backward, weight gradients as matmuls over all steps).
- `copy_bandwidth_gb_s`: NumPy copies of 1 to 128 MB, the memory bandwidth these steps lean on.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def _custom_vjp_gru():
    """A GRU over [T, B, C] from h0 [B, H] with a hand-written backward pass (the probe)."""
    import jax
    import jax.numpy as jnp

    def forward(wi, bi, wh, bhn, x, h0):
        hd = h0.shape[-1]
        xi = x @ wi + bi                                                      # [T, B, 3H]

        def step(h, xt):
            hh = h @ wh
            r = jax.nn.sigmoid(xt[:, :hd] + hh[:, :hd])
            z = jax.nn.sigmoid(xt[:, hd:2 * hd] + hh[:, hd:2 * hd])
            hn = hh[:, 2 * hd:] + bhn
            n = jnp.tanh(xt[:, 2 * hd:] + r * hn)
            new = (1.0 - z) * n + z * h
            return new, (new, h, r, z, n, hn)
        _, (hs, *saved) = jax.lax.scan(step, h0, xi)
        return hs, saved

    @jax.custom_vjp
    def gru(wi, bi, wh, bhn, x, h0):
        return forward(wi, bi, wh, bhn, x, h0)[0]

    def fwd(wi, bi, wh, bhn, x, h0):
        hs, saved = forward(wi, bi, wh, bhn, x, h0)
        return hs, (wi, wh, x, saved)

    def bwd(res, ghs):
        wi, wh, x, (hprev, r, z, n, hn) = res
        k = hprev.shape[-1]

        def step(gh, t):
            g = gh + t[0]
            hp, rt, zt, nt, hnt = t[1:]
            dan = g * (1.0 - zt) * (1.0 - nt * nt)
            dar = dan * hnt * rt * (1.0 - rt)
            daz = g * (hp - nt) * zt * (1.0 - zt)
            dhh = jnp.concatenate([dar, daz, dan * rt], -1)
            return g * zt + dhh @ wh.T, (jnp.concatenate([dar, daz, dan], -1), dhh)
        gh0, (dxi, dhh) = jax.lax.scan(step, jnp.zeros_like(ghs[0]), (ghs, hprev, r, z, n, hn),
                                       reverse=True)
        dwi = x.reshape(-1, x.shape[-1]).T @ dxi.reshape(-1, 3 * k)
        dwh = hprev.reshape(-1, k).T @ dhh.reshape(-1, 3 * k)
        return dwi, dxi.sum((0, 1)), dwh, dhh[..., 2 * k:].sum((0, 1)), dxi @ wi.T, gh0
    gru.defvjp(fwd, bwd)

    def apply(p, x, h0):                    # flax GRUCell parameters, x [B, T, C] -> last state
        cat = lambda names, part: jnp.concatenate([p[n][part] for n in names], -1)
        hs = gru(cat(("ir", "iz", "in"), "kernel"), cat(("ir", "iz", "in"), "bias"),
                 cat(("hr", "hz", "hn"), "kernel"), p["hn"]["bias"], jnp.swapaxes(x, 0, 1), h0)
        return hs[-1]
    return apply


def _hoisted_gru(p, x, h0):
    """Flax's GRU equations with the input projections of all steps computed before the scan."""
    import jax
    import jax.numpy as jnp
    xs = tuple(jnp.swapaxes(x @ p[g]["kernel"] + p[g]["bias"], 0, 1) for g in ("ir", "iz", "in"))

    def step(h, t):
        r = jax.nn.sigmoid(t[0] + h @ p["hr"]["kernel"])
        z = jax.nn.sigmoid(t[1] + h @ p["hz"]["kernel"])
        n = jnp.tanh(t[2] + r * (h @ p["hn"]["kernel"] + p["hn"]["bias"]))
        return (1.0 - z) * n + z * h, None
    return jax.lax.scan(step, h0, xs)[0]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", required=True)
    args = ap.parse_args(argv)
    import flax.linen as nn
    import jax
    import jax.numpy as jnp
    import numpy as np

    from dpiu_jax import configs, model
    from bench import machine_info, median_ms
    from dpiu_jax.nn import Discriminator
    from dpiu_jax.nn.layers import gru_constant_input
    from dpiu_jax.train.stages import masked_mean

    cfg = configs.load("sdd")
    mods = model.modules(cfg)
    params = model.init_params(jax.random.key(0), cfg)
    gp, dp = params["gen"], params["disc"]
    ks = jax.random.split(jax.random.key(1), 8)
    b, t_obs, t_pred = 256, cfg.data.t_obs, cfg.data.t_pred
    f_past = jax.random.normal(ks[0], (b, 2 * cfg.model.feat_dim))
    goal, z = jax.random.normal(ks[1], (b, 2)), jax.random.normal(ks[2], (b, cfg.model.noise_dim))
    past, fut = jax.random.normal(ks[3], (b, t_obs, 2)), jax.random.normal(ks[4], (b, t_pred, 2))
    mask = jnp.ones(b)
    out = {"batch": b, "jax": jax.__version__}

    # ---- the cGAN step's pieces
    fake = lambda g: mods.gen.apply(g, f_past, goal, z)

    def gen_vjp(g):
        y, vjp = jax.vjp(fake, g)
        return vjp(y)

    def d_grad(d, y):
        def loss(d):
            lg = mods.disc.apply(d, past, jnp.stack([fut, y]),
                                 method=Discriminator.score_continuations)
            return masked_mean(jax.nn.softplus(-lg[0]) + jax.nn.softplus(lg[1]), mask)
        return jax.grad(loss)(d)

    def g_adv_grad(d, y):
        return jax.grad(lambda y: masked_mean(jax.nn.softplus(
            -model.discriminate({"disc": d}, past, y, cfg)), mask))(y)
    y = jax.jit(fake)(gp)
    out["gan_step_ms"] = {"generator_forward": median_ms(jax.jit(fake), gp),
                          "generator_forward_backward": median_ms(jax.jit(gen_vjp), gp),
                          "discriminator_loss_and_gradient": median_ms(jax.jit(d_grad), dp, y),
                          "adversarial_gradient_through_discriminator": median_ms(jax.jit(g_adv_grad), dp, y)}
    print(out["gan_step_ms"], flush=True)

    # ---- the generator's GRU: broadcast inputs through nn.RNN (before) vs gru_constant_input
    w = mods.gen.apply(gp, method=lambda m: m.gru.weights())             # layers.GRUWeights
    cell = {k: {"kernel": a.w} | ({} if a.b is None else {"bias": a.b})   # as flax's GRUCell
            for k, a in zip(("ir", "iz", "in", "hr", "hz", "hn"), w)}
    hid = w.hr.w.shape[0]
    rnn = nn.RNN(nn.GRUCell(hid))
    gen = {}
    for name, rows, grad in (("train_256_forward_backward", b, True),
                             ("inference_512x20_forward", 512 * 20, False)):
        x = jax.random.normal(ks[5], (rows, w.ir.w.shape[0]))
        h0 = jnp.tanh(jax.random.normal(ks[6], (rows, hid)))
        old = lambda c, x, h0: rnn.apply({"params": {"cell": c}},
                                         jnp.broadcast_to(x[:, None], (rows, t_pred - 1, x.shape[-1])),
                                         initial_carry=h0)
        new = lambda c, x, h0: gru_constant_input(type(w)(*(type(w.ir)(c[k]["kernel"], c[k].get("bias"))
                                                            for k in ("ir", "iz", "in", "hr", "hz", "hn"))),
                                                  x, h0, t_pred - 1)
        same = bool((jax.jit(old)(cell, x, h0) == jax.jit(new)(cell, x, h0)).all())
        if grad:
            old_f = jax.jit(jax.grad(lambda c, x, h0: (old(c, x, h0) ** 2).sum(), argnums=(0, 1, 2)))
            new_f = jax.jit(jax.grad(lambda c, x, h0: (new(c, x, h0) ** 2).sum(), argnums=(0, 1, 2)))
        else:
            old_f, new_f = jax.jit(old), jax.jit(new)
        gen[name] = {"nn_rnn_broadcast": median_ms(old_f, cell, x, h0),
                     "gru_constant_input": median_ms(new_f, cell, x, h0), "same_floats": same}
    out["generator_ms"] = gen
    print(gen, flush=True)

    # ---- one GRU, forward + backward, in other formulations
    custom = _custom_vjp_gru()
    variants = {}
    for name, (rows, steps, c, h) in {"node_encoder_2304x8_16to32": (9 * b, 8, 16, 32),
                                      "disc_continuation_512x12_32to64": (2 * b, t_pred, 32, 64),
                                      "disc_sequence_256x20_32to64": (b, t_obs + t_pred, 32, 64)}.items():
        x = jax.random.normal(ks[5], (rows, steps, c))
        h0 = 0.3 * jax.random.normal(ks[6], (rows, h))
        p0 = nn.RNN(nn.GRUCell(h)).init(ks[7], x)["params"]["cell"]
        row = {}

        def flax_rnn(cell_mod, unroll=1):
            r = nn.RNN(cell_mod, return_carry=True, unroll=unroll)
            return lambda p, x, h0: r.apply({"params": {"cell": p}}, x, initial_carry=h0)[0]
        forms = {"flax_scan": flax_rnn(nn.GRUCell(h)),
                 "flax_unroll_2": flax_rnn(nn.GRUCell(h), 2),
                 "flax_unroll_all": flax_rnn(nn.GRUCell(h), steps),
                 "flax_remat_nothing_saved": flax_rnn(nn.remat(
                     nn.GRUCell, policy=jax.checkpoint_policies.nothing_saveable)(h)),
                 "input_projections_hoisted": _hoisted_gru,
                 "hand_written_backward": custom}
        for form, f in forms.items():
            g = jax.jit(jax.grad(lambda p, x, h0, f=f: (f(p, x, h0) ** 2).sum(), argnums=(0, 1)))
            row[form] = median_ms(g, p0, x, h0)
        variants[name] = row
        print(name, {k: round(v, 1) for k, v in row.items()}, flush=True)
    out["gru_variants_ms"] = variants

    bw = {}
    for mb in (1, 16, 128):
        a = np.ones(mb * 2 ** 18, np.float32)
        c = np.empty_like(a)
        t0 = time.perf_counter()
        for _ in range(20):
            np.copyto(c, a)
        bw[f"{mb}_mb"] = 2 * a.nbytes * 20 / (time.perf_counter() - t0) / 1e9
    out["copy_bandwidth_gb_s"] = bw
    print(bw)
    out["machine"] = machine_info()
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
