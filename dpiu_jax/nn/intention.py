"""Per-scale intention autoencoder: encoders E_1^r, E_2^r, future encoder and D_int^r
(eq. 2-8, method-notes §2.2, A2-A3)."""
from __future__ import annotations

from typing import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp

from dpiu_jax.nn.encoders import MLP, SocialEncoder, STEncoder


class IntentionNet(nn.Module):
    """One scale's intention model.

    - `encode(past, nbr, nbr_mask)`: f_past = [st; v], [B, T_r, 2] ... -> [B, 2F] (the memory key).
    - `encode_future(fut_tail)`: f_fut from the last two future points [B, 2, 2] -> [B, F]
      (the memory value).
    - `decode(key, value, past)`: D_int with MemoNet's two-stage residual decoding, leading
      dims broadcast: key [..., 2F], value [..., F], past [..., T_r, 2] ->
      (destination [..., 2], past reconstruction [..., T_r, 2]).
    - `__call__` = training forward (eq. 7-8): returns (dest, recon, key, value).
    """
    window: int
    feat_dim: int = 32
    conv_channels: int = 16
    mlp_hidden: Sequence[int] = (128, 128)
    social_rounds: int = 1
    two_stage: bool = True

    def setup(self):
        f, c, h, t = self.feat_dim, self.conv_channels, tuple(self.mlp_hidden), self.window
        self.past_encoder = STEncoder(f, c)
        self.social_encoder = SocialEncoder(f, c, self.social_rounds)
        self.future_encoder = STEncoder(f, c)
        self.dest_1 = MLP(h, 2)
        self.recon_1 = MLP(h, 2 * t)
        if self.two_stage:
            self.residual_encoder = STEncoder(f, c)
            self.dest_2 = MLP(h, 2)
            self.recon_2 = MLP(h, 2 * t)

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
        if self.two_stage:
            d = self.residual_encoder(past - recon)
            f_soc = key[..., self.feat_dim:]
            z2 = jnp.concatenate([d, f_soc, value], -1)
            dest = dest + self.dest_2(z2)
            recon = recon + self.recon_2(z2).reshape(recon.shape)
        return dest, recon

    def __call__(self, past, nbr, nbr_mask, fut_tail):
        key = self.encode(past, nbr, nbr_mask)
        value = self.encode_future(fut_tail)
        dest, recon = self.decode(key, value, past)
        return dest, recon, key, value
