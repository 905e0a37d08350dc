"""DPIU assembled from its pieces: scales -> memory retrieval -> intent chain -> generator.

Everything here is a pure function of (params, banks, batch, key); `cfg` is static.
params = {"ae": (scale params ...), "addr": (scale params ...), "gen": ..., "disc": ...};
banks = tuple of `memory.Bank`, one per scale.
"""
from __future__ import annotations

import dataclasses
import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp

from dpiu_jax import intent, memory
from dpiu_jax.memory import ReadyBank
from dpiu_jax.batch import Batch, Prediction
from dpiu_jax.config import Config, IntentConfig
from dpiu_jax.nn import Addresser, Discriminator, Generator, IntentionNet, cosine
from dpiu_jax.transforms import Inputs, normalize, to_world


class Modules(NamedTuple):
    ae: tuple[IntentionNet, ...]
    addr: tuple[Addresser, ...]
    gen: Generator
    disc: Discriminator


@functools.lru_cache(maxsize=None)
def modules(cfg: Config) -> Modules:
    m = cfg.model
    ae = tuple(IntentionNet(window=w, feat_dim=m.feat_dim, conv_channels=m.conv_channels,
                            mlp_hidden=m.mlp_hidden, social_rounds=m.social_rounds,
                            nbr_fraction=m.nbr_fraction)
               for w in m.windows)
    addr = tuple(Addresser(dim=2 * m.feat_dim, hidden=m.addresser_hidden, kind=m.addresser,
                           value_dim=m.feat_dim, candidate_hidden=m.candidate_hidden)
                 for _ in m.windows)
    return Modules(ae, addr, Generator(cfg.data.t_pred, 2 * m.feat_dim, m.noise_dim, m.gen_hidden,
                                       m.dest_embed),
                   Discriminator(m.disc_hidden))


def empty_banks(cfg: Config, exported: bool = False) -> tuple:
    """Zero banks of the training-time shape, or (`exported`) of an exported model's."""
    f, cap = cfg.model.feat_dim, cfg.memory.capacity
    if exported and cfg.memory.export_capacity:
        cap = cfg.memory.export_capacity
    return tuple(memory.Bank(jnp.zeros((cap, 2 * f)), jnp.zeros((cap, f)), jnp.zeros((cap, 2)),
                             jnp.zeros((cap, 2)), jnp.zeros((cap,), bool)) for _ in cfg.model.windows)


def scale_inputs(inputs: Inputs, window: int) -> Inputs:
    """The last `window` observed steps of target and neighbours (eq. 1, method-notes A1)."""
    return Inputs(inputs.past[:, -window:], inputs.nbr[:, :, -window:], inputs.nbr_mask)


def init_params(key: jax.Array, cfg: Config) -> dict:
    """Fresh parameters for every network."""
    mods = modules(cfg)
    b, n, t, tp, f = 2, cfg.data.max_neighbors, cfg.data.t_obs, cfg.data.t_pred, cfg.model.feat_dim
    keys = jax.random.split(key, 2 * len(mods.ae) + 2)
    ae, addr = [], []
    for i, (net, a) in enumerate(zip(mods.ae, mods.addr)):
        w = net.window
        ae.append(net.init(keys[2 * i], jnp.zeros((b, w, 2)), jnp.zeros((b, n, w, 2)),
                           jnp.ones((b, n), bool), jnp.zeros((b, 2, 2))))
        addr.append(a.init(keys[2 * i + 1], jnp.zeros((b, 2 * f)), jnp.zeros((b, 3, 2 * f)),
                           jnp.zeros((b, 3, f)), jnp.zeros((b, 3, 2))))
    gen = mods.gen.init(keys[-2], jnp.zeros((b, 2 * f)), jnp.zeros((b, 2)),
                        jnp.zeros((b, cfg.model.noise_dim)))
    disc = mods.disc.init(keys[-1], jnp.zeros((b, t + tp, 2)))
    return {"ae": tuple(ae), "addr": tuple(addr), "gen": gen, "disc": disc}


def encode(params: dict, inputs: Inputs, cfg: Config) -> tuple[jax.Array, ...]:
    """f_past^r = [st^r; v^r] for every scale (eq. 2-6): tuple of [B, 2F]."""
    mods = modules(cfg)
    return tuple(net.apply(p, *scale_inputs(inputs, net.window), method=IntentionNet.encode)
                 for net, p in zip(mods.ae, params["ae"]))


