"""Spatial kernel density and soft-argmax (eq. 14, eq. 17-20; method-notes A8-A9).

Pure `jax.numpy`, differentiable, jit- and vmap-friendly. Padding is expressed with zero
weights (KDE) or with a boolean mask (soft-argmax).
"""
from __future__ import annotations

import math
from typing import Optional

import jax
import jax.numpy as jnp


def _sq_dists(a: jax.Array, b: jax.Array) -> jax.Array:
    diff = a[:, None, :] - b[None, :, :]
    return jnp.sum(diff * diff, axis=-1)


def gaussian_kde(query: jax.Array, centers: jax.Array, weights: jax.Array,
                 bandwidth: float | jax.Array) -> jax.Array:
    """Weighted mixture of isotropic 2-D Gaussians (the spatial reading of eq. 19-20, A9).

    ``p(y) = sum_l w_l N(y; c_l, h^2 I) / sum_l w_l`` with ``h = bandwidth`` (the std), so it
    integrates to 1 over the plane. Weights must be >= 0 with a positive sum; weight-0
    kernels are padding and contribute nothing.

    Args:
      query: [Q, 2] evaluation points.
      centers: [L, 2] kernel centres.
      weights: [L] kernel weights (normalised internally to sum 1).
      bandwidth: scalar h > 0 (data units).

    Returns:
      density: [Q]. Differentiable in query, centers, weights and bandwidth.
    """
    h2 = jnp.asarray(bandwidth, query.dtype) ** 2
    w = weights / jnp.sum(weights)
    k = jnp.exp(-0.5 * _sq_dists(query, centers) / h2) / (2.0 * math.pi * h2)  # [Q, L]
    return k @ w


def log_gaussian_kde(query: jax.Array, centers: jax.Array, weights: jax.Array,
                     bandwidth: float | jax.Array) -> jax.Array:
    """``log(gaussian_kde(...))`` computed stably in log space (no underflow far from all
    kernels). Same arguments as `gaussian_kde`; returns [Q]. Weight-0 kernels are ignored
    exactly (also in the gradient)."""
    h2 = jnp.asarray(bandwidth, query.dtype) ** 2
    pos = weights > 0
    logw = jnp.where(pos, jnp.log(jnp.where(pos, weights, 1.0)), -jnp.inf)
    logw = logw - jnp.log(jnp.sum(weights))
    a = -0.5 * _sq_dists(query, centers) / h2 + logw[None, :]               # [Q, L]
    a = jnp.where(pos[None, :], a, -jnp.inf)
    m = jax.lax.stop_gradient(jnp.max(a, axis=1, keepdims=True))
    m = jnp.where(jnp.isfinite(m), m, 0.0)
    s = jnp.sum(jnp.where(pos[None, :], jnp.exp(jnp.where(pos[None, :], a, 0.0) - m), 0.0),
                axis=1)
    return jnp.log(s) + m[:, 0] - jnp.log(2.0 * math.pi * h2)


def masked_softmax(logits: jax.Array, mask: Optional[jax.Array] = None) -> jax.Array:
    """Softmax over the last axis restricted to `mask` (masked entries get exactly 0 and no
    gradient). At least one entry per row must be unmasked. [..., N] -> [..., N]."""
    if mask is None:
        return jax.nn.softmax(logits, axis=-1)
    x = jnp.where(mask, logits, 0.0)
    m = jax.lax.stop_gradient(jnp.max(jnp.where(mask, x, -jnp.inf), axis=-1, keepdims=True))
    e = jnp.where(mask, jnp.exp(x - m), 0.0)
    return e / jnp.sum(e, axis=-1, keepdims=True)


def soft_argmax(points: jax.Array, scores: jax.Array, beta: float | jax.Array,
                mask: Optional[jax.Array] = None) -> jax.Array:
    """Spatial soft-argmax (eq. 14, spatial reading A8, as Y-Net's SoftArgmax2D).

    ``y = sum_i softmax(beta * scores)_i * points_i`` over the unmasked items: beta -> inf
    gives the arg-max point, beta = 0 the plain mean of the unmasked points.

    Args:
      points: [N, 2].
      scores: [N] (finite; mask padding with `mask`, not with -inf).
      beta: temperature (scalar).
      mask: optional [N] bool, True = real item (at least one must be True).

    Returns:
      [2]. Differentiable in points, scores and beta.
    """
    w = masked_softmax(beta * scores, mask)
    return w @ points
