"""Best-of-K displacement metrics (method-notes §4, A12) and the Table IV decline rates (§7.4).

Shapes: pred [B, K, T, 2] (the K predictions of each agent, sorted by probability when a
top-k is taken), gt [B, T, 2], mask [B] bool (True = real agent). All array functions are
pure `jax.numpy`, written for one agent and vmapped over B, and jittable.

Two protocols:
  * ETH-UCY (MemoNet): `min_ade` and `min_fde`, each with its own argmin over K.
  * SDD (PECNet / Y-Net / MemoNet): `ade_at_min_fde`, the ADE of the FDE-best prediction.
"""
from __future__ import annotations

import functools
from typing import Optional, Sequence

import jax
import jax.numpy as jnp

from dpiu_jax.kde import log_gaussian_kde


def _disp_one(pred: jax.Array, gt: jax.Array) -> jax.Array:
    return jnp.linalg.norm(pred - gt[None], axis=-1)                       # [K, T]


@jax.jit
def displacement(pred: jax.Array, gt: jax.Array) -> jax.Array:
    """L2 error of every prediction at every step. [B, K, T, 2], [B, T, 2] -> [B, K, T]."""
    return jax.vmap(_disp_one)(pred, gt)


@jax.jit
def min_ade(pred: jax.Array, gt: jax.Array) -> jax.Array:
    """min over K of the mean-over-T displacement. -> [B]."""
    return jnp.min(jnp.mean(displacement(pred, gt), axis=-1), axis=-1)


@jax.jit
def min_fde(pred: jax.Array, gt: jax.Array) -> jax.Array:
    """min over K of the final-step displacement. -> [B]."""
    return jnp.min(displacement(pred, gt)[..., -1], axis=-1)


@jax.jit
def ade_at_min_fde(pred: jax.Array, gt: jax.Array) -> jax.Array:
    """ADE of the prediction with the smallest FDE (SDD convention; ties -> lowest k). -> [B]."""
    d = displacement(pred, gt)
    best = jnp.argmin(d[..., -1], axis=-1)                                  # [B]
    ade = jnp.mean(d, axis=-1)                                              # [B, K]
    return jnp.take_along_axis(ade, best[:, None], axis=1)[:, 0]


@jax.jit
def accel_error_at_min_fde(pred: jax.Array, gt: jax.Array) -> jax.Array:
    """Smoothness against the truth: the mean over steps of |a_pred - a_true|, a = the second
    difference of the future positions, for the prediction with the smallest FDE (ties ->
    lowest k), in units per step^2. [B, K, T, 2], [B, T, 2] (T >= 3) -> [B]."""
    best = jnp.argmin(displacement(pred, gt)[..., -1], axis=-1)             # [B]
    p = jnp.take_along_axis(pred, best[:, None, None, None], axis=1)[:, 0]  # [B, T, 2]
    acc = lambda x: x[:, 2:] - 2 * x[:, 1:-1] + x[:, :-2]
    return jnp.mean(jnp.linalg.norm(acc(p) - acc(gt), axis=-1), axis=-1)


@jax.jit
def miss_rate(pred: jax.Array, gt: jax.Array, threshold: float | jax.Array) -> jax.Array:
    """1.0 where min FDE > threshold, else 0.0. -> [B] float32."""
    return (min_fde(pred, gt) > threshold).astype(jnp.float32)


@jax.jit
def endpoint_nll(points: jax.Array, weights: jax.Array, truth: jax.Array,
                 bandwidth: float | jax.Array) -> jax.Array:
    """Calibration of the candidates' weights: the negative log-likelihood of the true
    endpoint under the mixture of isotropic Gaussians (std `bandwidth`) centred at the
    candidates, ``-log sum_i w_i N(truth; points_i, h^2 I)``, in nats.

    points [B, N, 2], weights [B, N] (>= 0; normalised per agent; 0 = padding),
    truth [B, 2], bandwidth scalar -> [B]. Uniform weights over the same support give the
    baseline that an informative inclination (eq. 13) must beat."""
    one = lambda c, w, y: log_gaussian_kde(y[None], c, w, bandwidth)[0]
    return -jax.vmap(one)(points, weights, truth)


