"""One pure, jittable step function per training stage (method-notes §3).

Stages: "ae" (intention autoencoders of all scales, eq. 7-8), "bank" (memory banks, eq. 9;
no gradient steps), "addr_warm" / "addr" (the addresser: identity warm-up, then the distance
pseudo-label, eq. 10), "gan" (the cGAN with separate generator / discriminator states,
eq. 22-26), "chain" (the addresser trained through the intent chain, eq. 10-16: the
likelihood of the true endpoint under the inclination-weighted coarse intentions, the
soft-argmax intention and the best of the K_e intentions, on leave-one-out retrievals),
"joint" (Section IV-B's fine-tuning of all modules together at a small learning rate: the
autoencoders, addressers and generator on L_int + the chain loss + L_traj / L_adv, the
discriminator on its own state).
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import optax
from flax.training import train_state

from dpiu_jax import kmeans, memory, metrics, model
from dpiu_jax.kde import masked_softmax
from dpiu_jax.batch import Batch
from dpiu_jax.config import Config
from dpiu_jax.nn import Addresser, Discriminator, IntentionNet
from dpiu_jax.transforms import Inputs, future_to_frame, normalize

STAGES = ("ae", "bank", "addr_warm", "addr", "gan", "chain", "joint")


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


def prepare(batch: Batch, cfg: Config):
    """Normalise; returns (inputs, future in the model frame, frame)."""
    inputs, frame = normalize(batch, cfg.data)
    return inputs, future_to_frame(jnp.asarray(batch.fut), frame), frame


# ----------------------------------------------------------------------------- stage 1: ae
def ae_loss(ae_params, inputs: Inputs, fut, mask, cfg: Config):
    """Sum over scales of MSE(destination) + MSE(past reconstruction) (eq. 8 + MemoNet)."""
    return _ae_terms(ae_params, inputs, fut, mask, cfg)[0]


def _ae_terms(ae_params, inputs: Inputs, fut, mask, cfg: Config):
    """`ae_loss` and, from the same pass, the queries f_past^r of every scale (tuple of
    [B, 2F], what `model.encode` gives)."""
    total, feats = 0.0, []
    for net, p in zip(model.modules(cfg).ae, ae_params):
        si = model.scale_inputs(inputs, net.window)
        dest, recon, key, _ = net.apply(p, si.past, si.nbr, si.nbr_mask, fut[:, -2:])
        per = ((dest - fut[:, -1]) ** 2).mean(-1) + ((recon - si.past) ** 2).mean((-1, -2))
        total = total + masked_mean(per, mask)
        feats.append(key)
    return total, tuple(feats)


def ae_step(state, batch: Batch, key, cfg: Config):
    """One autoencoder update. `key` is not drawn from (no stage-1 step is random); every
    training step takes one."""
    inputs, fut, _ = prepare(batch, cfg)
    loss, g = jax.value_and_grad(ae_loss)(state.params, inputs, fut, jnp.asarray(batch.mask), cfg)
    return state.apply_gradients(grads=g), loss


def ae_eval(ae_params, batch: Batch, cfg: Config):
    """Per-row endpoint error of the full-scale autoencoder in world units: [B]."""
    inputs, fut, frame = prepare(batch, cfg)
    net = model.modules(cfg).ae[0]
    si = model.scale_inputs(inputs, net.window)
    dest, _, _, _ = net.apply(ae_params[0], si.past, si.nbr, si.nbr_mask, fut[:, -2:])
    err = jnp.linalg.norm(dest - fut[:, -1], axis=-1)
    return err * frame.scale


# --------------------------------------------------------------------------- stage 2: bank
def bank_features(ae_params, batch: Batch, cfg: Config):
    """Per scale (key [B, 2F], value [B, F], start [B, 2], dest [B, 2]) for bank building."""
    inputs, fut, _ = prepare(batch, cfg)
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

    The encoders stop training after stage 1 and no batch is randomly transformed, so a
    sample's query and candidates are the same at every later step: the trainer computes them
    once for the whole training split (`frozen_features`) and gathers rows per batch instead
    of re-encoding and re-retrieving at every step. `per_row`: `parallel.data_parallel` splits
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
    return _frozen(ae_params, banks, prepare(batch, cfg)[0], cfg)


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
            em = a.apply(p, bank.keys, bank.values, method=Addresser.embed_memory)
            em = ((em - bank.keys) ** 2).mean(-1)
            em = (em * bank.valid).sum() / jnp.maximum(bank.valid.sum(), 1)
            total = total + masked_mean(eq, mask) + em
        else:
            s = model.address(a, p, q, bank, cand, contract=True, attend=False)  # [B, P]
            d = jnp.linalg.norm(bank.dests[cand] - fut[:, None, -1], axis=-1)
            label = jnp.maximum(0.0, (thr - d) / thr)
            m = (d <= thr) & (cand >= 0) & bank.valid[cand] & mask[:, None]
            total = total + jnp.sum(m * (s - label) ** 2) / jnp.maximum(m.sum(), 1.0)
    return total


def addr_step(state, ae_params, banks, batch: Batch, key, frozen: Frozen | None = None, *,
              cfg: Config, warm: bool):
    """One addresser update. `frozen`: the batch's precomputed `Frozen` (else computed here).
    `key` is not drawn from, as in `ae_step`."""
    inputs, fut, _ = prepare(batch, cfg)
    if frozen is None:
        frozen = _frozen(ae_params, banks, inputs, cfg)
    loss, g = jax.value_and_grad(addr_loss)(state.params, banks, frozen, fut,
                                            jnp.asarray(batch.mask), cfg, warm)
    return state.apply_gradients(grads=g), loss


def intention_eval(params, banks, batch: Batch, key, cfg: Config, k: int):
    """Per-row min-over-K endpoint error of the K intentions, world units: [B]."""
    inputs, fut, frame = prepare(batch, cfg)
    ints, _ = model.intention_points(params, banks, batch, key, cfg, k)
    err = jnp.linalg.norm(ints - fut[:, None, -1], axis=-1).min(-1)
    return err * frame.scale


# ---------------------------------------------------------------- stage 5: the intent chain
class ChainData(NamedTuple):
    """What the chain stage needs of a training sample, per scale: the query f_past^r [B, 2F],
    its `intent.prefilter[r]` raw-cosine candidates [B, P_r] retrieved *leave-one-out* (no
    bank item cut from the sample's own track, `memory.retrieve(groups=...)`), and the coarse
    intentions the frozen decoder makes of them (eq. 11) [B, P_r, 2], normalised frame.
    Computed once for the training split (`chain_features`), gathered per batch."""
    query: tuple
    cand: tuple
    points: tuple
    per_row = True


def _chain_data(ae_params, banks, bank_groups, inputs: Inputs, feats, groups,
                cfg: Config) -> ChainData:
    """`ChainData` of normalised inputs and their queries `feats` (per scale [B, 2F]),
    differentiable in `ae_params` through the queries and the decoded intentions (the
    retrieval itself picks indices and passes no gradient)."""
    cand, points = [], []
    for r, (net, p, q, bank) in enumerate(zip(model.modules(cfg).ae, ae_params, feats, banks)):
        _, c = memory.retrieve(jax.lax.stop_gradient(q), bank.keys, bank.valid,
                               cfg.intent.prefilter[r], groups=(groups, bank_groups[r]))
        past = model.scale_inputs(inputs, net.window).past
        points.append(net.apply(p, q, bank.values, c, past, method=IntentionNet.decode_dest))
        cand.append(c)
    return ChainData(tuple(feats), tuple(cand), tuple(points))


def chain_features(ae_params, banks, bank_groups, batch: Batch, groups, cfg: Config) -> ChainData:
    """`ChainData` of a batch; bank_groups: per scale [M] int (the track of every bank row),
    groups: [B] int (the batch rows' tracks)."""
    inputs = prepare(batch, cfg)[0]
    feats = model.encode({"ae": ae_params}, inputs, cfg)
    return _chain_data(ae_params, banks, bank_groups, inputs, feats, groups, cfg)


def chain_nearest(data: ChainData, batch: Batch, cfg: Config) -> jax.Array:
    """The oracle of a batch's `ChainData`: the truth's distance to its nearest candidate of
    the used scales [B], in data units (the model frame's distances x its scale)."""
    n_scales = len(data.cand) if cfg.intent.use_multiscale else 1
    points = jnp.concatenate(data.points[:n_scales], 1)
    valid = jnp.concatenate(data.cand[:n_scales], 1) >= 0
    _, fut, frame = prepare(batch, cfg)
    return metrics.nearest_candidate(points, valid, fut[:, -1]) * frame.scale


def chain_logits(addr_params, banks, data: ChainData, cfg: Config):
    """The inclination's logits over every candidate of the used scales, concatenated, as eq.
    12-13 form them at inference (the addresser's scores plus its candidate head's, x omega^r
    / temperature), and the same without the candidate head: what ranks the candidates before
    they are decoded (`model.coarse_intentions` decodes only the top of that ranking).
    -> logits [B, N] (-inf for a missing candidate), points [B, N, 2], pre-decode logits [B, N]."""
    mods, ic = model.modules(cfg), cfg.intent
    n_scales = len(banks) if ic.use_multiscale else 1
    logits, points, pre = [], [], []
    for r in range(n_scales):
        bank, c = banks[r], data.cand[r]
        q = data.query[r]
        s = model.address(mods.addr[r], addr_params[r], q, bank, c, contract=True)   # [B, P]
        s0 = s
        if cfg.model.candidate_hidden:
            s = s + mods.addr[r].apply(addr_params[r], q, data.points[r],
                                       method=Addresser.candidate_score)
        ok = (c >= 0) & bank.valid[jnp.maximum(c, 0)]
        logits.append(jnp.where(ok, s * ic.omega[r] / ic.temperature, -jnp.inf))
        pre.append(jnp.where(ok, s0 * ic.omega[r] / ic.temperature, -jnp.inf))
        points.append(data.points[r])
    return jnp.concatenate(logits, 1), jnp.concatenate(points, 1), jnp.concatenate(pre, 1)


def rank_terms(logits, pre, points, truth, cfg: Config):
    """The two per-agent terms that train eq. 10's ranking before decoding (inference decodes
    only the items it ranks highest), both listwise over every candidate:

    - rank: -log sum_i q_i N(truth; y_i, h^2 I), q = softmax(pre-decode logits): the endpoint
      likelihood of the chain's `nll` under the ranking alone, so the items whose decoded
      intentions lie near the truth rise to the top.
    - distill: KL(p || q), p = softmax(logits) with the candidate head (held fixed): the
      candidate head's judgement of the decoded items, moved before decoding.

    logits, pre [B, N] (-inf = missing), points [B, N, 2], truth [B, 2] -> two [B]."""
    h = float(cfg.intent.kde_bandwidth)
    valid = jnp.isfinite(pre)
    q = masked_softmax(jnp.where(valid, pre, 0.0), valid)
    rank = metrics.endpoint_nll(points, q, truth, h)
    p = jax.lax.stop_gradient(masked_softmax(jnp.where(valid, logits, 0.0), valid))
    log_q = jax.nn.log_softmax(jnp.where(valid, pre, -1e30), axis=-1)
    log_p = jnp.log(jnp.where(p > 0, p, 1.0))
    distill = jnp.sum(jnp.where(p > 0, p * (log_p - log_q), 0.0), -1)
    return rank, distill


def chain_terms(logits, points, truth, key, cfg: Config, best_of_k: bool = True,
                cover: bool = True):
    """The four per-agent terms of the chain loss (all differentiable in the logits):

    - nll: -log sum_i p_i N(truth; y_i, h^2 I), p = softmax(logits) (eq. 13), h =
      `intent.kde_bandwidth` (`metrics.endpoint_nll`): the calibration of the inclination.
    - int: |y_max - truth| / h, y_max = sum_i p_i y_i, the soft-argmax intention (eq. 14).
    - best: min over the K_e intentions (y_max and the centres of the p-weighted k-means of
      eq. 15-16, fixed Lloyd iterations from a k-means++ start) of |y_k - truth| / h: the
      best-of-K distance that minFDE_K measures (0 unless `best_of_k`).
    - cover: the expected distance of the nearest of K_e candidates drawn from p to the
      truth, / h (`metrics.expected_min_distance`): a best-of-K target that, unlike `best`,
      needs no clustering and pays for weight piled where the truth is not (0 unless
      `cover`).

    logits [B, N] (-inf = missing), points [B, N, 2], truth [B, 2] -> four [B]."""
    h = float(cfg.intent.kde_bandwidth)
    valid = jnp.isfinite(logits)
    p = masked_softmax(jnp.where(valid, logits, 0.0), valid)
    nll = metrics.endpoint_nll(points, p, truth, h)
    y_max = jnp.einsum("bn,bnd->bd", p, points)
    l_int = jnp.linalg.norm(y_max - truth, axis=-1) / h
    k_e, iters = cfg.intent.num_intentions, cfg.intent.kmeans_iters
    l_cover = (metrics.expected_min_distance(points, p, truth, k_e) / h if cover
               else jnp.zeros_like(nll))
    if not best_of_k:
        return nll, l_int, jnp.zeros_like(nll), l_cover
    keys = jax.random.split(key, logits.shape[0])
    centers = jax.vmap(lambda y, w, k: kmeans.kmeans(y, w, k, k_e - 1, iters)[0])(points, p, keys)
    ints = jnp.concatenate([y_max[:, None], centers], 1)                       # [B, K_e, 2]
    d = jnp.sqrt(jnp.sum((ints - truth[:, None]) ** 2, -1) + 1e-12)
    return nll, l_int, jnp.min(d, -1) / h, l_cover


def joint_chain_weights(cfg: Config) -> tuple[float, ...]:
    """The chain terms' weights inside the joint loss: the last chain run's (`ChainRun.weights`),
    or the likelihood alone when the recipe has no chain run."""
    return tuple(cfg.train.chain[-1].weights) if cfg.train.chain else (1.0, 0.0, 0.0)


def chain_loss(addr_params, banks, data: ChainData, truth, mask, key, cfg: Config,
               weights: tuple[float, ...] = (1.0, 0.0, 0.0)):
    """w_nll nll + w_int int + w_best best + w_cover cover (`chain_terms`) + w_rank rank +
    w_distill distill (`rank_terms`), `weights` as in `ChainRun.weights` (missing trailing
    weights 0), averaged over the real rows; aux: the six terms' averages."""
    w = tuple(weights) + (0.0,) * (6 - len(weights))
    logits, points, pre = chain_logits(addr_params, banks, data, cfg)
    terms = chain_terms(logits, points, truth, key, cfg, best_of_k=w[2] != 0, cover=w[3] != 0)
    if w[4] or w[5]:
        terms = terms + rank_terms(logits, pre, points, truth, cfg)
    else:
        terms = terms + (jnp.zeros_like(terms[0]),) * 2
    total = sum(wi * t for wi, t in zip(w, terms))
    return masked_mean(total, mask), tuple(masked_mean(t, mask) for t in terms)


def chain_step(state, banks, batch: Batch, data: ChainData, key, *, cfg: Config,
               weights: tuple[float, ...] = (1.0, 0.0, 0.0)):
    """One update of the addressers through the chain (`chain_loss` with one `ChainRun`'s
    `weights`); the networks that made `data` are frozen."""
    _, fut, _ = prepare(batch, cfg)
    (loss, terms), g = jax.value_and_grad(chain_loss, has_aux=True)(
        state.params, banks, data, fut[:, -1], jnp.asarray(batch.mask), key, cfg, weights)
    return state.apply_gradients(grads=g), loss, terms


# ----------------------------------------------------------------------------- stage 4: gan
def gan_step(g_state, d_state, ae_params, batch: Batch, key, frozen: Frozen | None = None, *,
             cfg: Config):
    """One discriminator and one generator update, each with its own optax state (eq. 25-26).
    The generator is conditioned on the GT endpoint plus N(0, dest_noise^2) noise.
    `frozen`: the batch's precomputed `Frozen` (only `query[0]`, f_past of the full scale
    [B, 2F], is read), else f_past is encoded here."""
    # the first key was the retired rotation augmentation's: kept, so the draws stay the same
    _, k_noise, k_z = jax.random.split(key, 3)
    inputs, fut, _ = prepare(batch, cfg)
    mask = jnp.asarray(batch.mask)
    f_past = (model.encode({"ae": ae_params}, inputs, cfg)[0] if frozen is None
              else frozen.query[0])
    f_past = jax.lax.stop_gradient(f_past)
    goal, z = _goal_and_noise(fut, k_noise, k_z, cfg)
    mods = model.modules(cfg)

    def fake(gp):
        return mods.gen.apply(gp, f_past, goal, z)                          # [B, T, 2]

    # The generator runs forward once: its output serves the discriminator update and, with
    # the saved vjp, the generator's own gradient (the same values as a second forward).
    y, g_vjp = jax.vjp(fake, g_state.params)
    dl, dg = jax.value_and_grad(d_loss)(d_state.params, inputs.past, fut,
                                        jax.lax.stop_gradient(y), mask, cfg)
    d_state = d_state.apply_gradients(grads=dg)
    (gl, tl), gy = jax.value_and_grad(g_loss, has_aux=True)(y, d_state.params, inputs.past, fut,
                                                             mask, cfg)
    (gg,) = g_vjp(gy)
    g_state = g_state.apply_gradients(grads=gg)
    return g_state, d_state, {"g_loss": gl, "d_loss": dl, "traj_loss": tl}


def _goal_and_noise(fut, k_noise, k_z, cfg: Config):
    """The generator's condition, the GT endpoint + N(0, dest_noise^2) [B, 2], and z [B, Z]."""
    goal = fut[:, -1] + cfg.train.dest_noise * jax.random.normal(k_noise, fut[:, -1].shape)
    return goal, jax.random.normal(k_z, (fut.shape[0], cfg.model.noise_dim))


def d_loss(disc_params, past, fut, fake, mask, cfg: Config):
    """Eq. 25, the discriminator's side: real rows against generated ones (one pass over the
    past for both). past [B, T_obs, 2], fut and fake [B, T_pred, 2] -> scalar."""
    logits = model.modules(cfg).disc.apply(disc_params, past, jnp.stack([fut, fake]),
                                           method=Discriminator.score_continuations)
    return masked_mean(jax.nn.softplus(-logits[0]) + jax.nn.softplus(logits[1]), mask)


def g_loss(y, disc_params, past, fut, mask, cfg: Config):
    """L_traj (eq. 26) + adv_weight L_adv (eq. 25, the generator's side) of generated
    futures y [B, T_pred, 2]; aux: L_traj alone."""
    traj = 0.5 * ((y - fut) ** 2).sum(-1).mean(-1)
    adv = jax.nn.softplus(-model.discriminate({"disc": disc_params}, past, y, cfg))
    return masked_mean(traj + cfg.train.adv_weight * adv, mask), masked_mean(traj, mask)


# ---------------------------------------------------------------- stage 6: joint fine-tuning
class Tracks(NamedTuple):
    """The track of every batch row [B] int (`loop.track_groups`), for leave-one-out
    retrieval in a step; per row, so `parallel.data_parallel` splits it like the batch."""
    groups: jax.Array
    per_row = True


def joint_loss(g_params, disc_params, banks, bank_groups, inputs: Inputs, fut, mask, groups,
               goal, z, key, cfg: Config):
    """Section IV-B's joint objective over g_params = {"ae", "addr", "gen"}:
    w_ae (eq. 8's L_int and the past's reconstruction, `ae_loss`) + w_chain (`chain_loss` on
    leave-one-out candidates decoded by the current autoencoders, so the decoder and the
    encoders learn through eq. 11-16) + w_gen (`g_loss`: L_traj + L_adv, the generator
    conditioned on the current f_past), weights `train.joint_weights`.
    -> (loss, (generated futures [B, T_pred, 2], the three terms))."""
    w_ae, w_chain, w_gen = cfg.train.joint_weights
    ae = g_params["ae"]
    l_ae, feats = _ae_terms(ae, inputs, fut, mask, cfg)     # one encoder pass for all terms
    l_chain = jnp.zeros(())
    if w_chain:                          # (w_chain = 0, the paper's objective: no decoding)
        data = _chain_data(ae, banks, bank_groups, inputs, feats, groups, cfg)
        l_chain, _ = chain_loss(g_params["addr"], banks, data, fut[:, -1], mask, key, cfg,
                                joint_chain_weights(cfg))
    y = model.modules(cfg).gen.apply(g_params["gen"], feats[0], goal, z)
    l_gen, _ = g_loss(y, disc_params, inputs.past, fut, mask, cfg)
    total = w_ae * l_ae + w_chain * l_chain + w_gen * l_gen
    return total, (y, {"ae_loss": l_ae, "chain_loss": l_chain, "gen_loss": l_gen})


def joint_step(g_state, d_state, banks, bank_groups, batch: Batch, tracks: Tracks, key, *,
               cfg: Config):
    """One joint update: the autoencoders, addressers and generator (one optax state) on
    `joint_loss` against the current discriminator, and the discriminator (its own state) on
    eq. 25 against the same generated futures. banks: the exported banks the chain stage
    trains on, bank_groups: per scale [M] the track of every bank row."""
    _, k_noise, k_z, k_chain = jax.random.split(key, 4)     # the first: as in `gan_step`
    inputs, fut, _ = prepare(batch, cfg)
    mask = jnp.asarray(batch.mask)
    goal, z = _goal_and_noise(fut, k_noise, k_z, cfg)
    (loss, (y, logs)), g = jax.value_and_grad(joint_loss, has_aux=True)(
        g_state.params, d_state.params, banks, bank_groups, inputs, fut, mask, tracks.groups,
        goal, z, k_chain, cfg)
    dl, dg = jax.value_and_grad(d_loss)(d_state.params, inputs.past, fut,
                                        jax.lax.stop_gradient(y), mask, cfg)
    return (g_state.apply_gradients(grads=g), d_state.apply_gradients(grads=dg),
            dict(logs, loss=loss, d_loss=dl))


def predict_eval(params, banks, batch: Batch, key, cfg: Config, k: int):
    """Full pipeline on a batch: (minADE [B], minFDE [B], ADE_at_minFDE [B]) in world units."""
    pred = model.predict(params, banks, batch, key, cfg, k)
    gt = jnp.asarray(batch.fut)
    return (metrics.min_ade(pred.traj, gt), metrics.min_fde(pred.traj, gt),
            metrics.ade_at_min_fde(pred.traj, gt))


__all__ = ["STAGES", "Frozen", "ChainData", "make_state", "ae_step", "ae_eval", "bank_features",
           "frozen_features", "addr_step", "chain_features", "chain_logits", "chain_terms", "rank_terms",
           "chain_loss", "chain_step", "Tracks", "joint_loss", "joint_step", "d_loss", "g_loss",
           "intention_eval", "gan_step", "predict_eval"]
