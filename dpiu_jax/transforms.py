"""Pure coordinate transforms: relative frame, canonical rotation, speed scale.

`normalize` maps a world-coordinate `Batch` into the model's frame and returns the `Frame`
needed to map predictions back with `to_world`. Only `Batch.obs` and `Batch.nbr` enter the
model inputs; `Batch.fut` is transformed separately as the training target.
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from dpiu_jax.batch import Batch
from dpiu_jax.config import DataConfig


class Frame(NamedTuple):
    """Per-target normalisation, enough to invert it.

    Attributes:
      origin: [B, 2] last observed position (world units).
      rot: [B, 2, 2] rotation applied as `x @ rot` (identity when rotation is off).
      scale: [B] divisor of the coordinates (1 when scaling is off).
    """
    origin: jax.Array
    rot: jax.Array
    scale: jax.Array


class Inputs(NamedTuple):
    """Model inputs in the normalised frame (no future information).

    Attributes:
      past: [B, T_obs, 2] target past relative to its last observed point (past[:, -1] == 0).
      nbr: [B, N, T_obs, 2] neighbour pasts in the same frame.
      nbr_mask: [B, N] bool.
    """
    past: jax.Array
    nbr: jax.Array
    nbr_mask: jax.Array


def _rotation(past_rel: jax.Array) -> jax.Array:
    """[B, T, 2] -> [B, 2, 2]: maps the first observed point onto the +x axis."""
    d = past_rel[:, 0]
    theta = jnp.arctan2(d[:, 1], d[:, 0])
    c, s = jnp.cos(theta), jnp.sin(theta)
    # row-vector convention x @ R with R = [[c, -s], [s, c]] rotates by -theta.
    return jnp.stack([jnp.stack([c, -s], -1), jnp.stack([s, c], -1)], -2)


def _speed_scale(past_rel: jax.Array, nbr_rel: jax.Array, nbr_mask: jax.Array,
                 cfg: DataConfig) -> jax.Array:
    """Scene speed scale of method-notes §1.2: mean over the target and its neighbours of
    ||x_first - x_last|| / 3, then the config's rule. Returns [B]."""
    sc = cfg.scale
    b = past_rel.shape[0]
    if sc.kind == "none":
        return jnp.ones((b,), past_rel.dtype)
    if sc.kind == "constant":
        return jnp.full((b,), sc.value, past_rel.dtype)
    own = jnp.linalg.norm(past_rel[:, 0], axis=-1)                          # [B]
    nb = jnp.linalg.norm(nbr_rel[:, :, 0] - nbr_rel[:, :, -1], axis=-1)     # [B, N]
    m = nbr_mask.astype(past_rel.dtype)
    mean = (own + (nb * m).sum(-1)) / (1.0 + m.sum(-1)) / 3.0
    if sc.kind == "divide":
        s = mean / sc.value
    elif sc.kind == "minus":
        s = mean - sc.value
    else:
        raise ValueError(f"unknown scale kind {sc.kind!r}")
    return jnp.where(mean < sc.threshold, 1.0, s)


def normalize(batch: Batch, cfg: DataConfig) -> tuple[Inputs, Frame]:
    """World batch -> (model inputs, frame). Uses only `obs`, `nbr`, `nbr_mask`."""
    obs = jnp.asarray(batch.obs)
    origin = obs[:, -1]                                                     # [B, 2]
    past = obs - origin[:, None]
    nbr = (jnp.asarray(batch.nbr) - origin[:, None, None])
    mask = jnp.asarray(batch.nbr_mask)
    b = obs.shape[0]
    rot = _rotation(past) if cfg.rotate else jnp.broadcast_to(jnp.eye(2, dtype=obs.dtype), (b, 2, 2))
    past = jnp.einsum("btd,bde->bte", past, rot)
    nbr = jnp.einsum("bntd,bde->bnte", nbr, rot)
    scale = _speed_scale(past, nbr, mask, cfg)
    past = past / scale[:, None, None]
    nbr = nbr / scale[:, None, None, None] * mask[..., None, None]
    return Inputs(past, nbr, mask), Frame(origin, rot, scale)


def future_to_frame(fut: jax.Array, frame: Frame) -> jax.Array:
    """[B, T_pred, 2] world future -> normalised frame (the training target)."""
    rel = jnp.einsum("btd,bde->bte", fut - frame.origin[:, None], frame.rot)
    return rel / frame.scale[:, None, None]


def to_world(x: jax.Array, frame: Frame) -> jax.Array:
    """Normalised points [B, ..., 2] -> world coordinates (inverse of the normalisation)."""
    b = x.shape[0]
    flat = x.reshape(b, -1, 2) * frame.scale[:, None, None]
    flat = jnp.einsum("bpd,bed->bpe", flat, frame.rot)          # x @ rot^T undoes x @ rot
    return (flat + frame.origin[:, None]).reshape(x.shape)