def address(addr: Addresser, p, q: jax.Array, bank: memory.Bank, cand: jax.Array, *,
            contract: bool = False, attend: bool = True) -> jax.Array:
    """Addresser scores (eq. 10) of queries q [B, D] against bank items cand [B, P] -> [B, P].

    The memory side of the score does not depend on the query, so it is computed for whichever
    is smaller (a static choice from the shapes): the whole bank [M, S] once, then gathered
    (training and batched evaluation, B x P > M), or only the B x P candidate rows (small
    batches, e.g. batch-1 latency). Both give the same scores up to float round-off; -1
    candidates read row 0. On the whole-bank path the scores are the same floats as with
    `ReadyBank`s; `contract=True` (the training steps) and `attend` as in
    `Addresser.pair_score`."""
    qs = addr.apply(p, q, method=Addresser.query_side)                          # [B, S]
    rows = jnp.maximum(cand, 0)
    if cand.size < bank.keys.shape[0]:
        ms = addr.apply(p, bank.keys[rows], bank.values[rows],
                        method=Addresser.memory_side)                           # [B, P, S]
        contract = False
    else:
        ms = addr.apply(p, bank.keys, bank.values, method=Addresser.memory_side)[rows]
    return addr.apply(p, qs, ms, contract, attend, method=Addresser.pair_score)


def prepare_banks(params: dict, banks: tuple, cfg: Config) -> tuple[ReadyBank, ...]:
    """The query-independent part of retrieval and addressing, once per model: a tuple of
    `memory.Bank` -> a tuple of `ReadyBank`. `predict` and `coarse_intentions` accept either;
    with ReadyBanks a call skips normalising the keys and W_m over the bank (batched SDD
    predictions are bit-identical either way)."""
    mods = modules(cfg)
    return tuple(ReadyBank(memory.unit(b.keys),
                           a.apply(p, b.keys, b.values, method=Addresser.memory_side),
                           b.values, b.valid)
                 for a, p, b in zip(mods.addr, params["addr"], banks))


def chain_config(cfg: Config) -> IntentConfig:
    """The chain's settings for what `coarse_intentions` returns: A6's dropout is already
    applied there (only the kept items are decoded), so the chain keeps all it is given."""
    return dataclasses.replace(cfg.intent, use_dropout=False)


def coarse_intentions(params: dict, banks: tuple, inputs: Inputs, cfg: Config):
    """Eq. 10-11 per scale: raw-cosine prefilter, addresser re-ranking to the top L^r and A6's
    dropout to the top n_r = `intent.num_kept(L^r)` of them, the only ones decoded (D_int via
    `IntentionNet.decode_dest`: the same results as `IntentionNet.decode`, up to float
    round-off, without materialising [B, n, ...] broadcasts of f_past and the past). Feed
    them to the chain with `chain_config(cfg)`.

    With a candidate head (`ModelConfig.candidate_hidden`) its score of each decoded intention
    is added to the addresser's after the decoding (the kept set is the addresser's).

    Returns (coarse: tuple of [B, n_r, 2], scores: tuple of [B, n_r] (best first by the
    addresser's score, -inf for a missing candidate), f_past: tuple of [B, 2F]).
    """
    mods = modules(cfg)
    ic = cfg.intent
    feats = encode(params, inputs, cfg)
    coarse, scores = [], []
    for r, (net, addr, bank, q) in enumerate(zip(mods.ae, mods.addr, banks, feats)):
        if isinstance(bank, ReadyBank):
            _, cand = memory.retrieve(q, bank.unit_keys, bank.valid, ic.prefilter[r],
                                      unit_keys=True)                            # [B, P]
            qs = addr.apply(params["addr"][r], q, method=Addresser.query_side)   # [B, S]
            s = addr.apply(params["addr"][r], qs, bank.mem_side[jnp.maximum(cand, 0)],
                           method=Addresser.pair_score)
        else:
            _, cand = memory.retrieve(q, bank.keys, bank.valid, ic.prefilter[r])  # [B, P]
            s = address(addr, params["addr"][r], q, bank, cand)                   # [B, P]
        s = jnp.where((cand >= 0) & bank.valid[cand], s, -jnp.inf)
        n = intent.num_kept(ic.num_retrieved[r], ic)         # A6: the top n of the top L
        s_top, j = jax.lax.top_k(s, ic.num_retrieved[r])                          # [B, L]
        s_top, idx = s_top[:, :n], jnp.take_along_axis(cand, j[:, :n], 1)         # [B, n]
        past = scale_inputs(inputs, net.window).past
        dest = net.apply(params["ae"][r], q, bank.values, idx, past,
                         method=IntentionNet.decode_dest)                       # eq. 11
        if cfg.model.candidate_hidden:                       # the candidate head's judgement
            s_top = s_top + addr.apply(params["addr"][r], q, dest, method=Addresser.candidate_score)
        coarse.append(dest)
        scores.append(s_top)
    return tuple(coarse), tuple(scores), feats


