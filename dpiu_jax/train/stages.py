"""One pure, jittable step function per training stage (method-notes §3).

Stages: "ae" (intention autoencoders of all scales, eq. 7-8), "bank" (memory banks, eq. 9;
no gradient steps), "addr_warm" / "addr" (the addresser: identity warm-up, then the distance
pseudo-label, eq. 10), "gan" (the cGAN with separate generator / discriminator states,
eq. 22-26).
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import optax
from flax.training import train_state

from dpiu_jax import memory, metrics, model
from dpiu_jax.batch import Batch
from dpiu_jax.config import Config
from dpiu_jax.nn import Addresser, Discriminator, IntentionNet
from dpiu_jax.transforms import Inputs, future_to_frame, normalize, random_rotate

STAGES = ("ae", "bank", "addr_warm", "addr", "gan")


def make_state(params, lr: float, clip: float, decay_steps: int = 0) -> train_state.TrainState:
    """Adam with global-norm clipping; with ``decay_steps > 0`` the learning rate follows a
    cosine decay from `lr` to lr / 20 over that many steps (then stays there)."""
    if decay_steps > 0:
        lr = optax.cosine_decay_schedule(lr, decay_steps, alpha=0.05)
    tx = optax.chain(optax.clip_by_global_norm(clip), optax.adam(lr))
    return train_state.TrainState.create(apply_fn=None, params=params, tx=tx)


def masked_mean(x: jax.Array, mask: jax.Array) -> jax.Array:
    """Mean of per-row values x [B] over mask [B]."""
    m = mask.astype(x.dtype)
    return (x * m).sum() / jnp.maximum(m.sum(), 1.0)


def prepare(batch: Batch, cfg: Config, key: jax.Array | None):
    """Augment (training only), normalise; returns (inputs, future in the model frame, frame)."""
    if key is not None and cfg.data.augment_rotate:
        batch = random_rotate(batch, key)
    inputs, frame = normalize(batch, cfg.data)
    return inputs, future_to_frame(jnp.asarray(batch.fut), frame), frame


# ----------------------------------------------------------------------------- stage 1: ae
def ae_loss(ae_params, inputs: Inputs, fut, mask, cfg: Config):
    """Sum over scales of MSE(destination) + MSE(past reconstruction) (eq. 8 + MemoNet)."""
    total = 0.0
    for net, p in zip(model.modules(cfg).ae, ae_params):
        si = model.scale_inputs(inputs, net.window)
        dest, recon, _, _ = net.apply(p, si.past, si.nbr, si.nbr_mask, fut[:, -2:])
        per = ((dest - fut[:, -1]) ** 2).mean(-1) + ((recon - si.past) ** 2).mean((-1, -2))
        total = total + masked_mean(per, mask)
    return total


def ae_step(state, batch: Batch, key, cfg: Config):
    inputs, fut, _ = prepare(batch, cfg, key)
    loss, g = jax.value_and_grad(ae_loss)(state.params, inputs, fut, jnp.asarray(batch.mask), cfg)
    return state.apply_gradients(grads=g), loss


def ae_eval(ae_params, batch: Batch, cfg: Config):
    """Per-row endpoint error of the full-scale autoencoder in world units: [B]."""
    inputs, fut, frame = prepare(batch, cfg, None)
    net = model.modules(cfg).ae[0]
    si = model.scale_inputs(inputs, net.window)
    dest, _, _, _ = net.apply(ae_params[0], si.past, si.nbr, si.nbr_mask, fut[:, -2:])
    err = jnp.linalg.norm(dest - fut[:, -1], axis=-1)
    return err * frame.scale


# --------------------------------------------------------------------------- stage 2: bank
def bank_features(ae_params, batch: Batch, cfg: Config):
    """Per scale (key [B, 2F], value [B, F], start [B, 2], dest [B, 2]) for bank building."""
    inputs, fut, _ = prepare(batch, cfg, None)
    out = []
    for net, p in zip(model.modules(cfg).ae, ae_params):
        si = model.scale_inputs(inputs, net.window)
        key = net.apply(p, *si, method=IntentionNet.encode)
        value = net.apply(p, fut[:, -2:], method=IntentionNet.encode_future)
        out.append((key, value, si.past[:, 0], fut[:, -1]))
    return tuple(out)


# ----------------------------------------------------------------------- stage 3: addresser
class Frozen(NamedTuple):
    """What the frozen autoencoders give a batch in the later stages: per scale the query
    f_past^r [B, 2F] and its `intent.prefilter[r]` retrieved bank rows [B, P_r] (eq. 2-6, 9).

    The encoders stop training after stage 1 and, without random rotation, a sample's
    query and candidates are the same at every later step, so the trainer computes them once
    for the whole training split (`frozen_features`) and gathers rows per batch instead of
    re-encoding and re-retrieving at every step. `per_row`: `parallel.data_parallel` splits
    it over devices like a `Batch`."""
    query: tuple
    cand: tuple
    per_row = True


def _frozen(ae_params, banks, inputs: Inputs, cfg: Config) -> Frozen:
    feats = model.encode({"ae": ae_params}, inputs, cfg)
    cand = tuple(memory.retrieve(q, bank.keys, bank.valid, cfg.intent.prefilter[r])[1]
                 for r, (q, bank) in enumerate(zip(feats, banks)))
    return Frozen(feats, cand)


def frozen_features(ae_params, banks, batch: Batch, cfg: Config) -> Frozen:
    """`Frozen` of a batch (no augmentation): queries and retrieved candidates per scale."""
    return _frozen(ae_params, banks, prepare(batch, cfg, None)[0], cfg)


def addr_loss(addr_params, banks, frozen: Frozen, fut, mask, cfg: Config, warm: bool):
    """Warm-up: W_q, W_m ≈ identity. Fine-tune: (cos - label)^2 on candidates whose stored
    destination lies within `addr_label_thresh` of the GT, label = 1 - d / thresh (§3.1)."""
    mods = model.modules(cfg)
    thr = cfg.train.addr_label_thresh
    total = 0.0
    for r, (q, cand) in enumerate(zip(frozen.query, frozen.cand)):
        bank, a, p = banks[r], mods.addr[r], addr_params[r]
        q = jax.lax.stop_gradient(q)
        if warm:
            eq = ((a.apply(p, q, method=Addresser.embed_query) - q) ** 2).mean(-1)
            em = ((a.apply(p, bank.keys, method=Addresser.embed_memory) - bank.keys) ** 2).mean(-1)
            em = (em * bank.valid).sum() / jnp.maximum(bank.valid.sum(), 1)
            total = total + masked_mean(eq, mask) + em
        else:
            s = model.address(a, p, q, bank.keys, cand, contract=True)      # [B, P]
            d = jnp.linalg.norm(bank.dests[cand] - fut[:, None, -1], axis=-1)
            label = jnp.maximum(0.0, (thr - d) / thr)
            m = (d <= thr) & (cand >= 0) & bank.valid[cand] & mask[:, None]
            total = total + jnp.sum(m * (s - label) ** 2) / jnp.maximum(m.sum(), 1.0)
    return total


def addr_step(state, ae_params, banks, batch: Batch, key, frozen: Frozen | None = None, *,
              cfg: Config, warm: bool):
    """One addresser update. `frozen`: the batch's precomputed `Frozen` (else computed here,
    from the augmented batch)."""
    inputs, fut, _ = prepare(batch, cfg, key)
    if frozen is None:
        frozen = _frozen(ae_params, banks, inputs, cfg)
    loss, g = jax.value_and_grad(addr_loss)(state.params, banks, frozen, fut,
                                            jnp.asarray(batch.mask), cfg, warm)
    return state.apply_gradients(grads=g), loss


def intention_eval(params, banks, batch: Batch, key, cfg: Config, k: int):
    """Per-row min-over-K endpoint error of the K intentions, world units: [B]."""
    inputs, fut, frame = prepare(batch, cfg, None)
    ints, _ = model.intention_points(params, banks, batch, key, cfg, k)
    err = jnp.linalg.norm(ints - fut[:, None, -1], axis=-1).min(-1)
    return err * frame.scale


# ----------------------------------------------------------------------------- stage 4: gan
def gan_step(g_state, d_state, ae_params, batch: Batch, key, frozen: Frozen | None = None, *,
             cfg: Config):
    """One discriminator and one generator update, each with its own optax state (eq. 25-26).
    The generator is conditioned on the GT endpoint plus N(0, dest_noise^2) noise.
    `frozen`: the batch's precomputed `Frozen` (only `query[0]`, f_past of the full scale
    [B, 2F], is read), else f_past is encoded here from the augmented batch."""
    k_aug, k_noise, k_z = jax.random.split(key, 3)
    inputs, fut, _ = prepare(batch, cfg, k_aug)
    mask = jnp.asarray(batch.mask)
    f_past = (model.encode({"ae": ae_params}, inputs, cfg)[0] if frozen is None
              else frozen.query[0])
    f_past = jax.lax.stop_gradient(f_past)
    goal = fut[:, -1] + cfg.train.dest_noise * jax.random.normal(k_noise, fut[:, -1].shape)
    z = jax.random.normal(k_z, (fut.shape[0], cfg.model.noise_dim))
    mods = model.modules(cfg)

    def fake(gp):
        return mods.gen.apply(gp, f_past, goal, z)                          # [B, T, 2]

    # The generator runs forward once: its output serves the discriminator update and, with
    # the saved vjp, the generator's own gradient (the same values as a second forward).
    y, g_vjp = jax.vjp(fake, g_state.params)

    def d_loss(dp):                                  # real and fake rows share the past's pass
        logits = mods.disc.apply(dp, inputs.past, jnp.stack([fut, jax.lax.stop_gradient(y)]),
                                 method=Discriminator.score_continuations)
        return masked_mean(jax.nn.softplus(-logits[0]) + jax.nn.softplus(logits[1]), mask)

    dl, dg = jax.value_and_grad(d_loss)(d_state.params)
    d_state = d_state.apply_gradients(grads=dg)

    def g_loss(y):
        traj = 0.5 * ((y - fut) ** 2).sum(-1).mean(-1)                     # eq. 26
        adv = jax.nn.softplus(-model.discriminate({"disc": d_state.params}, inputs.past, y, cfg))
        return masked_mean(traj + cfg.train.adv_weight * adv, mask), masked_mean(traj, mask)

    (gl, tl), gy = jax.value_and_grad(g_loss, has_aux=True)(y)
    (gg,) = g_vjp(gy)
    g_state = g_state.apply_gradients(grads=gg)
    return g_state, d_state, {"g_loss": gl, "d_loss": dl, "traj_loss": tl}


def predict_eval(params, banks, batch: Batch, key, cfg: Config, k: int):
    """Full pipeline on a batch: (minADE [B], minFDE [B], ADE_at_minFDE [B]) in world units."""
    pred = model.predict(params, banks, batch, key, cfg, k)
    gt = jnp.asarray(batch.fut)
    return (metrics.min_ade(pred.traj, gt), metrics.min_fde(pred.traj, gt),
            metrics.ade_at_min_fde(pred.traj, gt))


__all__ = ["STAGES", "Frozen", "make_state", "ae_step", "ae_eval", "bank_features",
           "frozen_features", "addr_step",
           "intention_eval", "gan_step", "predict_eval"]
