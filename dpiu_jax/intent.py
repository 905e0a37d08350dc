"""Goal-intention chain of DPIU, eq. 12-21 (method-notes A6-A10 and §7.3).

The coarse intentions (eq. 10-11: decode the top-L_r retrieved memory items) are produced
by the model; this module turns them into K_p final intentions with probabilities:

  dropout (A6) -> multiscale merge F_sum (eq. 12, A7) -> inclination softmax (eq. 13)
  -> soft-argmax point (eq. 14, A8) + p-weighted k-means to K_e - 1 clusters (eq. 15-16)
  -> per-scale k-means prior + spatial KDE (eq. 17-20, A9) -> tempered product (eq. 21,
  A10) -> top-K_p (by probability, or for coverage), renormalised.

Every step is pure `jax.numpy` with static shapes; the single-agent function is vmapped
over the batch. The `IntentConfig` is a static (hashable) argument.
"""
from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp

from dpiu_jax.config import IntentConfig
from dpiu_jax.kde import gaussian_kde, log_gaussian_kde, masked_softmax, soft_argmax
from dpiu_jax.kmeans import kmeans, kmeans_init
from dpiu_jax.memory import filter_redundant, retrieve
from dpiu_jax.selection import greedy_cover, select_centers

__all__ = [
    "kmeans", "gaussian_kde", "soft_argmax", "filter_redundant", "retrieve",
    "predict_intentions", "kmeans_init", "log_gaussian_kde", "masked_softmax",
    "merge_coarse", "num_kept", "inclination",
]


def _safe_log(p: jax.Array) -> jax.Array:
    pos = p > 0
    return jnp.where(pos, jnp.log(jnp.where(pos, p, 1.0)), -jnp.inf)


def num_kept(num_retrieved: int, cfg: IntentConfig) -> int:
    """Coarse intentions kept per scale by the dropout of A6: floor(keep_frac * L_r) (at
    least 1) when `cfg.use_dropout`, else L_r."""
    if not cfg.use_dropout:
        return num_retrieved
    return max(1, min(num_retrieved, int(math.floor(cfg.keep_frac * num_retrieved + 1e-9))))


def _dropout(y: jax.Array, s: jax.Array, cfg: IntentConfig):
    """A6 for one scale: keep the top-n by score. [L, 2], [L] -> [n, 2], [n], valid [n]."""
    n = num_kept(s.shape[0], cfg)
    valid_all = jnp.isfinite(s)
    top_s, idx = jax.lax.top_k(jnp.where(valid_all, s, -jnp.inf), n)
    return y[idx], jnp.where(jnp.isfinite(top_s), top_s, 0.0), jnp.isfinite(top_s)


def merge_coarse(y: jax.Array, s: jax.Array, valid: jax.Array):
    """F_sum of eq. 12 (A7) on concatenated items: items of identical coordinates are merged
    into their first (lowest-index) occurrence, whose score becomes the sum of the group's
    scores; the other members are masked. Identity is an equivalence relation, so the result
    is independent of the item order up to which copy represents a group. Cost: one stable
    sort, O(N log N) (see `_first_duplicate`).

    Args:
      y: [N, 2]; s: [N]; valid: [N] bool.

    Returns:
      scores [N] (summed on representatives, 0 elsewhere), valid [N] bool (representatives).
    """
    n = y.shape[0]
    order = jnp.arange(n, dtype=jnp.int32)
    contrib = jnp.where(valid, s, 0.0)
    rep_of = _first_duplicate(y, valid)
    is_rep = valid & (rep_of == order)
    summed = jnp.zeros((n,), s.dtype).at[rep_of].add(contrib)
    return jnp.where(is_rep, summed, 0.0), is_rep