def generate(params: dict, f_past: jax.Array, intentions: jax.Array, key: jax.Array,
             cfg: Config) -> jax.Array:
    """Complete K intentions into trajectories (eq. 22-24): f_past [B, 2F], intentions
    [B, K, 2] -> [B, K, T_pred, 2] in the normalised frame (last point = intention)."""
    b, k = intentions.shape[:2]
    z = jax.random.normal(key, (b, k, cfg.model.noise_dim))
    fp = jnp.broadcast_to(f_past[:, None], (b, k, f_past.shape[-1]))
    return modules(cfg).gen.apply(params["gen"], fp, intentions, z)


def kinematic_path(past: jax.Array, intentions: jax.Array, t_pred: int) -> jax.Array:
    """The constant-acceleration path that leaves the last observed point with the velocity
    of the last observed step v and reaches each intention y at the last step:
    x(t) = v t + (y - v T) (t / T)^2, t = 1..T. past [B, T_obs, 2] (relative to the last
    observed point), intentions [B, K, 2] -> [B, K, T_pred, 2], the same frame."""
    v = (past[:, -1] - past[:, -2])[:, None, None]                       # [B, 1, 1, 2]
    t = jnp.arange(1, t_pred + 1, dtype=past.dtype)[:, None]              # [T, 1]
    return v * t + (intentions[:, :, None] - v * t_pred) * (t / t_pred) ** 2


def predict(params: dict, banks: tuple, batch: Batch, key: jax.Array, cfg: Config,
            k: int) -> Prediction:
    """The whole inference pipeline for a batch: K trajectories with probabilities."""
    inputs, frame = normalize(batch, cfg.data)
    coarse, scores, feats = coarse_intentions(params, banks, inputs, cfg)
    k_int, k_gen = jax.random.split(key)
    ints, probs = intent.predict_intentions(coarse, scores, k_int, chain_config(cfg), k)
    traj = generate(params, feats[0], ints, k_gen, cfg)
    w = cfg.model.kinematic_weight
    if w:   # ModelConfig.kinematic_weight
        traj = (1 - w) * traj + w * kinematic_path(inputs.past, ints, cfg.data.t_pred)
    return Prediction(to_world(traj, frame), to_world(ints, frame), probs)


def candidates(params: dict, banks: tuple, batch: Batch, cfg: Config):
    """The coarse intentions the chain clusters and their inclination (eq. 10-13), in world
    units: points [B, N, 2], p [B, N] (sums to 1 per agent), valid [B, N] bool (p's support).
    What `evaluation.calibration` scores against the true endpoint."""
    inputs, frame = normalize(batch, cfg.data)
    coarse, scores, _ = coarse_intentions(params, banks, inputs, cfg)
    points, p, valid = intent.inclination(coarse, scores, chain_config(cfg))
    return to_world(points, frame), p, valid


def intention_points(params: dict, banks: tuple, batch: Batch, key: jax.Array, cfg: Config,
                     k: int) -> tuple[jax.Array, jax.Array]:
    """Only the K intentions (normalised frame) and their probabilities; used to validate the
    addresser stage without the generator."""
    inputs, _ = normalize(batch, cfg.data)
    coarse, scores, _ = coarse_intentions(params, banks, inputs, cfg)
    return intent.predict_intentions(coarse, scores, key, chain_config(cfg), k)


def discriminate(params: dict, past: jax.Array, fut: jax.Array, cfg: Config) -> jax.Array:
    """Discriminator logits for [X; Y] (normalised frame): [B, T_obs, 2], [B, T_pred, 2] -> [B]."""
    return modules(cfg).disc.apply(params["disc"], jnp.concatenate([past, fut], 1))


__all__ = ["Modules", "ReadyBank", "Prediction", "modules", "init_params", "empty_banks", "encode",
           "prepare_banks", "address", "coarse_intentions", "chain_config",
           "generate", "kinematic_path", "predict", "candidates", "intention_points", "discriminate", "cosine"]
