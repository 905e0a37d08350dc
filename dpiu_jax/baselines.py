"""Non-learned baselines, pure jnp."""
from __future__ import annotations

import jax
import jax.numpy as jnp


def constant_velocity(obs: jax.Array, t_pred: int, k: int = 1) -> jax.Array:
    """Extrapolate the last observed step: obs [B, T_obs, 2] -> [B, k, t_pred, 2] (k copies)."""
    v = obs[:, -1] - obs[:, -2]
    steps = jnp.arange(1, t_pred + 1, dtype=obs.dtype)
    pred = obs[:, -1, None] + steps[None, :, None] * v[:, None]
    return jnp.broadcast_to(pred[:, None], (obs.shape[0], k, t_pred, 2))
