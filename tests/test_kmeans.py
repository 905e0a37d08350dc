"""Weighted k-means vs scikit-learn and a slow NumPy Lloyd reference."""
import chex
import jax
import jax.numpy as jnp
import numpy as np
from sklearn.cluster import KMeans

from dpiu_jax.kmeans import kmeans, kmeans_init, lloyd, nearest
from dpiu_jax import intent


def blobs(seed, n_per=40, centers=((0, 0), (50, 0), (0, 50), (50, 50)), std=1.0):
    rng = np.random.default_rng(seed)
    c = np.asarray(centers, np.float32)
    x = np.concatenate([ci + rng.normal(0, std, (n_per, 2)) for ci in c]).astype(np.float32)
    w = rng.uniform(0.2, 2.0, len(x)).astype(np.float32)
    lab = np.repeat(np.arange(len(c)), n_per)
    return x, w, lab


def inertia(x, w, centers):
    d2 = ((x[:, None] - centers[None]) ** 2).sum(-1)
    return float((w * d2.min(1)).sum())


def numpy_lloyd(x, w, init, iters):
    c = np.array(init, np.float64)
    x64, w64 = x.astype(np.float64), w.astype(np.float64)
    for _ in range(iters):
        a = ((x64[:, None] - c[None]) ** 2).sum(-1).argmin(1)
        for j in range(len(c)):
            m = w64[a == j].sum()
            if m > 0:
                c[j] = (w64[a == j, None] * x64[a == j]).sum(0) / m
    a = ((x64[:, None] - c[None]) ** 2).sum(-1).argmin(1)
    mass = np.array([w64[a == j].sum() for j in range(len(c))])
    return c, a, mass


def test_reexported_from_intent():
    assert intent.kmeans is kmeans and intent.kmeans_init is kmeans_init


def test_vs_sklearn_blobs():
    x, w, lab = blobs(0)
    c, a, mass = kmeans(x, w, jax.random.PRNGKey(0), 4, 10)
    sk = KMeans(4, n_init=5, random_state=0).fit(x, sample_weight=w)
    assert inertia(x, w, np.asarray(c)) <= sk.inertia_ * 1.05
    # identical partition (up to label permutation) on clearly separated blobs
    a = np.asarray(a)
    for j in range(4):
        assert len(set(a[lab == j])) == 1
    assert len(set(a)) == 4
    np.testing.assert_allclose(np.sort(np.asarray(mass)), np.sort([w[lab == j].sum() for j in range(4)]),
                               rtol=1e-5)
    np.testing.assert_allclose(np.asarray(c)[np.argsort(np.asarray(c)[:, 0] * 1000 + np.asarray(c)[:, 1])],
                               sk.cluster_centers_[np.argsort(sk.cluster_centers_[:, 0] * 1000 + sk.cluster_centers_[:, 1])],
                               atol=1e-3)


def test_equals_numpy_lloyd_from_same_init():
    rng = np.random.default_rng(3)
    x = rng.normal(0, 5, (150, 2)).astype(np.float32)
    w = rng.uniform(0, 1, 150).astype(np.float32)
    w[rng.random(150) < 0.2] = 0.0
    key = jax.random.PRNGKey(7)
    init = np.asarray(kmeans_init(x, w, key, 6))
    c, a, m = kmeans(x, w, key, 6, 7)
    rc, ra, rm = numpy_lloyd(x, w, init, 7)
    np.testing.assert_array_equal(np.asarray(a), ra)
    np.testing.assert_allclose(np.asarray(c), rc, atol=1e-4)
    np.testing.assert_allclose(np.asarray(m), rm, rtol=1e-5)
    c2, a2, m2 = lloyd(x, w, init, 7)
    np.testing.assert_array_equal(np.asarray(c2), np.asarray(c))


def test_nearest_takes_the_first_index_on_ties_and_a_nan_as_the_minimum():
    """Hand-built: point 0 is equally far (5) from centres 1 and 3; point 1 sits on centre 2;
    a NaN centre 4 is the nearest of every point, as numpy's argmin has it."""
    x = np.array([[0.0, 0.0], [7.0, 1.0]], np.float32)
    c = np.array([[9.0, 9.0], [3.0, 4.0], [7.0, 1.0], [-4.0, 3.0]], np.float32)
    a, d2 = nearest(jnp.asarray(x), jnp.asarray(c))
    np.testing.assert_array_equal(np.asarray(a), [1, 2])
    np.testing.assert_array_equal(np.asarray(d2), [25.0, 0.0])
    c_nan = np.concatenate([c, [[np.nan, 0.0]], c[:1]]).astype(np.float32)
    a, d2 = nearest(jnp.asarray(x), jnp.asarray(c_nan))
    ref = ((x[:, None] - c_nan[None]) ** 2).sum(-1).argmin(1)
    np.testing.assert_array_equal(np.asarray(a), ref)
    np.testing.assert_array_equal(np.asarray(a), [4, 4])
    assert np.isnan(np.asarray(d2)).all()


