"""Memory banks: redundancy filter (eq. 9), bank construction and chunked cosine retrieval
(the raw-cosine step before eq. 10; method-notes §4.1 and A4-A5).

`filter_redundant` and `retrieve` are pure `jax.numpy` with static shapes (jit- and
vmap-friendly); `build_bank` is host-side orchestration (NumPy), run once per bank.
"""
from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np


class Bank(NamedTuple):
    """A fixed-capacity memory bank of one scale (padded; `valid` marks real items).

    Attributes:
      keys: [M, Dk] past (+ social) features, the retrieval keys.
      values: [M, Dv] intention (future) features f_fut.
      starts: [M, 2] relative start positions used by the eq. 9 filter.
      dests: [M, 2] destinations used by the eq. 9 filter.
      valid: [M] bool, False for padding.
    """
    keys: jax.Array
    values: jax.Array
    starts: jax.Array
    dests: jax.Array
    valid: jax.Array


class ReadyBank(NamedTuple):
    """One scale's bank with its query-independent work done once (`model.prepare_banks`), for
    inference: unit_keys [M, 2F] (the keys divided by their norms, for the raw cosine),
    mem_side [M, D] (`Addresser.memory_side` of every item: the query-independent factor of
    the eq. 10 score), values [M, F], valid [M]."""
    unit_keys: jax.Array
    mem_side: jax.Array
    values: jax.Array
    valid: jax.Array


# ----------------------------------------------------------------------------- eq. 9


