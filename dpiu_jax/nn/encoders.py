"""Trajectory and social encoders (paper eq. 2-6, method-notes §2.1)."""
from __future__ import annotations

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

    Any window length T >= 1. [..., T, 2] -> [..., F] (last GRU state).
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

    Args:
      past: [B, T, 2] target past (normalised frame).
      nbr: [B, N, T, 2] neighbour pasts; nbr_mask: [B, N] bool.
    Returns:
      [B, F] the target node's interaction feature v.
    """
    feat_dim: int
    conv_channels: int = 16
    rounds: int = 1

    @nn.compact
    def __call__(self, past: jax.Array, nbr: jax.Array, nbr_mask: jax.Array) -> jax.Array:
        f = self.feat_dim
        nodes = jnp.concatenate([past[:, None], nbr], axis=1)               # [B, N+1, T, 2]
        mask = jnp.concatenate([jnp.ones_like(nbr_mask[:, :1]), nbr_mask], 1).astype(past.dtype)
        v = STEncoder(f, self.conv_channels, name="node_encoder")(nodes)    # [B, N+1, F]
        pos = nodes[:, :, -1]                                               # [B, N+1, 2]
        rel = pos[:, None, :, :] - pos[:, :, None, :]                       # [B, i, j, 2] p_j - p_i
        emb = nn.Dense(f, name="spatial_embedding")(rel)
        m_ij = mask[:, :, None] * mask[:, None, :]                          # [B, i, j]

        def pair(v):
            n = v.shape[1]
            vi = jnp.broadcast_to(v[:, :, None], (v.shape[0], n, n, f))
            vj = jnp.broadcast_to(v[:, None, :], (v.shape[0], n, n, f))
            return vi, vj

        def gather(e):                                                      # mean over senders j
            return (e * m_ij[..., None]).sum(2) / jnp.maximum(m_ij.sum(2), 1.0)[..., None]

        vi, vj = pair(v)
        e = MLP((2 * f,), f, name="edge_init")(jnp.concatenate([vi, vj, emb], -1))
        for k in range(self.rounds):
            v = MLP((2 * f,), f, name=f"node_{k}")(gather(e))
            vi, vj = pair(v)
            e = MLP((2 * f,), f, name=f"edge_{k}")(jnp.concatenate([vi, vj], -1))
        out = MLP((2 * f,), f, name="node_out")(gather(e))
        return out[:, 0]