def _first_duplicate(y: jax.Array, valid: jax.Array) -> jax.Array:
    """For every item the lowest index of a valid item with identical coordinates, found by
    one stable O(N log N) sort instead of an [N, N] comparison. [N, 2], [N] -> [N] int32.

    Matches ``argmax((d2 == 0) & valid_i & valid_j, axis=1)`` exactly: items that are
    invalid or have a non-finite coordinate (whose d2 is NaN, never 0) map to 0."""
    n = y.shape[0]
    order = jnp.arange(n, dtype=jnp.int32)
    ok = valid & jnp.all(jnp.isfinite(y), axis=-1)
    x0 = jnp.where(ok, y[:, 0], jnp.inf)          # non-ok items sort last, apart from ok ones
    x1 = jnp.where(ok, y[:, 1], jnp.inf)
    # Stable lexicographic sort by (x, y): each run of equal coordinates starts with its
    # lowest original index (the sort treats -0.0 == 0.0, as the distance test does).
    xs, ys, idx = jax.lax.sort((x0, x1, order), num_keys=2, is_stable=True)
    new_run = jnp.concatenate([jnp.ones((1,), bool),
                               (xs[1:] != xs[:-1]) | (ys[1:] != ys[:-1])])
    start = jax.lax.cummax(jnp.where(new_run, order, 0))                 # run start position
    rep_sorted = idx[start]
    rep_of = jnp.zeros((n,), jnp.int32).at[idx].set(rep_sorted, unique_indices=True)
    return jnp.where(ok, rep_of, 0)


def _inclination(coarse, scores, cfg: IntentConfig):
    """Dropout (A6), the multiscale concat and merge (eq. 12) and the inclination softmax
    (eq. 13) for one agent. coarse / scores: tuples of [L_r, 2] / [L_r] ->
    (y_all [N, 2], s_all [N] (scaled scores), v_all [N] (kept items), s_m [N] (merged
    scores), v_m [N] (merge representatives), p [N] (eq. 13, 0 off v_m), seg (N_r per scale))."""
    n_scales = len(coarse) if cfg.use_multiscale else 1
    ys, ss, vs, seg = [], [], [], []
    for r in range(n_scales):
        y, s, v = _dropout(coarse[r], scores[r], cfg)
        s = s * cfg.omega[r]
        ys.append(y), ss.append(s), vs.append(v), seg.append(y.shape[0])
    y_all, s_all, v_all = jnp.concatenate(ys), jnp.concatenate(ss), jnp.concatenate(vs)
    if not cfg.use_inclination:          # uniform inclination: scores play no part
        s_all = jnp.zeros_like(s_all)
    if cfg.temperature != 1.0:
        s_all = s_all / cfg.temperature
    s_m, v_m = merge_coarse(y_all, s_all, v_all)
    if cfg.use_inclination:
        p = masked_softmax(s_m, v_m)
    else:                                # uniform over the distinct (merged) items
        p = v_m / jnp.sum(v_m)
    return y_all, s_all, v_all, s_m, v_m, p, tuple(seg)


@functools.partial(jax.jit, static_argnames=("cfg",))
def inclination(coarse, scores, cfg: IntentConfig):
    """The candidates the chain clusters and their inclination p (eq. 12-13), for a batch.

    Args: coarse / scores as in `predict_intentions` (tuples of [B, L_r, 2] / [B, L_r]).
    Returns: points [B, N, 2] (N = the kept items of the used scales, concatenated),
      p [B, N] (sums to 1; 0 on items dropped or merged into another), valid [B, N] bool
      (the items that carry weight: `p`'s support, for a uniform comparison).
    """
    coarse, scores = tuple(coarse), tuple(scores)
    fn = lambda c, s: _inclination(c, s, cfg)[:6]
    y_all, _, _, _, v_m, p = jax.vmap(fn)(coarse, scores)
    return y_all, p, v_m


