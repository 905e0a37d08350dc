"""The social encoder of eq. 3-6 written literally, as the paper states it (every pair's features
concatenated, every round for every node): an independent reference for the package's
`SocialEncoder`, which evaluates the same equations on the same parameter tree in a cheaper
form (row-split first layers, the last round for the target only, packed rows)."""
from __future__ import annotations

import flax.linen as nn
import jax.numpy as jnp


class MLP(nn.Module):
    """flax Dense layers with ReLU between them (the parameter tree of the package's MLP)."""
    hidden: tuple
    out: int

    @nn.compact
    def __call__(self, x):
        for h in self.hidden:
            x = nn.relu(nn.Dense(h)(x))
        return nn.Dense(self.out)(x)


class STEncoder(nn.Module):
    """Conv -> ReLU -> GRU with flax's own layers, the last state (eq. 2)."""
    feat_dim: int
    conv_channels: int

    @nn.compact
    def __call__(self, x):
        lead, t = x.shape[:-2], x.shape[-2]
        h = nn.relu(nn.Conv(self.conv_channels, (3,), padding="SAME")(x.reshape((-1, t, 2))))
        carry, _ = nn.RNN(nn.GRUCell(self.feat_dim), return_carry=True)(h)
        return carry.reshape(lead + (self.feat_dim,))


class LiteralSocialEncoder(nn.Module):
    feat_dim: int
    conv_channels: int = 16
    rounds: int = 1

    @nn.compact
    def __call__(self, past, nbr, nbr_mask):
        f = self.feat_dim
        nodes = jnp.concatenate([past[:, None], nbr], axis=1)               # [B, N+1, T, 2]
        mask = jnp.concatenate([jnp.ones_like(nbr_mask[:, :1]), nbr_mask], 1).astype(past.dtype)
        v = STEncoder(f, self.conv_channels, name="node_encoder")(nodes)    # [B, N+1, F]
        pos = nodes[:, :, -1]
        rel = pos[:, None, :, :] - pos[:, :, None, :]                       # [B, i, j, 2] p_j - p_i
        emb = nn.Dense(f, name="spatial_embedding")(rel)
        m_ij = mask[:, :, None] * mask[:, None, :]                          # [B, i, j]

        def pair(v):
            n = v.shape[1]
            return (jnp.broadcast_to(v[:, :, None], (v.shape[0], n, n, f)),
                    jnp.broadcast_to(v[:, None, :], (v.shape[0], n, n, f)))

        def gather(e):                                                      # mean over senders j
            return (e * m_ij[..., None]).sum(2) / jnp.maximum(m_ij.sum(2), 1.0)[..., None]

        vi, vj = pair(v)
        e = MLP((2 * f,), f, name="edge_init")(jnp.concatenate([vi, vj, emb], -1))
        for k in range(self.rounds):
            v = MLP((2 * f,), f, name=f"node_{k}")(gather(e))
            vi, vj = pair(v)
            e = MLP((2 * f,), f, name=f"edge_{k}")(jnp.concatenate([vi, vj], -1))
        return MLP((2 * f,), f, name="node_out")(gather(e))[:, 0]
