"""Choosing the K_e - 1 intention centres of eq. 15-16 from the weighted coarse intentions.

minFDE_K is the distance from the truth to the nearest of K points, so under the candidates'
weights w (the inclinations p of eq. 13) a selection aims at the *expected nearest
distance* sum_i w_i min_j |x_i - c_j| (a weighted k-median objective), not at k-means'
squared distances. `select_centers` offers, all jittable with static shapes:

  * 'kmeans'    - the paper's weighted k-means (eq. 15-16), k-means++ init + Lloyd.
  * 'facility'  - greedy facility location over the candidates themselves: each centre is
                  the candidate that lowers the objective most, then k-medians steps
                  (Weiszfeld: each centre moves to the weighted geometric median of its points).

With `restarts` > 1 'kmeans' runs from that many k-means++ seeds and keeps the run of lowest
objective (squared distances); 'facility' is deterministic.
Every method returns (centers [C, 2], mass [C]) with mass = summed weights per cluster.
"""
from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from dpiu_jax.kmeans import cluster_sums, kmeans, nearest

METHODS = ("kmeans", "facility")
_EPS = 1e-6


def _dists(points: jax.Array, centers: jax.Array) -> jax.Array:
    """[N, 2], [C, 2] -> [C, N] Euclidean distances (smoothed by _EPS)."""
    d = points[None, :, :] - centers[:, None, :]
    return jnp.sqrt(jnp.sum(d * d, axis=-1) + _EPS ** 2)


def _nearest_dist(points: jax.Array, centers: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Nearest centre and the smoothed distance to it, sqrt(d^2 + _EPS^2) (the minimum of
    `_dists` over the centres). [N, 2], [C, 2] -> [N] int32, [N]."""
    a, d2 = nearest(points, centers)
    return a, jnp.sqrt(d2 + _EPS ** 2)


def objective(points: jax.Array, weights: jax.Array, centers: jax.Array,
              squared: bool = False) -> jax.Array:
    """sum_i w_i min_j |x_i - c_j| (or squared): [N, 2], [N], [C, 2] -> scalar."""
    d = _nearest_dist(points, centers)[1]
    return jnp.sum(weights * (d * d if squared else d))


@functools.partial(jax.jit, static_argnames=("num_iters",))
def weiszfeld(points: jax.Array, weights: jax.Array, init_centers: jax.Array,
              num_iters: int) -> tuple[jax.Array, jax.Array]:
    """`num_iters` weighted k-median steps: assign to the nearest centre, then one
    Weiszfeld update per cluster, c <- sum(w x / d) / sum(w / d) over its points (a cluster
    without weight keeps its centre). -> (centers [C, 2], mass [C]). The cluster sums are
    one scatter-add."""
    num_clusters = init_centers.shape[0]

    def body(_, c):
        a, d = _nearest_dist(points, c)
        r = weights / d
        sums = cluster_sums(a, jnp.stack([r, r * points[:, 0], r * points[:, 1]], -1),
                            num_clusters)                                   # [C, 3]
        tot = sums[:, 0]
        new = sums[:, 1:] / jnp.where(tot > 0, tot, 1.0)[:, None]
        return jnp.where(tot[:, None] > 0, new, c)

    c = jax.lax.fori_loop(0, num_iters, body, init_centers)
    a = nearest(points, c)[0]
    return c, cluster_sums(a, weights[:, None], num_clusters)[:, 0]


def greedy_cover(points: jax.Array, weights: jax.Array, sites: jax.Array, allowed: jax.Array,
                 k: int) -> jax.Array:
    """Greedy weighted k-median with the centres taken among `sites`: first the allowed site
    of lowest sum_i w_i |x_i - s|, then repeatedly the allowed, not yet chosen site that lowers
    sum_i w_i min_j |x_i - c_j| most. The order is nested: its first k' picks are the greedy
    choice for k' centres. points [N, 2], weights [N] >= 0, sites [S, 2], allowed [S] bool
    (at least k true), k static -> [k] int32 site indices in the order chosen."""
    d = _dists(points, sites)                                               # [S, N]
    cost0 = d @ weights                                                     # as a lone centre
    first = jnp.argmin(jnp.where(allowed, cost0, jnp.inf)).astype(jnp.int32)

    def body(c, carry):
        idx, cur, left = carry
        gain = jnp.maximum(cur[None, :] - d, 0.0) @ weights                # [S]
        j = jnp.argmax(jnp.where(left, gain, -1.0)).astype(jnp.int32)
        return idx.at[c].set(j), jnp.minimum(cur, d[j]), left.at[j].set(False)

    idx = jnp.zeros((k,), jnp.int32).at[0].set(first)
    idx, _, _ = jax.lax.fori_loop(1, k, body, (idx, d[first], allowed.at[first].set(False)))
    return idx


@functools.partial(jax.jit, static_argnames=("num_clusters",))
def greedy_facility(points: jax.Array, weights: jax.Array, num_clusters: int) -> jax.Array:
    """Greedy weighted k-median over the candidate points (`greedy_cover` with the points as
    the sites): each centre the candidate that lowers sum_i w_i min_j |x_i - c_j| most.
    Zero-weight points are never chosen. -> [C, 2]."""
    return points[greedy_cover(points, weights, points, weights > 0, num_clusters)]


@functools.partial(jax.jit, static_argnames=("method", "num_clusters", "num_iters", "restarts"))
def select_centers(points: jax.Array, weights: jax.Array, key: jax.Array, num_clusters: int,
                   num_iters: int, method: str = "kmeans", restarts: int = 1) -> tuple[jax.Array, jax.Array]:
    """Centres of eq. 15-16 by `method` (see the module docstring).

    Args:
      points: [N, 2]; weights: [N] >= 0 (0 = padding); key: PRNG key; num_clusters: C;
      num_iters: Lloyd / Weiszfeld steps; method: one of METHODS; restarts: seeds to try.
    Returns:
      centers [C, 2], mass [C].
    """
    if method not in METHODS:
        raise ValueError(f"unknown selection method {method!r}; expected one of {METHODS}")
    points = jax.lax.stop_gradient(points)
    weights = jax.lax.stop_gradient(jnp.asarray(weights, points.dtype))
    if method == "facility":
        return weiszfeld(points, weights, greedy_facility(points, weights, num_clusters),
                         num_iters)

    def one(k):
        c, _, m = kmeans(points, weights, k, num_clusters, num_iters)
        return c, m, objective(points, weights, c, squared=True)

    if restarts == 1:
        c, m, _ = one(key)
        return c, m
    cs, ms, obj = jax.vmap(one)(jax.random.split(key, restarts))
    best = jnp.argmin(obj)
    return cs[best], ms[best]


__all__ = ["METHODS", "objective", "weiszfeld", "greedy_cover", "greedy_facility",
           "select_centers"]
