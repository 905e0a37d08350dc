"""Trajectory and social encoders (paper eq. 2-6, method-notes §2.1)."""
from __future__ import annotations

import math
from typing import NamedTuple

import flax.linen as nn
import jax
import jax.numpy as jnp

from dpiu_jax.nn.layers import (MLP, Affine, Conv1d, ConvWeights, GRU, GRUWeights, Linear,
                                conv_relu, gru_last, gru_scan, mlp)


class STWeights(NamedTuple):
    conv: ConvWeights
    gru: GRUWeights


def st_encode(w: STWeights, x: jax.Array, fused: bool = False) -> jax.Array:
    """E_1 (eq. 2): Conv1d(2 -> C, k = 3) -> ReLU -> GRU(C -> F), the last state.
    x [..., T, 2] -> [..., F]; `fused`: the GRU by `gru_last` (inference) instead of its scan."""
    lead, t = x.shape[:-2], x.shape[-2]
    h = conv_relu(w.conv, x.reshape((-1, t, x.shape[-1])))
    h = gru_last(w.gru, h) if fused else gru_scan(w.gru, h)
    return h.reshape(lead + h.shape[-1:])


class STEncoder(nn.Module):
    """Spatio-temporal encoder E_1 (eq. 2), any window length T >= 1: [..., T, 2] -> [..., F]."""
    feat_dim: int
    conv_channels: int = 16

    def setup(self):
        self.conv = Conv1d(2, self.conv_channels, name="Conv_0")
        self.gru = GRU(self.conv_channels, self.feat_dim, name="GRUCell_0")

    def weights(self) -> STWeights:
        return STWeights(self.conv.weights(), self.gru.weights())

    def __call__(self, x: jax.Array, fused: bool = False) -> jax.Array:
        return st_encode(self.weights(), x, fused)


class SocialWeights(NamedTuple):
    node_encoder: STWeights
    spatial_embedding: Affine
    edge_init: tuple[Affine, ...]
    nodes: tuple[tuple[Affine, ...], ...]     # one MLP per message round
    edges: tuple[tuple[Affine, ...], ...]
    node_out: tuple[Affine, ...]


class SocialEncoder(nn.Module):
    """Interaction encoder E_2 by neural message passing (eq. 3-6, NMMP-style).

    Each target's graph holds the target (node 0) and its N padded neighbours, fully connected
    with self-loops. Nodes start as STEncoder features of their pasts (eq. 3); an edge j -> i is
    MLP([v_i, v_j, Dense(p_j - p_i)]) with p the last observed positions (eq. 4); a round sets
    v_i = MLP(mean_j e_ij) (eq. 5) and e_ij = MLP([v_i, v_j]) (eq. 6). Means run over valid
    senders only, so padding never changes an output. The computation is `social_encode`.
    `nbr_fraction` (ModelConfig) packs the valid neighbours.

    Args:
      past: [B, T, 2] target past (normalised frame).
      nbr: [B, N, T, 2] neighbour pasts; nbr_mask: [B, N] bool.
    Returns:
      [B, F] the target node's interaction feature v.
    """
    feat_dim: int
    conv_channels: int = 16
    rounds: int = 1
    nbr_fraction: float = 0.0

    def setup(self):
        f = self.feat_dim
        self.node_encoder = STEncoder(f, self.conv_channels)
        self.spatial_embedding = Linear(2, f)
        self.edge_init = MLP(3 * f, (2 * f,), f)
        self.nodes = [MLP(f, (2 * f,), f, name=f"node_{k}") for k in range(self.rounds)]
        self.edges = [MLP(2 * f, (2 * f,), f, name=f"edge_{k}") for k in range(self.rounds)]
        self.node_out = MLP(f, (2 * f,), f)

    def weights(self) -> SocialWeights:
        return SocialWeights(self.node_encoder.weights(), self.spatial_embedding.weights(),
                             self.edge_init.weights(),
                             tuple(m.weights() for m in self.nodes),
                             tuple(m.weights() for m in self.edges), self.node_out.weights())

    def __call__(self, past: jax.Array, nbr: jax.Array, nbr_mask: jax.Array) -> jax.Array:
        rows = math.ceil(self.nbr_fraction * nbr.shape[0] * nbr.shape[1])
        return social_encode(self.weights(), past, nbr, nbr_mask, rows)


# ------------------------------------------------------------ the social encoder's computation
# Every first layer of a concatenation [v_i; v_j; emb] is split by rows (W [v_i; v_j] =
# W_i v_i + W_j v_j, per node instead of per pair), and the last message round is evaluated
# only for the target node, the one output read.