@functools.partial(jax.jit, static_argnames=("block_size", "chunk_size", "strict"))
def filter_redundant(starts: jax.Array, dests: jax.Array, theta_his: float | jax.Array,
                     theta_des: float | jax.Array, *, block_size: int = 256,
                     chunk_size: int = 2048, strict: bool = False) -> jax.Array:
    """Greedy redundancy filter of eq. 9, in data order.

    Item i is dropped iff some earlier *kept* item j has ``||start_i - start_j|| <= theta_his``
    **and** ``||dest_i - dest_j|| <= theta_des`` (Euclidean, compared as squared distances;
    ``<`` with ``strict=True``, as in MemoNet's code).

    Blocked scheme: the kept items are appended to a compact buffer. Each block of
    `block_size` items is first tested against the buffer with vectorised
    [block, chunk_size] checks (a `while_loop` over only the filled chunks), then resolved
    sequentially inside the block with one [block]-wide check per item, then its kept
    items are appended. Cost: O(M * kept) pair tests (M = 40k, all distinct: < 1 s on CPU).

    Args:
      starts: [M, 2]; dests: [M, 2]; theta_his, theta_des: scalars.
      block_size, chunk_size: static tile sizes (M need not be a multiple).
      strict: use ``<`` instead of ``<=``.

    Returns:
      keep: [M] bool.
    """
    m = starts.shape[0]
    dt = jnp.result_type(starts.dtype, jnp.float32)
    bs = max(1, min(block_size, m))
    cs = max(1, chunk_size)
    nb = -(-m // bs)
    pad = nb * bs - m
    # Coordinates as [2, M] rows (much faster tiles on CPU than a trailing size-2 axis).
    # Padding items sit at +inf: never close to anything, and processed last anyway.
    s = jnp.pad(jnp.asarray(starts, dt).T, ((0, 0), (0, pad)), constant_values=jnp.inf)
    d = jnp.pad(jnp.asarray(dests, dt).T, ((0, 0), (0, pad)), constant_values=jnp.inf)
    th2 = jnp.asarray(theta_his, dt) ** 2
    td2 = jnp.asarray(theta_des, dt) ** 2
    cmp = jnp.less if strict else jnp.less_equal
    cap = nb * bs + cs                       # buffer rounded up so every chunk slice fits

    def excess(sa, da, sb, db):              # [2, a], [2, a], [2, b], [2, b] -> [a, b]
        # max(ds - th2, dd - td2) <= 0  <=>  ds <= th2 and dd <= td2 (the sign of a float
        # difference is exact); a float min-reduction is ~5x faster on CPU than a bool any.
        ds = (sa[0][:, None] - sb[0][None]) ** 2 + (sa[1][:, None] - sb[1][None]) ** 2
        dd = (da[0][:, None] - db[0][None]) ** 2 + (da[1][:, None] - db[1][None]) ** 2
        return jnp.maximum(ds - th2, dd - td2)

    def close(sa, da, sb, db):
        return cmp(excess(sa, da, sb, db), 0.0)

    def block_body(b, carry):
        keep, buf_s, buf_d, n_kept = carry
        sb = jax.lax.dynamic_slice_in_dim(s, b * bs, bs, axis=1)
        db = jax.lax.dynamic_slice_in_dim(d, b * bs, bs, axis=1)

        def chunk_cond(c):
            return (c[0] * cs < n_kept) & ~jnp.all(c[1])

        def chunk_body(c):
            i, red = c
            ks = jax.lax.dynamic_slice_in_dim(buf_s, i * cs, cs, axis=1)
            kd = jax.lax.dynamic_slice_in_dim(buf_d, i * cs, cs, axis=1)
            return i + 1, red | cmp(jnp.min(excess(sb, db, ks, kd), axis=1), 0.0)

        _, prev_red = jax.lax.while_loop(chunk_cond, chunk_body,
                                         (jnp.int32(0), jnp.zeros((bs,), bool)))
        within = close(sb, db, sb, db)                                          # [bs, bs]

        def item_body(t, kb):
            return kb.at[t].set(~(prev_red[t] | jnp.any(within[t] & kb)))

        kb = jax.lax.fori_loop(0, bs, item_body, jnp.zeros((bs,), bool))
        pos = jnp.where(kb, n_kept + jnp.cumsum(kb) - 1, cap)                  # cap = drop
        buf_s = buf_s.at[:, pos].set(sb, mode="drop")
        buf_d = buf_d.at[:, pos].set(db, mode="drop")
        keep = jax.lax.dynamic_update_slice_in_dim(keep, kb, b * bs, axis=0)
        return keep, buf_s, buf_d, n_kept + jnp.sum(kb, dtype=jnp.int32)

    init = (jnp.zeros((nb * bs,), bool), jnp.full((2, cap), jnp.inf, dt),
            jnp.full((2, cap), jnp.inf, dt), jnp.int32(0))
    keep = jax.lax.fori_loop(0, nb, block_body, init)[0]
    return keep[:m]


# ----------------------------------------------------------------------------- banks


def bank_rows(starts, dests, theta_his: float, theta_des: float, capacity: int) -> np.ndarray:
    """The source rows `build_bank` keeps, in bank order: [n] int indices into its inputs
    (n <= capacity). Host-side."""
    keep = np.asarray(filter_redundant(jnp.asarray(np.asarray(starts), jnp.float32),
                                       jnp.asarray(np.asarray(dests), jnp.float32),
                                       theta_his, theta_des))
    idx = np.nonzero(keep)[0]
    n = idx.shape[0]
    if n > capacity:
        idx = idx[(np.arange(capacity) * n) // capacity]
    return idx


def build_bank(keys, values, starts, dests, theta_his: float, theta_des: float,
               capacity: int) -> Bank:
    """Filter with eq. 9 (`filter_redundant`, data order), then, if more than `capacity`
    items survive, keep the deterministic even subsample ``floor(i * n / capacity)``,
    i = 0..capacity-1, of the survivors (in order); finally pad to exactly `capacity`
    rows with zeros and ``valid=False``. Host-side (not jitted); dtypes are kept.

    Args:
      keys: [M, Dk]; values: [M, Dv]; starts: [M, 2]; dests: [M, 2].
      theta_his, theta_des: eq. 9 thresholds; capacity: bank size.

    Returns:
      Bank with leading dimension `capacity` (jax arrays).
    """
    idx = bank_rows(starts, dests, theta_his, theta_des, capacity)
    return bank_from_rows(keys, values, starts, dests, idx, capacity)


def bank_from_rows(keys, values, starts, dests, idx: np.ndarray, capacity: int) -> Bank:
    """The bank of the source rows `idx` ([n] from `bank_rows`), padded to `capacity`."""
    n = idx.shape[0]

    def fit(x):
        x = np.asarray(x)
        out = np.zeros((capacity,) + x.shape[1:], x.dtype)
        out[:n] = x[idx]
        return jnp.asarray(out)

    valid = np.zeros((capacity,), bool)
    valid[:n] = True
    return Bank(fit(keys), fit(values), fit(starts), fit(dests), jnp.asarray(valid))


RETRIEVE_CHUNK = 8192


def trim(bank: Bank, multiple: int = RETRIEVE_CHUNK) -> Bank:
    """The bank without the padding chunks that hold no valid item, for inference (host-side).

    The valid items of a `build_bank` bank are a prefix, so dropping whole trailing chunks of
    `retrieve` (`multiple` rows) leaves every index and every score bit-identical: the kept
    chunks are the same matmuls of the same shapes. [M, ...] -> [m, ...], m = the smallest
    multiple of `multiple` that holds every valid item (M itself when M <= `multiple` or M is
    not a multiple of it)."""
    valid = np.asarray(bank.valid)
    n = int(valid.sum())
    m = valid.shape[0]
    if not valid[:n].all():
        raise ValueError("bank.valid is not a prefix; cannot trim the padding")
    if m <= multiple or m % multiple:
        return bank
    keep = max(1, -(-n // multiple)) * multiple
    return Bank(*(x[:keep] for x in bank))


def pad(bank: Bank, rows: int) -> Bank:
    """Inverse of `trim` (host-side): the bank padded with invalid zero rows to `rows` rows."""
    m = bank.valid.shape[0]
    if m > rows:
        raise ValueError(f"a bank of {m} rows does not fit {rows}")
    if m == rows:
        return bank
    return Bank(*(np.concatenate([np.asarray(x), np.zeros((rows - m,) + x.shape[1:], x.dtype)])
                  for x in bank))


def gather(bank: Bank, indices: jax.Array) -> Bank:
    """Rows of every field of `bank` at `indices` (any shape [...]; result fields have shape
    [..., D]). Negative indices (the "no item" marker of `retrieve`) give row 0 with
    ``valid=False``."""
    idx = jnp.asarray(indices)
    safe = jnp.maximum(idx, 0)
    take = lambda x: jnp.take(x, safe, axis=0)
    return Bank(take(bank.keys), take(bank.values), take(bank.starts), take(bank.dests),
                take(bank.valid) & (idx >= 0))


# ----------------------------------------------------------------------------- retrieval


def _normalize(x: jax.Array, eps: float = 1e-8) -> jax.Array:
    """Rows divided by max(norm, eps), float32 at least, with a finite gradient at a zero row
    (a bank's padding rows under a trained addresser)."""
    x = x.astype(jnp.result_type(x.dtype, jnp.float32))
    n2 = jnp.sum(x * x, axis=-1, keepdims=True)
    norm = jnp.where(n2 > 0, jnp.sqrt(jnp.where(n2 > 0, n2, 1.0)), 0.0)
    return x / jnp.maximum(norm, eps)


@jax.jit
def unit(keys: jax.Array) -> jax.Array:
    """Keys divided by their norms, as `retrieve` computes them: [M, D] -> [M, D] float32.
    Precompute once and pass ``unit_keys=True`` to `retrieve`."""
    return _normalize(keys)


@functools.partial(jax.jit, static_argnames=("k", "chunk_size", "unit_keys"))
def retrieve(queries: jax.Array, keys: jax.Array, valid: jax.Array, k: int, *,
             chunk_size: int = RETRIEVE_CHUNK, unit_keys: bool = False,
             groups: tuple[jax.Array, jax.Array] | None = None) -> tuple[jax.Array, jax.Array]:
    """Top-k cosine similarity of each query against a bank, computed in chunks over M.

    A `lax.scan` over `M // chunk_size` chunks (plus one static remainder chunk when
    `chunk_size` does not divide M; the bank is never copied or padded) carries a running
    top-k, so peak memory is ~``B * (chunk_size + k)`` scores plus one normalised chunk of
    keys (1M x 64 bank, 4096 queries, chunk 8192: well under 2 GB). The returned indices
    are derived from the top-k positions (no [B, k + chunk] index array is built). A bank
    of at most `chunk_size` items (and k <= M) takes a single matmul + top-k, no scan.

    Ties are broken towards the lower bank index. Invalid items are never returned: if
    fewer than k items are valid the tail is padded with ``score = -inf`` and
    ``index = -1`` (use ``indices >= 0`` as the mask; `gather` handles -1).

    Args:
      queries: [B, D]; keys: [M, D]; valid: [M] bool; k: static (k <= M not required).
      chunk_size: static chunk length.
      unit_keys: static; True when `keys` are already `unit(keys)` (skips normalising them).
      groups: optional (query_groups [B] or [B, G] int, key_groups [M] or [M, G] int): an
        item that shares a group with the query in any of the G columns is never returned
        (held-out retrieval for training: a bank row's groups name the track it was cut from
        and, optionally, its scene's time blocks; a query's the same of its own sample).

    Returns:
      scores: [B, k] float32 cosine similarities, best first; indices: [B, k] int32.
      Vmaps over extra leading axes of `queries` (and of the bank).
    """
    q = _normalize(queries)
    b, m = q.shape[0], keys.shape[0]
    cs = max(1, min(chunk_size, m))
    n_full, rem = m // cs, m % cs
    neg = jnp.array(-jnp.inf, q.dtype)

    if groups is not None:               # one column per grouping: [B, G], [M, G]
        qg, kg = (g.reshape(g.shape[0], -1) for g in groups)

    def chunk_sim(kc, vc, gc=None):
        sim = q @ (kc if unit_keys else _normalize(kc)).T                    # [B, c]
        ok = vc[None, :]
        if gc is not None:
            ok = ok & ~jnp.any(gc[None, :, :] == qg[:, None, :], axis=-1)
        return jnp.where(ok, sim, neg)

    if groups is None:
        kg = None

    def merge(carry, kc, vc, gc, start):
        best_s, best_i = carry
        all_s = jnp.concatenate([best_s, chunk_sim(kc, vc, gc)], axis=1)     # [B, k + c]
        top_s, pos = jax.lax.top_k(all_s, k)
        # Indices from the top-k positions (no [B, k + c] index array): the first k
        # positions are the running top-k, the rest are chunk rows.
        from_carry = jnp.take_along_axis(best_i, jnp.minimum(pos, k - 1), axis=1)
        top_i = jnp.where(pos < k, from_carry, start + (pos - k).astype(jnp.int32))
        return top_s, jnp.where(jnp.isfinite(top_s), top_i, -1)

    if n_full == 1 and rem == 0 and k <= m:  # the whole bank is one chunk: one top-k
        top_s, pos = jax.lax.top_k(chunk_sim(keys, valid, kg), k)
        return top_s, jnp.where(jnp.isfinite(top_s), pos.astype(jnp.int32), -1)

    carry = (jnp.full((b, k), neg), jnp.full((b, k), -1, jnp.int32))

    def step(carry, c):
        start = (c * cs).astype(jnp.int32)
        kc = jax.lax.dynamic_slice_in_dim(keys, start, cs)
        vc = jax.lax.dynamic_slice_in_dim(valid, start, cs)
        gc = None if kg is None else jax.lax.dynamic_slice_in_dim(kg, start, cs)
        return merge(carry, kc, vc, gc, start), None

    if n_full > 0:
        carry, _ = jax.lax.scan(step, carry, jnp.arange(n_full, dtype=jnp.int32))
    if rem > 0:
        start = n_full * cs
        carry = merge(carry, keys[start:], valid[start:], None if kg is None else kg[start:],
                      jnp.int32(start))
    return carry
