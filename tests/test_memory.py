"""Eq. 9 filter, bank construction and chunked cosine retrieval vs brute force."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from dpiu_jax.memory import Bank, build_bank, filter_redundant, gather, retrieve, trim
from dpiu_jax import intent


def python_filter(s, d, th, td, strict=False):
    kept = []
    keep = np.zeros(len(s), bool)
    le = (lambda a, b: a < b) if strict else (lambda a, b: a <= b)
    for i in range(len(s)):
        red = any(le(((s[i] - s[j]) ** 2).sum(), th * th) and le(((d[i] - d[j]) ** 2).sum(), td * td)
                  for j in kept)
        if not red:
            kept.append(i)
            keep[i] = True
    return keep


def near_dup_data(seed, m=1200, base=250, noise=0.3):
    rng = np.random.default_rng(seed)
    bs, bd = rng.uniform(0, 10, (base, 2)), rng.uniform(0, 10, (base, 2))
    idx = rng.integers(0, base, m)
    s = (bs[idx] + rng.normal(0, noise, (m, 2))).astype(np.float32)
    d = (bd[idx] + rng.normal(0, noise, (m, 2))).astype(np.float32)
    return s, d


@pytest.mark.parametrize("block,chunk,strict", [(64, 100, False), (256, 2048, True), (7, 5, False)])
def test_filter_vs_python_loop(block, chunk, strict):
    s, d = near_dup_data(block)
    th, td = np.float32(0.5), np.float32(0.6)
    keep = np.asarray(filter_redundant(s, d, th, td, block_size=block, chunk_size=chunk, strict=strict))
    ref = python_filter(s, d, th, td, strict)
    np.testing.assert_array_equal(keep, ref)
    assert 0 < keep.sum() < len(s)


def test_filter_exact_duplicates_and_boundary():
    s = np.array([[0, 0], [0, 0], [1, 0], [2, 0]], np.float32)
    d = np.array([[0, 0], [0, 0], [0, 0], [0, 0]], np.float32)
    # item 2 is exactly at distance 1 from item 0 -> dropped with <=, kept with <
    assert filter_redundant(s, d, 1.0, 1.0).tolist() == [True, False, False, True]
    assert filter_redundant(s, d, 1.0, 1.0, strict=True).tolist() == [True, False, True, True]
    # both conditions must hold
    d2 = np.array([[0, 0], [5, 5], [0, 0], [0, 0]], np.float32)
    assert filter_redundant(s, d2, 1.0, 1.0).tolist() == [True, True, False, True]


def test_build_bank_and_gather():
    s, d = near_dup_data(3, m=400)
    rng = np.random.default_rng(0)
    keys = rng.normal(size=(400, 8)).astype(np.float32)
    vals = rng.normal(size=(400, 5)).astype(np.float32)
    keep = python_filter(s, d, 0.5, 0.5)
    n = int(keep.sum())
    big = build_bank(keys, vals, s, d, 0.5, 0.5, capacity=n + 10)
    assert isinstance(big, Bank) and big.keys.shape == (n + 10, 8) and big.values.shape == (n + 10, 5)
    assert int(big.valid.sum()) == n and not bool(big.valid[n:].any())
    np.testing.assert_array_equal(np.asarray(big.keys[:n]), keys[keep])
    np.testing.assert_array_equal(np.asarray(big.starts[:n]), s[keep])
    small = build_bank(keys, vals, s, d, 0.5, 0.5, capacity=n // 3)
    assert bool(small.valid.all())
    sel = np.nonzero(keep)[0][(np.arange(n // 3) * n) // (n // 3)]
    np.testing.assert_array_equal(np.asarray(small.values), vals[sel])
    g = gather(big, jnp.array([[0, 2, -1]]))
    assert g.keys.shape == (1, 3, 8)
    assert g.valid.tolist() == [[True, True, False]]
    np.testing.assert_array_equal(np.asarray(g.dests[0, 1]), d[keep][2])


def brute_topk(q, k_, valid, k):
    qn = q / np.linalg.norm(q, axis=1, keepdims=True)
    kn = k_ / np.linalg.norm(k_, axis=1, keepdims=True)
    sim = qn @ kn.T
    sim[:, ~valid] = -np.inf
    idx = np.argsort(-sim, axis=1, kind="stable")[:, :k]
    return np.take_along_axis(sim, idx, 1), idx


@pytest.mark.parametrize("chunk", [64, 97, 1000, 5000])
def test_retrieve_vs_bruteforce(chunk):
    rng = np.random.default_rng(chunk)
    q = rng.normal(size=(9, 16)).astype(np.float32)
    keys = rng.normal(size=(1000, 16)).astype(np.float32)
    valid = rng.random(1000) < 0.7
    s, i = retrieve(q, keys, valid, 25, chunk_size=chunk)
    rs, ri = brute_topk(q, keys, valid, 25)
    assert i.dtype == jnp.int32 and s.shape == (9, 25)
    np.testing.assert_array_equal(np.asarray(i), ri)
    np.testing.assert_allclose(np.asarray(s), rs, atol=1e-5)
    assert valid[np.asarray(i)].all()


def test_retrieve_fewer_valid_than_k():
    rng = np.random.default_rng(0)
    q = rng.normal(size=(3, 4)).astype(np.float32)
    keys = rng.normal(size=(50, 4)).astype(np.float32)
    valid = np.zeros(50, bool)
    valid[[3, 17, 40]] = True
    s, i = retrieve(q, keys, valid, 6, chunk_size=16)
    i = np.asarray(i)
    assert set(i[:, :3].ravel()) <= {3, 17, 40} and (i[:, 3:] == -1).all()
    assert np.isneginf(np.asarray(s)[:, 3:]).all() and np.isfinite(np.asarray(s)[:, :3]).all()
    assert np.all(np.diff(np.asarray(s)[:, :3], axis=1) <= 0)


def test_retrieve_jit_vmap():
    rng = np.random.default_rng(1)
    q = rng.normal(size=(2, 5, 8)).astype(np.float32)
    keys = rng.normal(size=(300, 8)).astype(np.float32)
    valid = np.ones(300, bool)
    f = jax.jit(jax.vmap(lambda qq: retrieve(qq, keys, valid, 10, chunk_size=128)))
    s, i = f(q)
    assert s.shape == (2, 5, 10)
    for b in range(2):
        rs, ri = brute_topk(q[b], keys, valid, 10)
        np.testing.assert_array_equal(np.asarray(i[b]), ri)
    # batched banks too
    kb = rng.normal(size=(2, 300, 8)).astype(np.float32)
    s2, i2 = jax.vmap(lambda qq, kk: retrieve(qq, kk, valid, 10, chunk_size=128))(q, kb)
    np.testing.assert_array_equal(np.asarray(i2[1]), brute_topk(q[1], kb[1], valid, 10)[1])
    assert intent.retrieve is retrieve and intent.filter_redundant is filter_redundant


def test_retrieve_memory_budget_at_scale():
    """1M x 64 bank, 4096 queries, k = 300: compiled temporaries stay well under 2 GB."""
    q = jax.ShapeDtypeStruct((4096, 64), jnp.float32)
    k = jax.ShapeDtypeStruct((1_000_000, 64), jnp.float32)
    v = jax.ShapeDtypeStruct((1_000_000,), jnp.bool_)
    compiled = jax.jit(lambda q, k, v: retrieve(q, k, v, 300, chunk_size=8192)).lower(q, k, v).compile()
    mem = compiled.memory_analysis()
    if mem is None:
        pytest.skip("memory analysis unavailable on this backend")
    assert mem.temp_size_in_bytes < 2 * 2 ** 30


def test_trim_keeps_retrieval_bit_identical():
    rng = np.random.default_rng(3)
    m, n_valid, chunk = 4096, 1500, 1024
    keys = jnp.asarray(rng.normal(size=(m, 16)), jnp.float32)
    valid = jnp.arange(m) < n_valid
    bank = Bank(keys, keys[:, :4], keys[:, :2], keys[:, 2:4], valid)
    t = trim(bank, multiple=chunk)
    assert t.keys.shape[0] == 2048 and bool(t.valid.sum() == n_valid)
    q = jnp.asarray(rng.normal(size=(7, 16)), jnp.float32)
    a = retrieve(q, bank.keys, bank.valid, 50, chunk_size=chunk)
    b = retrieve(q, t.keys, t.valid, 50, chunk_size=chunk)
    np.testing.assert_array_equal(np.asarray(a[0]), np.asarray(b[0]))
    np.testing.assert_array_equal(np.asarray(a[1]), np.asarray(b[1]))
    with pytest.raises(ValueError, match="prefix"):
        trim(bank._replace(valid=~valid), multiple=chunk)
