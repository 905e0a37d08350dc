"""Spatial KDE and soft-argmax vs independent references."""
import jax
import jax.numpy as jnp
import numpy as np
from scipy.stats import multivariate_normal

from dpiu_jax.kde import gaussian_kde, log_gaussian_kde, soft_argmax


def _data(seed=0, l=7):
    rng = np.random.default_rng(seed)
    c = rng.normal(0, 3, (l, 2)).astype(np.float32)
    w = rng.uniform(0.1, 2, l).astype(np.float32)
    q = rng.normal(0, 4, (25, 2)).astype(np.float32)
    return q, c, w


def test_vs_scipy_mixture():
    q, c, w = _data()
    h = 1.3
    ref = sum(wi / w.sum() * multivariate_normal(ci, h * h * np.eye(2)).pdf(q) for ci, wi in zip(c, w))
    np.testing.assert_allclose(np.asarray(gaussian_kde(q, c, w, h)), ref, rtol=1e-5, atol=1e-9)
    np.testing.assert_allclose(np.asarray(jnp.exp(log_gaussian_kde(q, c, w, h))), ref, rtol=1e-4)


def test_integrates_to_one():
    _, c, w = _data(1, 4)
    g = np.linspace(-25, 25, 401, dtype=np.float32)
    xx, yy = np.meshgrid(g, g)
    grid = np.stack([xx.ravel(), yy.ravel()], 1)
    dens = np.asarray(gaussian_kde(grid, c, w, 1.5))
    assert abs(dens.sum() * (g[1] - g[0]) ** 2 - 1.0) < 1e-3


def test_permutation_invariance_and_zero_weight_padding():
    q, c, w = _data(2)
    perm = np.random.default_rng(0).permutation(len(c))
    a = gaussian_kde(q, c, w, 2.0)
    np.testing.assert_allclose(np.asarray(gaussian_kde(q, c[perm], w[perm], 2.0)), np.asarray(a), rtol=1e-5)
    c2 = np.concatenate([c, np.full((3, 2), 1e3, np.float32)])
    w2 = np.concatenate([w, np.zeros(3, np.float32)])
    np.testing.assert_allclose(np.asarray(gaussian_kde(q, c2, w2, 2.0)), np.asarray(a), rtol=1e-6)
    np.testing.assert_allclose(np.asarray(log_gaussian_kde(q, c2, w2, 2.0)), np.log(np.asarray(a)), atol=1e-4)


def test_log_kde_no_underflow():
    c = np.zeros((1, 2), np.float32)
    q = np.array([[100.0, 0.0]], np.float32)
    lv = float(log_gaussian_kde(q, c, np.ones(1, np.float32), 1.0)[0])
    np.testing.assert_allclose(lv, -0.5 * 100 ** 2 - np.log(2 * np.pi), rtol=1e-6)


def test_gradients_finite():
    q, c, w = _data(3)
    w = w.copy()
    w[0] = 0.0
    f = lambda q, c, w, h: jnp.sum(gaussian_kde(q, c, w, h))
    g = jax.grad(f, argnums=(0, 1, 2, 3))(q, c, w, 1.5)
    assert all(np.all(np.isfinite(np.asarray(x))) for x in g)
    lf = lambda q, c, w, h: jnp.sum(log_gaussian_kde(q, c, w, h))
    g = jax.grad(lf, argnums=(0, 1, 2, 3))(q, c, w, 1.5)
    assert all(np.all(np.isfinite(np.asarray(x))) for x in g)
    # numerical check of d/dquery
    eps = 1e-2
    e = np.zeros_like(q); e[0, 0] = eps
    num = (f(q + e, c, w, 1.5) - f(q - e, c, w, 1.5)) / (2 * eps)
    np.testing.assert_allclose(float(jax.grad(f)(q, c, w, 1.5)[0, 0]), float(num), rtol=1e-2, atol=1e-6)


def test_soft_argmax_limits():
    rng = np.random.default_rng(0)
    pts = rng.normal(0, 5, (30, 2)).astype(np.float32)
    s = rng.uniform(-1, 1, 30).astype(np.float32)
    np.testing.assert_allclose(np.asarray(soft_argmax(pts, s, 0.0)), pts.mean(0), atol=1e-5)
    np.testing.assert_allclose(np.asarray(soft_argmax(pts, s, 1e4)), pts[np.argmax(s)], atol=1e-4)
    # softmax-weighted mean at beta = 1
    w = np.exp(s - s.max()); w /= w.sum()
    np.testing.assert_allclose(np.asarray(soft_argmax(pts, s, 1.0)), w @ pts, atol=1e-5)


def test_soft_argmax_mask_and_grad():
    rng = np.random.default_rng(1)
    pts = rng.normal(0, 5, (10, 2)).astype(np.float32)
    s = rng.uniform(-1, 1, 10).astype(np.float32)
    mask = np.arange(10) < 6
    np.testing.assert_allclose(np.asarray(soft_argmax(pts, s, 0.0, mask=mask)), pts[:6].mean(0), atol=1e-5)
    s2 = s.copy(); s2[~mask] = 50.0  # masked items never count, whatever their score
    np.testing.assert_allclose(np.asarray(soft_argmax(pts, s2, 2.0, mask=mask)),
                               np.asarray(soft_argmax(pts[:6], s[:6], 2.0)), atol=1e-5)
    g = jax.grad(lambda p, s, b: jnp.sum(soft_argmax(p, s, b, mask=mask)), argnums=(0, 1, 2))(pts, s, 1.0)
    assert all(np.all(np.isfinite(np.asarray(x))) for x in g)
    assert np.all(np.asarray(g[1])[~mask] == 0)
    out = jax.jit(jax.vmap(lambda p, s: soft_argmax(p, s, 1.0)))(pts[None].repeat(3, 0), s[None].repeat(3, 0))
    assert out.shape == (3, 2)
