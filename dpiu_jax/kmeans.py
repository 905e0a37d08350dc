"""Weighted k-means for 2-D points (eq. 15-17, method-notes A8-A9).

Everything is pure `jax.numpy` with static shapes: padding is expressed through zero
weights, the number of clusters and of Lloyd iterations are static, and the PRNG key is
explicit, so the functions jit once per shape and vmap over a leading batch axis.

Conventions shared by `kmeans_init` and `kmeans`:
  * weights must be >= 0; a point with weight 0 is *ignored* (it is never chosen as an
    initial centre unless every weight is 0, and it contributes nothing to any centre or
    mass). This is how padded entries are masked.
  * if every weight is 0 the points are treated as uniformly weighted for the
    initialisation only; the returned masses are then all 0.
  * an empty cluster (no positive-weight point assigned) keeps its previous centre.
"""
from __future__ import annotations

import functools

import jax
import jax.numpy as jnp


def nearest(points: jax.Array, centers: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Nearest centre of every point: ``argmin_c |x - c|^2`` (first index on ties; a NaN
    distance counts as the minimum) and that squared distance.

    A running minimum over the C centres (C static, unrolled): C fused element-wise passes
    over [N] instead of an [C, N] distance tile and its reductions. The distances are the
    floats ``dx * dx + dy * dy`` of an explicit difference.

    Args:
      points: [N, 2]; centers: [C, 2].
    Returns:
      assignment [N] int32, squared distance to it [N].
    """
    px, py = points[:, 0], points[:, 1]
    best = a = None
    for c in range(centers.shape[0]):
        dx, dy = px - centers[c, 0], py - centers[c, 1]
        d2 = dx * dx + dy * dy
        if best is None:
            best, a = d2, jnp.zeros(px.shape, jnp.int32)
            continue
        take = ~jnp.isnan(best) & (jnp.isnan(d2) | (d2 < best))
        best, a = jnp.where(take, d2, best), jnp.where(take, jnp.int32(c), a)
    return a, best


def cluster_sums(assignment: jax.Array, values: jax.Array, num_clusters: int) -> jax.Array:
    """Per-cluster sums of per-point rows, one scatter-add (O(N), not an [C, N] one-hot):
    [N] int32, [N, F] -> [C, F]."""
    return jnp.zeros((num_clusters, values.shape[-1]), values.dtype).at[assignment].add(values)


def _sample_index(u: jax.Array, probs: jax.Array) -> jax.Array:
    """Inverse-CDF draw of one index with probability proportional to `probs` ([N], >= 0,
    not all 0) from a uniform `u` in [0, 1). Entries with probability 0 are never drawn
    (the first index whose cumulative sum exceeds ``u * total`` has a positive mass)."""
    cdf = jnp.cumsum(probs)
    idx = jnp.sum(cdf <= u * cdf[-1])
    pos = jnp.arange(probs.shape[0], dtype=jnp.int32)
    last_pos = jnp.max(jnp.where(probs > 0, pos, -1))        # guard against rounding
    return jnp.minimum(idx, jnp.where(last_pos < 0, probs.shape[0] - 1, last_pos))


@functools.partial(jax.jit, static_argnames=("num_clusters",))
def kmeans_init(points: jax.Array, weights: jax.Array, key: jax.Array,
                num_clusters: int) -> jax.Array:
    """Weighted k-means++ initialisation.

    The first centre is drawn with probability proportional to the weights, every further
    centre with probability proportional to ``weight * D^2`` (D = distance to the nearest
    centre chosen so far). If all ``weight * D^2`` vanish (fewer distinct positive-weight
    points than clusters) the draw falls back to ``weight`` alone, so centres may repeat;
    if all weights vanish it falls back to uniform.

    Args:
      points: [N, 2] float.
      weights: [N] float, >= 0 (0 = padding, never chosen unless all are 0).
      key: PRNG key; the result is a deterministic function of it.
      num_clusters: C, static.

    Returns:
      centers: [C, 2], each one of the input points.
    """
    points = jax.lax.stop_gradient(jnp.asarray(points))
    weights = jax.lax.stop_gradient(jnp.asarray(weights, points.dtype))
    n = points.shape[0]
    base = jnp.where(jnp.any(weights > 0), weights, jnp.ones((n,), points.dtype))
    # One uniform per centre, drawn up front (cheap to compile; no PRNG inside the loop).
    u = jax.random.uniform(key, (num_clusters,), points.dtype)
    px, py = points[:, 0], points[:, 1]
    sq_dist = lambda i: (px - px[i]) ** 2 + (py - py[i]) ** 2

    first = _sample_index(u[0], base)
    centers = jnp.zeros((num_clusters, 2), points.dtype).at[0].set(points[first])
    min_d2 = sq_dist(first)

    def body(c, carry):
        centers, min_d2 = carry
        prob = base * min_d2
        prob = jnp.where(jnp.any(prob > 0), prob, base)
        idx = _sample_index(u[c], prob)
        centers = centers.at[c].set(points[idx])
        min_d2 = jnp.minimum(min_d2, sq_dist(idx))
        return centers, min_d2

    centers, _ = jax.lax.fori_loop(1, num_clusters, body, (centers, min_d2))
    return centers


@functools.partial(jax.jit, static_argnames=("num_iters",))
def lloyd(points: jax.Array, weights: jax.Array, init_centers: jax.Array,
          num_iters: int) -> tuple[jax.Array, jax.Array, jax.Array]:
    """`num_iters` weighted Lloyd iterations from given centres.

    One iteration: assign every point to its nearest centre (ties -> lowest index), then
    move each centre to the weighted mean of its positive-weight points; a cluster with
    zero total weight keeps its previous centre. After the last iteration the points are
    assigned once more so that `assignment` and `mass` match the returned centres.

    Args:
      points: [N, 2]; weights: [N] (>= 0); init_centers: [C, 2]; num_iters: static.

    Returns:
      centers [C, 2], assignment [N] int32, mass [C] (sum of weights per cluster).
    """
    points = jnp.asarray(points)
    weights = jnp.asarray(weights, points.dtype)
    num_clusters = init_centers.shape[0]
    # The mass and the weighted coordinate sums of every cluster in one scatter-add.
    rows = jnp.stack([weights, weights * points[:, 0], weights * points[:, 1]], axis=-1)

    def body(_, centers):
        sums = cluster_sums(nearest(points, centers)[0], rows, num_clusters)    # [C, 3]
        mass = sums[:, 0]
        safe = jnp.where(mass > 0, mass, 1.0)
        return jnp.where(mass[:, None] > 0, sums[:, 1:] / safe[:, None], centers)

    centers = jax.lax.fori_loop(0, num_iters, body, jnp.asarray(init_centers, points.dtype))
    assignment = nearest(points, centers)[0]
    return centers, assignment, cluster_sums(assignment, weights[:, None], num_clusters)[:, 0]


@functools.partial(jax.jit, static_argnames=("num_clusters", "num_iters"))
def kmeans(points: jax.Array, weights: jax.Array, key: jax.Array, num_clusters: int,
           num_iters: int) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Weighted k-means: k-means++ init (`kmeans_init`) + `num_iters` Lloyd steps (`lloyd`).

    Used for eq. 15-16 (K_e - 1 clusters over the merged coarse intentions, weights = p)
    and eq. 17 (K_c^r clusters per scale). Points with weight 0 are ignored (padding);
    they still receive an `assignment` (their nearest centre) but add nothing to `mass`.
    Empty clusters keep their previous centre and get mass 0.

    Args:
      points: [N, 2] float.
      weights: [N] float >= 0.
      key: PRNG key (only the initialisation is random).
      num_clusters: C, static.
      num_iters: Lloyd iterations, static.

    Returns:
      centers: [C, 2]; assignment: [N] int32; mass: [C] = sum of the weights per cluster
      (eq. 16 when the weights are the inclinations p).
    """
    init = kmeans_init(points, weights, key, num_clusters)
    return lloyd(points, weights, init, num_iters)