def expected_min_distance(points: jax.Array, weights: jax.Array, truth: jax.Array,
                          k: int) -> jax.Array:
    """Coverage of the candidates' weights: the expected distance from the truth to the
    nearest of k candidates drawn independently with probabilities `weights`. With the
    candidates sorted by their distance d_(1) <= d_(2) <= ... and F_j the weight of the j
    nearest, the nearest draw is the j-th with probability (1 - F_{j-1})^k - (1 - F_j)^k.
    Differentiable in the weights and the distances; unlike the likelihood, a weight piled
    on a few candidates is paid for by the agents whose truth lies elsewhere.

    points [B, N, 2], weights [B, N] (>= 0, summing to 1 per agent; 0 = padding),
    truth [B, 2], k static -> [B], in the points' units."""
    d = jnp.sqrt(jnp.sum((points - truth[:, None]) ** 2, -1) + 1e-12)      # [B, N]
    d = jnp.where(weights > 0, d, jnp.max(d, -1, keepdims=True))  # padding sorts last, no nan
    order = jnp.argsort(jax.lax.stop_gradient(d), axis=-1)
    ds = jnp.take_along_axis(d, order, -1)
    ws = jnp.take_along_axis(weights, order, -1)
    left = jnp.clip(1.0 - jnp.cumsum(ws, -1), 0.0, 1.0)                  # 1 - F_j
    left_before = jnp.concatenate([jnp.ones_like(left[:, :1]), left[:, :-1]], -1)
    return jnp.sum(ds * (left_before ** k - left ** k), -1)


@jax.jit
def nearest_candidate(points: jax.Array, valid: jax.Array, truth: jax.Array) -> jax.Array:
    """Oracle distance: the truth to its nearest valid candidate. [B, N, 2], [B, N], [B, 2]
    -> [B] (inf where an agent has no valid candidate)."""
    d = jnp.linalg.norm(points - truth[:, None], axis=-1)
    return jnp.min(jnp.where(valid, d, jnp.inf), axis=-1)


def masked_mean(values: jax.Array, mask: Optional[jax.Array] = None) -> jax.Array:
    """Mean of [B] values over mask [B] (all when None); 0 when the mask is empty."""
    if mask is None:
        return jnp.mean(values)
    m = mask.astype(values.dtype)
    return jnp.sum(values * m) / jnp.maximum(jnp.sum(m), 1.0)


@functools.partial(jax.jit, static_argnames=("ks",))
def summarize(pred: jax.Array, gt: jax.Array, mask: Optional[jax.Array] = None,
              ks: Sequence[int] = (20,)) -> dict:
    """Masked means of minADE, minFDE and ADE-at-minFDE using the first k predictions.

    Args:
      pred: [B, K, T, 2], sorted by probability; gt: [B, T, 2]; mask: [B] bool or None.
      ks: static tuple of k values (each <= K).

    Returns:
      dict with ``minADE_{k}``, ``minFDE_{k}``, ``ADE_at_minFDE_{k}`` (scalar arrays) per k.
    """
    out = {}
    for k in ks:
        if k > pred.shape[1]:
            raise ValueError(f"k={k} exceeds the {pred.shape[1]} predictions")
        p = pred[:, :k]
        out[f"minADE_{k}"] = masked_mean(min_ade(p, gt), mask)
        out[f"minFDE_{k}"] = masked_mean(min_fde(p, gt), mask)
        out[f"ADE_at_minFDE_{k}"] = masked_mean(ade_at_min_fde(p, gt), mask)
    return out


def decline_table(values: dict[int, float]) -> dict[int, float]:
    """Table IV's decline rates as the paper's numbers actually are (method-notes §7.4).

    For every K but the largest: ``100 * (value(K) / value(next larger K) - 1)`` percent,
    e.g. {20: 8.29, 14: 9.40, 8: 10.91, 2: 15.56} -> {14: 13.39..., 8: 16.06..., 2: 42.62...}
    (full precision; round for display). Plain Python floats.
    """
    ks = sorted(values, reverse=True)
    return {k: 100.0 * (float(values[k]) / float(values[prev]) - 1.0)
            for prev, k in zip(ks[:-1], ks[1:])}