def _mean_messages(layers, vi, vj, mask, extra=None):
    """Mean over valid senders j of the edge MLP `layers` on the pair features
    [v_i; v_j (; extra_ij)], without building the pair features (the first layer split by rows).

    vi: [B, I, F] receivers' rows i; vj: [B, J, F]; mask: [B, I, J] 1 for valid pairs;
    extra: None or (x [B, I, J, E], w [E, H0]), further inputs whose first-layer contribution is
    x @ w. Returns [B, I, out] (zeros for a row without a valid pair)."""
    f = vi.shape[-1]
    k0 = layers[0].w
    ai = vi @ k0[:f] + layers[0].b                                         # [B, I, H0]
    aj = vj @ k0[f:2 * f]                                                   # [B, J, H0]
    denom = jnp.maximum(mask.sum(2), 1.0)[..., None]                        # [B, I, 1]
    h = ai[:, :, None] + aj[:, None]
    if extra is not None:
        h = h + extra[0] @ extra[1]
    e = mlp(layers, jax.nn.relu(h), first=1)                                # [B, I, J, out]
    return (e * mask[..., None]).sum(2) / denom


def _node_features(w: STWeights, past, nbr, nbr_mask, nbr_rows: int) -> jax.Array:
    """Node features [B, N+1, F]: the target's and its neighbours' `st_encode`. With
    0 < nbr_rows < B * N only the valid neighbours are encoded, packed into nbr_rows rows
    (a batch with more takes the dense path, `lax.cond`); padded neighbours get zeros, which
    no output reads (every message from or to them is masked)."""
    b, n, t = nbr.shape[:3]
    v0 = st_encode(w, past)[:, None]                                        # [B, 1, F]
    if not 0 < nbr_rows < b * n:
        return jnp.concatenate([v0, st_encode(w, nbr)], 1)
    flat, fmask = nbr.reshape(b * n, t, 2), nbr_mask.reshape(b * n)
    count = jnp.sum(fmask)

    def packed(_):
        idx = jnp.nonzero(fmask, size=nbr_rows, fill_value=0)[0]            # [rows]
        enc = st_encode(w, flat[idx])
        enc = jnp.where((jnp.arange(nbr_rows) < count)[:, None], enc, 0.0)
        return jnp.zeros((b * n, enc.shape[-1]), enc.dtype).at[idx].add(enc)

    def dense(_):
        return jnp.where(fmask[:, None], st_encode(w, flat), 0.0)

    vn = jax.lax.cond(count <= nbr_rows, packed, dense, None)
    return jnp.concatenate([v0, vn.reshape(b, n, -1)], 1)


def social_encode(w: SocialWeights, past, nbr, nbr_mask, nbr_rows: int = 0) -> jax.Array:
    """`SocialEncoder` on its weights: past [B, T, 2], nbr [B, N, T, 2], nbr_mask [B, N]
    -> [B, F] (eq. 3-6). `nbr_rows`: see `_node_features` (0: every neighbour slot)."""
    nodes = jnp.concatenate([past[:, None], nbr], axis=1)                   # [B, N+1, T, 2]
    mask = jnp.concatenate([jnp.ones_like(nbr_mask[:, :1]), nbr_mask], 1).astype(past.dtype)
    v = _node_features(w.node_encoder, past, nbr, nbr_mask, nbr_rows)
    f = v.shape[-1]
    pos = nodes[:, :, -1]
    rel = pos[:, None, :, :] - pos[:, :, None, :]                           # [B, i, j, 2]
    se = w.spatial_embedding
    k_emb = w.edge_init[0].w[2 * f:]                                        # [F, H0]
    # Dense(rel) then its rows of the first edge layer: one affine map 2 -> H0
    emb = (jnp.concatenate([rel, jnp.ones_like(rel[..., :1])], -1),
           jnp.concatenate([se.w, se.b[None]]) @ k_emb)                     # [B, i, j, 3], [3, H0]
    m_ij = mask[:, :, None] * mask[:, None, :]
    rounds = len(w.nodes)

    rows = v if rounds > 0 else v[:, :1]        # the last edge layer: only the target's row
    r = rows.shape[1]
    msg = _mean_messages(w.edge_init, rows, v, m_ij[:, :r], (emb[0][:, :r], emb[1]))
    for k in range(rounds):
        v = mlp(w.nodes[k], msg)
        rows = v if k < rounds - 1 else v[:, :1]
        r = rows.shape[1]
        msg = _mean_messages(w.edges[k], rows, v, m_ij[:, :r])
    return mlp(w.node_out, msg)[:, 0]