def test_init_never_picks_zero_weight():
    x, w, _ = blobs(1)
    w = w.copy()
    w[::2] = 0.0
    for s in range(5):
        init = np.asarray(kmeans_init(x, w, jax.random.PRNGKey(s), 8))
        for p in init:
            i = np.argmin(((x - p) ** 2).sum(1))
            assert w[i] > 0
    # all zero: still a valid (uniform) init, masses all 0
    c, a, m = kmeans(x, np.zeros_like(w), jax.random.PRNGKey(0), 3, 3)
    assert np.all(np.isfinite(np.asarray(c))) and np.all(np.asarray(m) == 0)


def test_zero_weight_points_ignored():
    x, w, _ = blobs(2)
    key = jax.random.PRNGKey(4)
    c, a, m = kmeans(x, w, key, 4, 10)
    far = np.full((30, 2), 1e4, np.float32) + np.random.default_rng(0).normal(0, 10, (30, 2)).astype(np.float32)
    x2 = np.concatenate([x, far])
    w2 = np.concatenate([w, np.zeros(30, np.float32)])
    c2, a2, m2 = kmeans(x2, w2, key, 4, 10)
    np.testing.assert_allclose(np.asarray(c2), np.asarray(c), atol=1e-5)
    np.testing.assert_allclose(np.asarray(m2), np.asarray(m), rtol=1e-6)
    np.testing.assert_array_equal(np.asarray(a2)[: len(x)], np.asarray(a))


def test_permutation_invariance_fixed_init():
    rng = np.random.default_rng(5)
    x = rng.normal(0, 5, (120, 2)).astype(np.float32)
    w = rng.uniform(0.1, 1, 120).astype(np.float32)
    init = np.asarray(kmeans_init(x, w, jax.random.PRNGKey(0), 5))
    perm = rng.permutation(120)
    c1, a1, m1 = lloyd(x, w, init, 10)
    c2, a2, m2 = lloyd(x[perm], w[perm], init, 10)
    np.testing.assert_allclose(np.asarray(c1), np.asarray(c2), atol=1e-4)
    np.testing.assert_allclose(np.asarray(m1), np.asarray(m2), rtol=1e-5)
    np.testing.assert_array_equal(np.asarray(a1)[perm], np.asarray(a2))
    # with a key-driven init on separated blobs, the centre *set* is permutation invariant
    xb, wb, _ = blobs(6)
    pb = rng.permutation(len(xb))
    cb1 = np.asarray(kmeans(xb, wb, jax.random.PRNGKey(1), 4, 10)[0])
    cb2 = np.asarray(kmeans(xb[pb], wb[pb], jax.random.PRNGKey(1), 4, 10)[0])
    key_sort = lambda c: c[np.lexsort((c[:, 1], c[:, 0]))]
    np.testing.assert_allclose(key_sort(cb1), key_sort(cb2), atol=1e-3)


def test_deterministic_and_key_dependent():
    rng = np.random.default_rng(8)
    x = rng.normal(0, 5, (100, 2)).astype(np.float32)
    w = np.ones(100, np.float32)
    i1 = kmeans_init(x, w, jax.random.PRNGKey(3), 6)
    i2 = kmeans_init(x, w, jax.random.PRNGKey(3), 6)
    i3 = kmeans_init(x, w, jax.random.PRNGKey(4), 6)
    np.testing.assert_array_equal(np.asarray(i1), np.asarray(i2))
    assert not np.array_equal(np.asarray(i1), np.asarray(i3))


def test_empty_cluster_keeps_centre():
    x = np.array([[0, 0], [0.1, 0], [10, 10]], np.float32)
    w = np.ones(3, np.float32)
    init = np.array([[0, 0], [10, 10], [100, 100]], np.float32)
    c, a, m = lloyd(x, w, init, 3)
    np.testing.assert_allclose(np.asarray(c)[2], [100, 100])
    assert float(m[2]) == 0.0


def test_no_retrace_and_batched():
    # (the name must not contain 'vmap.': chex pattern-matches the qualified name)
    @jax.jit
    @chex.assert_max_traces(n=1)
    def f(x, w, k):
        return kmeans(x, w, k, 3, 5)

    rng = np.random.default_rng(0)
    for s in range(3):
        f(rng.normal(size=(50, 2)).astype(np.float32), np.ones(50, np.float32), jax.random.PRNGKey(s))
    xb = rng.normal(size=(4, 60, 2)).astype(np.float32)
    wb = rng.uniform(size=(4, 60)).astype(np.float32)
    keys = jax.random.split(jax.random.PRNGKey(0), 4)
    cb, ab, mb = jax.vmap(lambda x, w, k: kmeans(x, w, k, 3, 5))(xb, wb, keys)
    assert cb.shape == (4, 3, 2) and ab.shape == (4, 60) and ab.dtype == jnp.int32
    for i in range(4):
        c, a, m = kmeans(xb[i], wb[i], keys[i], 3, 5)
        np.testing.assert_allclose(np.asarray(cb[i]), np.asarray(c), atol=1e-5)
        np.testing.assert_allclose(np.asarray(mb).sum(1)[i], wb[i].sum(), rtol=1e-5)
