"""GRU conditional GAN for trajectory fulfilment (eq. 22-26, method-notes A11)."""
from __future__ import annotations

import flax.linen as nn
import jax
import jax.numpy as jnp

from dpiu_jax.nn.layers import GRU, MLP, Linear, gru_constant_input, gru_scan, mlp


class Generator(nn.Module):
    """f_traj = [f_past^full; F_d(y)] (eq. 22); h_0 = tanh(Dense([f_traj; z])); the GRU receives
    f_traj at every step (eq. 23, `gru_constant_input`); F_Gtraj maps each state to a 2-D offset
    (eq. 24) around the straight line to the intention. The last point IS the intention.

    Args:
      f_past: [..., past_dim]; intention: [..., 2]; z: [..., noise_dim].
    Returns:
      [..., T_pred, 2] trajectory relative to the last observed point.
    """
    t_pred: int
    past_dim: int
    noise_dim: int
    hidden: int = 64
    dest_embed: int = 16

    def setup(self):
        c = self.past_dim + self.dest_embed
        self.dest_encoder = MLP(2, (8,), self.dest_embed)
        self.start = Linear(c + self.noise_dim, self.hidden, name="init")
        self.gru = GRU(c, self.hidden, name="GRUCell_0")
        self.out = Linear(self.hidden, 2)

    def __call__(self, f_past, intention, z):
        lead = f_past.shape[:-1]
        f_traj = jnp.concatenate([f_past, self.dest_encoder(intention)], -1)
        f_traj = f_traj.reshape((-1, f_traj.shape[-1]))
        zz = z.reshape((-1, z.shape[-1]))
        h0 = jnp.tanh(self.start(jnp.concatenate([f_traj, zz], -1)))
        states = gru_constant_input(self.gru.weights(), f_traj, h0, self.t_pred - 1)  # [M, T-1, H]
        offsets = self.out(states)
        y = intention.reshape((-1, 2))
        frac = jnp.arange(1, self.t_pred, dtype=y.dtype) / self.t_pred
        traj = frac[None, :, None] * y[:, None] + offsets
        traj = jnp.concatenate([traj, y[:, None]], 1)
        return traj.reshape(lead + (self.t_pred, 2))


class Discriminator(nn.Module):
    """GRU over Z = [X; Y] (relative coordinates, [B, T_obs + T_pred, 2]) -> MLP -> logit [B].

    `score_continuations(past, futs)`: the logits of [X; Y_c] for C continuations Y_c of the
    same pasts X: the GRU runs over the shared past once and from its state over each
    continuation (a GRU is sequential, so this is the same computation as over each whole
    sequence). past [B, T_obs, 2], futs [C, B, T_pred, 2] -> [C, B].
    """
    hidden: int = 64

    def setup(self):
        self.embed = Linear(2, 32, name="Dense_0")
        self.gru = GRU(32, self.hidden, name="GRUCell_0")
        self.head = MLP(self.hidden, (self.hidden,), 1, name="MLP_0")

    def __call__(self, traj):
        return self.head(self.gru(jax.nn.relu(self.embed(traj))))[..., 0]

    def score_continuations(self, past, futs):
        e, g = self.embed.weights(), self.gru.weights()
        emb = lambda x: jax.nn.relu(x @ e.w + e.b)
        carry = gru_scan(g, emb(past))                                       # [B, H]
        c, b = futs.shape[:2]
        carry = gru_scan(g, emb(futs.reshape((c * b,) + futs.shape[2:])), jnp.tile(carry, (c, 1)))
        return mlp(self.head.weights(), carry)[..., 0].reshape(c, b)
