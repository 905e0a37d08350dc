"""One pure, jittable step function per training stage (method-notes §3).

Stages: "ae" (intention autoencoders of all scales, eq. 7-8), "bank" (memory banks, eq. 9;
no gradient steps), "addr_warm" / "addr" (the addresser: identity warm-up, then the distance
pseudo-label, eq. 10), "gan" (the cGAN with separate generator / discriminator states,
eq. 22-26).
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
import optax
from flax.training import train_state

from dpiu_jax import memory, metrics, model
from dpiu_jax.batch import Batch
from dpiu_jax.config import Config
from dpiu_jax.nn import Addresser, IntentionNet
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
def _candidates(ae_params, banks, inputs, cfg):
    feats = model.encode({"ae": ae_params}, inputs, cfg)
    out = []
    for r, (q, bank) in enumerate(zip(feats, banks)):
        _, cand = memory.retrieve(q, bank.keys, bank.valid, cfg.intent.prefilter[r])
        out.append((jax.lax.stop_gradient(q), cand))
    return out


def addr_loss(addr_params, ae_params, banks, inputs, fut, mask, cfg: Config, warm: bool):
    """Warm-up: W_q, W_m ≈ identity. Fine-tune: (cos - label)^2 on candidates whose stored
    destination lies within `addr_label_thresh` of the GT, label = 1 - d / thresh (§3.1)."""
    mods = model.modules(cfg)
    thr = cfg.train.addr_label_thresh
    total = 0.0
    for r, (q, cand) in enumerate(_candidates(ae_params, banks, inputs, cfg)):
        bank, a, p = banks[r], mods.addr[r], addr_params[r]
        if warm:
            eq = ((a.apply(p, q, method=Addresser.embed_query) - q) ** 2).mean(-1)
            em = ((a.apply(p, bank.keys, method=Addresser.embed_memory) - bank.keys) ** 2).mean(-1)
            em = (em * bank.valid).sum() / jnp.maximum(bank.valid.sum(), 1)
            total = total + masked_mean(eq, mask) + em
        else:
            s = model.address(a, p, q, bank.keys, cand)                     # [B, P]
            d = jnp.linalg.norm(bank.dests[cand] - fut[:, None, -1], axis=-1)
            label = jnp.maximum(0.0, (thr - d) / thr)
            m = (d <= thr) & (cand >= 0) & bank.valid[cand] & mask[:, None]
            total = total + jnp.sum(m * (s - label) ** 2) / jnp.maximum(m.sum(), 1.0)
    return total


def addr_step(state, ae_params, banks, batch: Batch, key, cfg: Config, warm: bool):
    inputs, fut, _ = prepare(batch, cfg, key)
    loss, g = jax.value_and_grad(addr_loss)(state.params, ae_params, banks, inputs, fut,
                                            jnp.asarray(batch.mask), cfg, warm)
    return state.apply_gradients(grads=g), loss


def intention_eval(params, banks, batch: Batch, key, cfg: Config, k: int):
    """Per-row min-over-K endpoint error of the K intentions, world units: [B]."""
    inputs, fut, frame = prepare(batch, cfg, None)
    ints, _ = model.intention_points(params, banks, batch, key, cfg, k)
    err = jnp.linalg.norm(ints - fut[:, None, -1], axis=-1).min(-1)
    return err * frame.scale


# ----------------------------------------------------------------------------- stage 4: gan
def gan_step(g_state, d_state, ae_params, batch: Batch, key, cfg: Config):
    """One discriminator and one generator update, each with its own optax state (eq. 25-26).
    The generator is conditioned on the GT endpoint plus N(0, dest_noise^2) noise."""
    k_aug, k_noise, k_z = jax.random.split(key, 3)
    inputs, fut, _ = prepare(batch, cfg, k_aug)
    mask = jnp.asarray(batch.mask)
    f_past = jax.lax.stop_gradient(model.encode({"ae": ae_params}, inputs, cfg)[0])
    goal = fut[:, -1] + cfg.train.dest_noise * jax.random.normal(k_noise, fut[:, -1].shape)
    z = jax.random.normal(k_z, (fut.shape[0], cfg.model.noise_dim))
    mods = model.modules(cfg)

    def fake(gp):
        return mods.gen.apply(gp, f_past, goal, z)                          # [B, T, 2]

    def d_loss(dp):
        params = {"disc": dp}
        real = model.discriminate(params, inputs.past, fut, cfg)
        fk = model.discriminate(params, inputs.past, jax.lax.stop_gradient(fake(g_state.params)), cfg)
        return masked_mean(jax.nn.softplus(-real) + jax.nn.softplus(fk), mask)

    dl, dg = jax.value_and_grad(d_loss)(d_state.params)
    d_state = d_state.apply_gradients(grads=dg)

    def g_loss(gp):
        y = fake(gp)
        traj = 0.5 * ((y - fut) ** 2).sum(-1).mean(-1)                     # eq. 26
        adv = jax.nn.softplus(-model.discriminate({"disc": d_state.params}, inputs.past, y, cfg))
        return masked_mean(traj + cfg.train.adv_weight * adv, mask), masked_mean(traj, mask)

    (gl, tl), gg = jax.value_and_grad(g_loss, has_aux=True)(g_state.params)
    g_state = g_state.apply_gradients(grads=gg)
    return g_state, d_state, {"g_loss": gl, "d_loss": dl, "traj_loss": tl}


def predict_eval(params, banks, batch: Batch, key, cfg: Config, k: int):
    """Full pipeline on a batch: (minADE [B], minFDE [B], ADE_at_minFDE [B]) in world units."""
    pred = model.predict(params, banks, batch, key, cfg, k)
    gt = jnp.asarray(batch.fut)
    return (metrics.min_ade(pred.traj, gt), metrics.min_fde(pred.traj, gt),
            metrics.ade_at_min_fde(pred.traj, gt))


__all__ = ["STAGES", "make_state", "ae_step", "ae_eval", "bank_features", "addr_step",
           "intention_eval", "gan_step", "predict_eval"]
