"""Per-scale intention autoencoder: encoders E_1^r, E_2^r, future encoder and D_int^r
(eq. 2-8, method-notes §2.2, A2-A3)."""
from __future__ import annotations

from typing import NamedTuple, Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp

from dpiu_jax.nn.encoders import SocialEncoder, STEncoder, STWeights, st_encode
from dpiu_jax.nn.layers import MLP, Affine, mlp


class DecoderWeights(NamedTuple):
    """D_int's parameters: the first stage's MLPs, the residual encoder and the second
    stage's destination MLP (the second reconstruction is never read)."""
    dest_1: tuple[Affine, ...]
    recon_1: tuple[Affine, ...]
    residual: STWeights
    dest_2: tuple[Affine, ...]


class IntentionNet(nn.Module):
    """One scale's intention model.

    - `encode(past, nbr, nbr_mask)`: f_past = [st; v], [B, T_r, 2] ... -> [B, 2F] (the memory key).
    - `encode_future(fut_tail)`: f_fut from the last two future points [B, 2, 2] -> [B, F]
      (the memory value).
    - `decode(key, value, past)`: D_int with MemoNet's two-stage residual decoding, leading
      dims broadcast: key [..., 2F], value [..., F], past [..., T_r, 2] ->
      (destination [..., 2], past reconstruction [..., T_r, 2]).
    - `decode_dest(key, bank_values, idx, past)`: only the destinations, for L bank items per
      agent (eq. 11, inference; `decode_dest` below).
    - `__call__` = training forward (eq. 7-8): returns (dest, recon, key, value).
    """
    window: int
    feat_dim: int = 32
    conv_channels: int = 16
    mlp_hidden: Sequence[int] = (128, 128)
    social_rounds: int = 1
    nbr_fraction: float = 0.0     # `SocialEncoder.nbr_fraction`

    def setup(self):
        f, c, h, t = self.feat_dim, self.conv_channels, tuple(self.mlp_hidden), self.window
        self.past_encoder = STEncoder(f, c)
        self.social_encoder = SocialEncoder(f, c, self.social_rounds, self.nbr_fraction)
        self.future_encoder = STEncoder(f, c)
        self.dest_1 = MLP(3 * f, h, 2)
        self.recon_1 = MLP(3 * f, h, 2 * t)
        self.residual_encoder = STEncoder(f, c)
        self.dest_2 = MLP(3 * f, h, 2)
        self.recon_2 = MLP(3 * f, h, 2 * t)

    def encode(self, past, nbr, nbr_mask):
        return jnp.concatenate([self.past_encoder(past),
                                self.social_encoder(past, nbr, nbr_mask)], -1)

    def encode_future(self, fut_tail):
        return self.future_encoder(fut_tail)

    def decode(self, key, value, past):
        t = self.window
        z = jnp.concatenate([key, value], -1)
        dest = self.dest_1(z)
        recon = self.recon_1(z).reshape(z.shape[:-1] + (t, 2))
        d = self.residual_encoder(past - recon)
        f_soc = key[..., self.feat_dim:]
        z2 = jnp.concatenate([d, f_soc, value], -1)
        dest = dest + self.dest_2(z2)
        recon = recon + self.recon_2(z2).reshape(recon.shape)
        return dest, recon

    def decoder_weights(self) -> DecoderWeights:
        return DecoderWeights(self.dest_1.weights(), self.recon_1.weights(),
                              self.residual_encoder.weights(), self.dest_2.weights())

    def decode_dest(self, key, bank_values, idx, past):
        return decode_dest(self.decoder_weights(), key, bank_values, idx, past)

    def __call__(self, past, nbr, nbr_mask, fut_tail):
        key = self.encode(past, nbr, nbr_mask)
        value = self.encode_future(fut_tail)
        dest, recon = self.decode(key, value, past)
        return dest, recon, key, value


# --------------------------------------------------------------------- fused inference decode

DECODE_ROWS = 4096


def decode_dest(w: DecoderWeights, key: jax.Array, bank_values: jax.Array, idx: jax.Array,
                past: jax.Array) -> jax.Array:
    """Destinations of `IntentionNet.decode` for L bank items per agent, without the broadcasts.

    Equals ``decode(key[:, None], bank_values[idx], past[:, None])[0]`` up to float round-off:
    every first layer of ``[key; value]`` (and of ``[d; f_soc; value]`` in the second stage) is
    split by rows into a per-agent part (once per agent) and a per-item value part (once per
    bank row when ``B * L > M``, else per item), the dest/recon MLPs of a stage share one
    first-layer matmul, and the residual GRU runs with fused gates. The unused second-stage
    reconstruction is not computed.

    Args:
      w: the scale's `DecoderWeights`; key: [B, 2F] f_past; bank_values: [M, F];
      idx: [B, L] int bank rows (negative indices wrap as in ``bank_values[idx]``);
      past: [B, T, 2] the scale's window.

    Returns:
      dest: [B, L, 2].
    """
    f = key.shape[-1] // 2
    b, l = idx.shape
    dt = key.dtype
    idx = jnp.where(idx < 0, idx + bank_values.shape[0], idx)
    wv = jnp.concatenate([w.dest_1[0].w[2 * f:], w.recon_1[0].w[2 * f:],
                          w.dest_2[0].w[2 * f:]], 1)                         # [F, 3H]
    if b * l > bank_values.shape[0]:        # project the bank once, gather rows per chunk
        bank_proj = bank_values.astype(dt) @ wv                              # [M, 3H]
        item_proj = lambda i: bank_proj[i]
    else:
        item_proj = lambda i: bank_values[i].astype(dt) @ wv

    def one(args):                          # one agent; vmapped over a chunk by lax.map
        k, i, pa = args
        return _decode_dest_rows(w, k[None], item_proj(i)[None], pa[None])[0]

    # Agent chunks of ~DECODE_ROWS items keep the [rows, hidden] intermediates in cache.
    chunk = max(1, min(b, DECODE_ROWS // max(l, 1)))
    return jax.lax.map(one, (key, idx, past), batch_size=chunk)


def _decode_dest_rows(w: DecoderWeights, key, vp, past):
    """`decode_dest` on B agents given the per-item value projections vp [B, L, 3H]."""
    f, t = key.shape[-1] // 2, past.shape[1]
    b, l = vp.shape[:2]
    d1, r1 = w.dest_1, w.recon_1
    hd = d1[0].w.shape[1]                                   # first hidden width of each MLP
    # Stage 1, first layers of dest_1 and recon_1 side by side: z = [key (2F); value (F)].
    w1 = jnp.concatenate([d1[0].w, r1[0].w], 1)                              # [3F, 2H]
    b1 = jnp.concatenate([d1[0].b, r1[0].b])
    a1 = key @ w1[:2 * f] + b1                                               # [B, 2H]
    h1 = jax.nn.relu(a1[:, None] + vp[..., :2 * hd])                         # [B, L, 2H]
    dest = mlp(d1, h1[..., :hd], first=1)
    recon = mlp(r1, h1[..., hd:], first=1).reshape(b, l, t, 2)

    # Stage 2: residual encoder over past - recon, then dest_2([d; f_soc; value]).
    d2 = w.dest_2
    w2 = d2[0].w                                                             # [3F, H]
    x = (past[:, None] - recon).reshape(b * l, t, 2)
    d = st_encode(w.residual, x, fused=True).reshape(b, l, f)
    a2 = key[:, f:] @ w2[f:2 * f] + d2[0].b                                  # [B, H]
    h2 = jax.nn.relu(d @ w2[:f] + a2[:, None] + vp[..., 2 * hd:])
    return dest + mlp(d2, h2, first=1)