def _predict_one(coarse, scores, key, cfg: IntentConfig, num_out: int):
    """Single agent. coarse: tuple of [L_r, 2]; scores: tuple of [L_r] -> ([K_p, 2], [K_p])."""
    n_scales = len(coarse) if cfg.use_multiscale else 1
    k_e = cfg.num_intentions
    keys = jax.random.split(key, 1 + n_scales)
    # A6 dropout, eq. 12 concat (scores x omega^r) and merge, eq. 13.
    y_all, s_all, v_all, s_m, v_m, p, seg = _inclination(coarse, scores, cfg)

    # Eq. 14 spatial soft-argmax point and its probability (A8).
    w = masked_softmax(cfg.beta * s_m, v_m) if cfg.use_inclination else p
    y_max = w @ y_all
    p_max = jnp.sum(w * p)

    # Eq. 15-16: p-weighted k-means to K_e - 1 clusters, masses = summed inclinations.
    if cfg.selection == "kmeans" and cfg.selection_restarts == 1:
        centers, _, mass = kmeans(y_all, p, keys[0], k_e - 1, cfg.kmeans_iters)
    else:
        centers, mass = select_centers(y_all, p, keys[0], k_e - 1, cfg.kmeans_iters,
                                       cfg.selection, cfg.selection_restarts)
    y_int = jnp.concatenate([y_max[None], centers], axis=0)                # [K_e, 2]
    log_p_int = _safe_log(jnp.concatenate([p_max[None], mass]))

    if cfg.use_prior:
        # Per-item inclination for the per-scale clustering: softmax over the concatenated
        # (pre-merge) items, so coincident items of different scales each keep their share.
        if cfg.use_inclination:
            p_item = masked_softmax(s_all, v_all)
        else:
            p_item = v_all / jnp.sum(v_all)
        c_list, m_list = [], []
        off = 0
        for r in range(n_scales):
            sl = slice(off, off + seg[r])
            off += seg[r]
            c_r, _, m_r = kmeans(y_all[sl], p_item[sl], keys[1 + r], cfg.num_clusters[r],
                                 cfg.kmeans_iters)                           # eq. 17
            m_r = m_r * cfg.omega[r]                                         # eq. 18
            c_list.append(c_r), m_list.append(m_r)
        log_pri = log_gaussian_kde(y_int, jnp.concatenate(c_list),            # A9
                                   jnp.concatenate(m_list), cfg.kde_bandwidth)
        logit = cfg.zeta * log_p_int + cfg.eta * log_pri                     # A10
    else:
        logit = log_p_int

    finite = jnp.isfinite(logit)
    p_final = masked_softmax(logit, finite)
    rank = p_final
    if num_out <= cfg.cover_rank_k and num_out < k_e:    # the K_p that cover p best, by p
        chosen = greedy_cover(y_all, p, y_int, finite, num_out)
        rank = jnp.full_like(p_final, -1.0).at[chosen].set(p_final[chosen])
    _, idx = jax.lax.top_k(rank, num_out)
    top_p = p_final[idx]
    return y_int[idx], top_p / jnp.sum(top_p)


@functools.partial(jax.jit, static_argnames=("cfg", "num_out"))
def predict_intentions(coarse, scores, key: jax.Array, cfg: IntentConfig, num_out: int):
    """Eq. 12-21 for a batch of agents.

    Args:
      coarse: tuple over scales r of [B, L_r, 2] coarse intentions (eq. 11), in the common
        (shared rotation / scale) frame. Only the first scale is used when
        ``cfg.use_multiscale`` is False.
      scores: tuple of [B, L_r] addresser similarity scores (eq. 10; order irrelevant,
        best-first expected). Non-finite scores (e.g. -inf from `retrieve` padding) mark
        missing items; each agent needs at least one finite score in the used scales.
      key: PRNG key; split per agent and per use (one k-means init each).
      cfg: IntentConfig (static); uses keep_frac/use_dropout (A6), omega (eq. 12, 18),
        use_inclination and temperature (eq. 13), beta (eq. 14), num_intentions = K_e,
        kmeans_iters, selection and selection_restarts (eq. 15-16), use_prior,
        num_clusters, kde_bandwidth (eq. 17-20, A9), zeta, eta (eq. 21, A10) and
        cover_rank_k (the K_p kept).
      num_out: K_p <= K_e, static.

    Returns:
      intentions: [B, K_p, 2]; probs: [B, K_p], summing to 1, sorted descending. The
      probability of each intention is p_final of eq. 21 (tempered, A10) renormalised over
      the K_p kept: ``p_final ∝ p_int^zeta * p_pri^eta``, or p_int when ``use_prior`` is
      False. p_int = [p_max (eq. 14); cluster masses (eq. 16)].
    """
    coarse, scores = tuple(coarse), tuple(scores)
    if len(coarse) != len(scores) or not coarse:
        raise ValueError("coarse and scores must be equally long, non-empty tuples")
    n_scales = len(coarse) if cfg.use_multiscale else 1
    if len(cfg.omega) < n_scales or (cfg.use_prior and len(cfg.num_clusters) < n_scales):
        raise ValueError("cfg.omega / cfg.num_clusters have fewer entries than scales")
    if not 1 <= num_out <= cfg.num_intentions or cfg.num_intentions < 2:
        raise ValueError("need 1 <= num_out <= num_intentions and num_intentions >= 2")
    b = coarse[0].shape[0]
    keys = jax.random.split(key, b)
    fn = lambda c, s, k: _predict_one(c, s, k, cfg, num_out)
    return jax.vmap(fn)(coarse, scores, keys)
