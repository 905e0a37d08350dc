"""GRU conditional GAN for trajectory fulfilment (eq. 22-26, method-notes A11)."""
from __future__ import annotations

import flax.linen as nn
import jax
import jax.numpy as jnp

from dpiu_jax.nn.encoders import MLP, mlp_tail


class Generator(nn.Module):
    """f_traj = [f_past^full; F_d(y)] (eq. 22); h_0 = tanh(Dense([f_traj; z])); the GRU receives
    f_traj at every step (eq. 23); F_Gtraj maps each state to a 2-D offset (eq. 24) around the
    straight line to the intention. The last point IS the intention.

    Args:
      f_past: [..., 2F]; intention: [..., 2]; z: [..., noise_dim].
    Returns:
      [..., T_pred, 2] trajectory relative to the last observed point.
    """
    t_pred: int
    hidden: int = 64
    dest_embed: int = 16

    @nn.compact
    def __call__(self, f_past, intention, z):
        lead = f_past.shape[:-1]
        f_traj = jnp.concatenate([f_past, MLP((8,), self.dest_embed, name="dest_encoder")(intention)], -1)
        f_traj = f_traj.reshape((-1, f_traj.shape[-1]))
        zz = z.reshape((-1, z.shape[-1]))
        h0 = jnp.tanh(nn.Dense(self.hidden, name="init")(jnp.concatenate([f_traj, zz], -1)))
        cell = nn.GRUCell(self.hidden)                  # parameters only: GRUCell_0 {ir .. hn}
        if self.is_initializing():
            cell(h0, f_traj)
        out = gru_constant_input(cell.variables["params"], f_traj, h0, self.t_pred - 1)  # [M, T-1, H]
        offsets = nn.Dense(2, name="out")(out)
        y = intention.reshape((-1, 2))
        frac = jnp.arange(1, self.t_pred, dtype=y.dtype) / self.t_pred
        traj = frac[None, :, None] * y[:, None] + offsets
        traj = jnp.concatenate([traj, y[:, None]], 1)
        return traj.reshape(lead + (self.t_pred, 2))


def gru_constant_input(p, x: jax.Array, h0: jax.Array, steps: int) -> jax.Array:
    """States of flax's `nn.RNN(nn.GRUCell(H))` fed the same input x [M, C] at each of `steps`
    steps from h0 [M, H], on the cell's parameters p {ir, iz, in, hr, hz, hn} -> [M, steps, H].
    The input projections (W_i x + b_i) are computed once instead of at every step; each step
    adds them in the cell's own order, so the states are the same floats (tested)."""
    xr = x @ p["ir"]["kernel"] + p["ir"]["bias"]
    xz = x @ p["iz"]["kernel"] + p["iz"]["bias"]
    xn = x @ p["in"]["kernel"] + p["in"]["bias"]

    def step(h, _):
        r = jax.nn.sigmoid(xr + h @ p["hr"]["kernel"])
        z = jax.nn.sigmoid(xz + h @ p["hz"]["kernel"])
        n = jnp.tanh(xn + r * (h @ p["hn"]["kernel"] + p["hn"]["bias"]))
        h = (1.0 - z) * n + z * h
        return h, h

    return jnp.swapaxes(jax.lax.scan(step, h0, None, length=steps)[1], 0, 1)


class Discriminator(nn.Module):
    """GRU over Z = [X; Y] (relative coordinates, [B, T_obs + T_pred, 2]) -> MLP -> logit [B]."""
    hidden: int = 64

    @nn.compact
    def __call__(self, traj):
        h = nn.relu(nn.Dense(32)(traj))
        carry, _ = nn.RNN(nn.GRUCell(self.hidden), return_carry=True)(h)
        return MLP((self.hidden,), 1)(carry)[..., 0]


def score_continuations(p, past, futs):
    """`Discriminator` logits of [X; Y_c] for C continuations Y_c of the same pasts X, on its
    parameters p: the GRU runs over the shared past once and from its state over each
    continuation (a GRU is sequential, so this is the same computation as over each whole
    sequence). past [B, T_obs, 2], futs [C, B, T_pred, 2] -> [C, B]."""
    emb = lambda x: jax.nn.relu(x @ p["Dense_0"]["kernel"] + p["Dense_0"]["bias"])
    rnn = nn.RNN(nn.GRUCell(p["GRUCell_0"]["hr"]["kernel"].shape[0]), return_carry=True)
    cell = {"params": {"cell": p["GRUCell_0"]}}
    carry, _ = rnn.apply(cell, emb(past))                                   # [B, H]
    c, b = futs.shape[:2]
    carry, _ = rnn.apply(cell, emb(futs.reshape((c * b,) + futs.shape[2:])),
                         initial_carry=jnp.tile(carry, (c, 1)))
    return mlp_tail(p["MLP_0"], carry, first=0)[..., 0].reshape(c, b)
