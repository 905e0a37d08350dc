"""Trajectory and social encoders (paper eq. 2-6, method-notes §2.1)."""
from __future__ import annotations

import math
from typing import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp


class MLP(nn.Module):
    """Dense layers with ReLU between them and a linear output. [..., I] -> [..., out]."""
    hidden: Sequence[int]
    out: int

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        for h in self.hidden:
            x = nn.relu(nn.Dense(h)(x))
        return nn.Dense(self.out)(x)


class STEncoder(nn.Module):
    """Spatio-temporal encoder E_1 (eq. 2): Conv1d(2->C, k=3) -> ReLU -> GRU(C->F).

    Any window length T >= 1. [..., T, 2] -> [..., F] (last GRU state). `st_encode` is the same
    computation as a pure function of its parameters.
    """
    feat_dim: int
    conv_channels: int = 16

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        lead, t = x.shape[:-2], x.shape[-2]
        h = x.reshape((-1, t, x.shape[-1]))
        h = nn.relu(nn.Conv(self.conv_channels, kernel_size=(3,), padding="SAME")(h))
        carry, _ = nn.RNN(nn.GRUCell(self.feat_dim), return_carry=True)(h)
        return carry.reshape(lead + (self.feat_dim,))


class SocialEncoder(nn.Module):
    """Interaction encoder E_2 by neural message passing (eq. 3-6, NMMP-style).

    Each target's graph holds the target (node 0) and its N padded neighbours, fully connected
    with self-loops. Nodes start as STEncoder features of their pasts (eq. 3); an edge j -> i is
    MLP([v_i, v_j, Dense(p_j - p_i)]) with p the last observed positions (eq. 4); a round sets
    v_i = MLP(mean_j e_ij) (eq. 5) and e_ij = MLP([v_i, v_j]) (eq. 6). Means run over valid
    senders only, so padding never changes an output.

    The computation is `social_encode` on this module's own parameters: every first layer of a
    concatenation is split by rows (W [v_i; v_j] = W_i v_i + W_j v_j, per node instead of per
    pair) and the last round runs for the target node only, the one output read.
    `nbr_fraction` / `pair_fraction` (ModelConfig) pack the valid neighbours / pairs.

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
    pair_fraction: float = 0.0

    @nn.compact
    def __call__(self, past: jax.Array, nbr: jax.Array, nbr_mask: jax.Array) -> jax.Array:
        if self.is_initializing():                  # declare every parameter at its shape
            f, z = self.feat_dim, jnp.zeros((1, self.feat_dim), past.dtype)
            STEncoder(f, self.conv_channels, name="node_encoder")(past[:1])
            nn.Dense(f, name="spatial_embedding")(jnp.zeros((1, 2), past.dtype))
            MLP((2 * f,), f, name="edge_init")(jnp.zeros((1, 3 * f), past.dtype))
            for k in range(self.rounds):
                MLP((2 * f,), f, name=f"node_{k}")(z)
                MLP((2 * f,), f, name=f"edge_{k}")(jnp.zeros((1, 2 * f), past.dtype))
            MLP((2 * f,), f, name="node_out")(z)
        rows = math.ceil(self.nbr_fraction * nbr.shape[0] * nbr.shape[1])
        pairs = math.ceil(self.pair_fraction * nbr.shape[0] * (nbr.shape[1] + 1) ** 2)
        return social_encode(self.variables["params"], past, nbr, nbr_mask,
                             self.conv_channels, self.rounds, rows, pairs)


# ------------------------------------------- the social encoder's computation (its parameters)
# `SocialEncoder.__call__` runs these on its own parameter tree: every first Dense layer of a
# concatenation [v_i; v_j; emb] is split by rows (W [v_i; v_j] = W_i v_i + W_j v_j, per node
# instead of per pair), and the last message round is evaluated only for the target node.


def gru_last(p, x):
    """Last state of flax's `nn.RNN(nn.GRUCell(F))` from a zero carry, x: [N, T, C] -> [N, F].
    Same gate equations as `GRUCell`; the three input projections are one matmul over all
    steps and the three recurrent ones one matmul per step."""
    wi = jnp.concatenate([p["ir"]["kernel"], p["iz"]["kernel"], p["in"]["kernel"]], 1)
    bi = jnp.concatenate([p["ir"]["bias"], p["iz"]["bias"], p["in"]["bias"]])
    wh = jnp.concatenate([p["hr"]["kernel"], p["hz"]["kernel"], p["hn"]["kernel"]], 1)
    f = p["hr"]["kernel"].shape[0]
    xi = x @ wi + bi                                                          # [N, T, 3F]
    h = None
    for t in range(x.shape[1]):
        xr, xz, xn = xi[:, t, :f], xi[:, t, f:2 * f], xi[:, t, 2 * f:]
        if h is None:                       # zero carry: the recurrent products vanish
            r, z = jax.nn.sigmoid(xr), jax.nn.sigmoid(xz)
            n = jnp.tanh(xn + r * p["hn"]["bias"])
            h = (1.0 - z) * n
        else:
            hh = h @ wh
            r = jax.nn.sigmoid(xr + hh[:, :f])
            z = jax.nn.sigmoid(xz + hh[:, f:2 * f])
            n = jnp.tanh(xn + r * (hh[:, 2 * f:] + p["hn"]["bias"]))
            h = (1.0 - z) * n + z * h
    return h




def st_encode(p, x: jax.Array, conv_channels: int) -> jax.Array:
    """`STEncoder` on its parameters p {Conv_0, GRUCell_0}: [..., T, 2] -> [..., F]."""
    lead, t = x.shape[:-2], x.shape[-2]
    h = x.reshape((-1, t, x.shape[-1]))
    h = jax.nn.relu(nn.Conv(conv_channels, kernel_size=(3,), padding="SAME").apply(
        {"params": p["Conv_0"]}, h))
    f = p["GRUCell_0"]["hr"]["kernel"].shape[0]
    # flax's scanned cell: with gradients it measured faster than `gru_last`'s fused gates
    # (10 vs 20 ms forward + backward over [2304, 8, 16] on the 2-core CPU)
    out, _ = nn.RNN(nn.GRUCell(f), return_carry=True).apply({"params": {"cell": p["GRUCell_0"]}}, h)
    return out.reshape(lead + (f,))


def mlp_tail(p, h, first: int = 1):
    """Layers Dense_first .. Dense_n of an `MLP` on its parameters p, from h (first = 1: h is
    the activated first hidden layer; first = 0: the whole MLP on its input)."""
    n = len(p)
    for i in range(first, n):
        h = h @ p[f"Dense_{i}"]["kernel"] + p[f"Dense_{i}"]["bias"]
        if i < n - 1:
            h = jax.nn.relu(h)
    return h


def _mean_messages(p, vi, vj, mask, extra=None, rows: int = 0):
    """Mean over valid senders j of the edge MLP p on the pair features [v_i; v_j (; extra_ij)],
    without building the pair features (the first layer is split by rows).

    vi: [B, I, F] receivers' rows i; vj: [B, J, F]; mask: [B, I, J] 1 for valid pairs;
    extra: None or (x [B, I, J, E], w [E, H0]), further inputs whose first-layer contribution is
    x @ w. Returns [B, I, out] (zeros for a row without a valid pair). With 0 < rows < B * I * J
    the MLP runs only on the valid pairs, packed into `rows` rows and summed per receiver by
    `segment_sum` (a batch with more valid pairs takes the dense path, `lax.cond`)."""
    f = vi.shape[-1]
    k0 = p["Dense_0"]["kernel"]
    ai = vi @ k0[:f] + p["Dense_0"]["bias"]                                 # [B, I, H0]
    aj = vj @ k0[f:2 * f]                                                   # [B, J, H0]
    b, i, j = ai.shape[0], ai.shape[1], aj.shape[1]
    denom = jnp.maximum(mask.sum(2), 1.0)[..., None]                        # [B, I, 1]

    def dense(_):
        h = ai[:, :, None] + aj[:, None]
        if extra is not None:
            h = h + extra[0] @ extra[1]
        e = mlp_tail(p, jax.nn.relu(h))                                     # [B, I, J, out]
        return (e * mask[..., None]).sum(2) / denom

    if not 0 < rows < b * i * j:
        return dense(None)
    flat = mask.reshape(-1) > 0
    count = jnp.sum(flat)

    def packed(_):
        idx = jnp.nonzero(flat, size=rows, fill_value=0)[0]                 # [rows]
        bb, ii, jj = idx // (i * j), (idx // j) % i, idx % j
        h = ai[bb, ii] + aj[bb, jj]
        if extra is not None:
            h = h + extra[0].reshape(b * i * j, -1)[idx] @ extra[1]
        e = mlp_tail(p, jax.nn.relu(h))                                     # [rows, out]
        e = jnp.where((jnp.arange(rows) < count)[:, None], e, 0.0)
        total = jax.ops.segment_sum(e, bb * i + ii, num_segments=b * i,
                                    indices_are_sorted=True)
        return total.reshape(b, i, -1) / denom

    return jax.lax.cond(count <= rows, packed, dense, None)


def _node_features(p, past, nbr, nbr_mask, conv_channels: int, nbr_rows: int) -> jax.Array:
    """Node features [B, N+1, F]: the target's and its neighbours' `st_encode`. With
    0 < nbr_rows < B * N only the valid neighbours are encoded, packed into nbr_rows rows
    (a batch with more takes the dense path, `lax.cond`); padded neighbours get zeros, which
    no output reads (every message from or to them is masked)."""
    b, n, t = nbr.shape[:3]
    v0 = st_encode(p, past, conv_channels)[:, None]                         # [B, 1, F]
    if not 0 < nbr_rows < b * n:
        return jnp.concatenate([v0, st_encode(p, nbr, conv_channels)], 1)
    flat, fmask = nbr.reshape(b * n, t, 2), nbr_mask.reshape(b * n)
    count = jnp.sum(fmask)

    def packed(_):
        idx = jnp.nonzero(fmask, size=nbr_rows, fill_value=0)[0]            # [rows]
        enc = st_encode(p, flat[idx], conv_channels)
        enc = jnp.where((jnp.arange(nbr_rows) < count)[:, None], enc, 0.0)
        return jnp.zeros((b * n, enc.shape[-1]), enc.dtype).at[idx].add(enc)

    def dense(_):
        return jnp.where(fmask[:, None], st_encode(p, flat, conv_channels), 0.0)

    vn = jax.lax.cond(count <= nbr_rows, packed, dense, None)
    return jnp.concatenate([v0, vn.reshape(b, n, -1)], 1)


def social_encode(p, past, nbr, nbr_mask, conv_channels: int, rounds: int,
                  nbr_rows: int = 0, pair_rows: int = 0) -> jax.Array:
    """`SocialEncoder` on its parameters p: past [B, T, 2], nbr [B, N, T, 2], nbr_mask [B, N]
    -> [B, F] (eq. 3-6). `nbr_rows`: see `_node_features` (0: every neighbour slot);
    `pair_rows`: the all-pairs edge layers run on at most that many valid (i, j) pairs, packed
    (`_mean_messages`; 0: on all B (N+1)^2 pairs)."""
    nodes = jnp.concatenate([past[:, None], nbr], axis=1)                   # [B, N+1, T, 2]
    mask = jnp.concatenate([jnp.ones_like(nbr_mask[:, :1]), nbr_mask], 1).astype(past.dtype)
    v = _node_features(p["node_encoder"], past, nbr, nbr_mask, conv_channels, nbr_rows)
    f = v.shape[-1]
    pos = nodes[:, :, -1]
    rel = pos[:, None, :, :] - pos[:, :, None, :]                           # [B, i, j, 2]
    se = p["spatial_embedding"]
    k_emb = p["edge_init"]["Dense_0"]["kernel"][2 * f:]                     # [F, H0]
    # Dense(rel) then its rows of the first edge layer: one affine map 2 -> H0
    emb = (jnp.concatenate([rel, jnp.ones_like(rel[..., :1])], -1),
           jnp.concatenate([se["kernel"], se["bias"][None]]) @ k_emb)       # [B, i, j, 3], [3, H0]
    m_ij = mask[:, :, None] * mask[:, None, :]

    rows = v if rounds > 0 else v[:, :1]        # the last edge layer: only the target's row
    r = rows.shape[1]
    msg = _mean_messages(p["edge_init"], rows, v, m_ij[:, :r], (emb[0][:, :r], emb[1]), pair_rows)
    for k in range(rounds):
        v = mlp_tail(p[f"node_{k}"], msg, first=0)
        rows = v if k < rounds - 1 else v[:, :1]
        r = rows.shape[1]
        # the target-only last layer stays dense: its pairs are few, and mostly valid
        msg = _mean_messages(p[f"edge_{k}"], rows, v, m_ij[:, :r], None,
                             pair_rows if k < rounds - 1 else 0)
    return mlp_tail(p["node_out"], msg, first=0)[:, 0]
