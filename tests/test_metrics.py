"""Best-of-K metrics vs NumPy references, both protocols, masking and Table IV rates."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from dpiu_jax import metrics
from dpiu_jax.metrics import (ade_at_min_fde, decline_table, displacement, min_ade, min_fde,
                              miss_rate, summarize)


def data(seed=0, b=6, k=20, t=12):
    rng = np.random.default_rng(seed)
    gt = np.cumsum(rng.normal(0, 1, (b, t, 2)), 1).astype(np.float32)
    pred = (gt[:, None] + rng.normal(0, 2, (b, k, t, 2))).astype(np.float32)
    return pred, gt


def np_ref(pred, gt):
    d = np.sqrt(((pred - gt[:, None]) ** 2).sum(-1))           # [B, K, T]
    ade, fde = d.mean(-1), d[..., -1]
    return d, ade.min(1), fde.min(1), ade[np.arange(len(ade)), fde.argmin(1)]


def test_vs_numpy():
    pred, gt = data()
    d, ma, mf, af = np_ref(pred, gt)
    np.testing.assert_allclose(np.asarray(displacement(pred, gt)), d, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(np.asarray(min_ade(pred, gt)), ma, rtol=1e-5)
    np.testing.assert_allclose(np.asarray(min_fde(pred, gt)), mf, rtol=1e-5)
    np.testing.assert_allclose(np.asarray(ade_at_min_fde(pred, gt)), af, rtol=1e-5)
    thr = float(np.median(mf))
    np.testing.assert_array_equal(np.asarray(miss_rate(pred, gt, thr)), (mf > thr).astype(np.float32))


def test_accel_error_by_hand_and_against_numpy():
    """A constant-velocity prediction of a constant-acceleration truth: |a| = 2 |c| at every
    step; and the numpy second differences of the min-FDE prediction for random data."""
    t = np.arange(1, 13, dtype=np.float32)[:, None]
    gt = (np.asarray([1.0, 0.5]) * t + np.asarray([0.3, -0.4]) * t ** 2)[None].astype(np.float32)
    line = (np.asarray([1.0, 0.5]) * t)[None, None].astype(np.float32)
    got = np.asarray(metrics.accel_error_at_min_fde(jnp.asarray(line), jnp.asarray(gt)))
    np.testing.assert_allclose(got, [2 * 0.5], rtol=1e-5)
    pred, gt = data(1)
    best = np.sqrt(((pred[..., -1, :] - gt[:, None, -1]) ** 2).sum(-1)).argmin(1)
    p = pred[np.arange(len(pred)), best]
    acc = lambda x: np.diff(x, 2, axis=1)
    want = np.sqrt(((acc(p) - acc(gt)) ** 2).sum(-1)).mean(-1)
    np.testing.assert_allclose(np.asarray(metrics.accel_error_at_min_fde(pred, gt)), want,
                               rtol=1e-4, atol=1e-5)


def test_protocols_differ():
    gt = np.zeros((1, 2, 2), np.float32)
    # prediction 0: great ADE, bad FDE; prediction 1: perfect endpoint, bad start
    pred = np.array([[[[0, 0], [0, 3]], [[10, 0], [0, 0]]]], np.float32)
    assert float(min_ade(pred, gt)[0]) == pytest.approx(1.5)
    assert float(min_fde(pred, gt)[0]) == pytest.approx(0.0)
    assert float(ade_at_min_fde(pred, gt)[0]) == pytest.approx(5.0)


def test_summarize_masked_topk():
    pred, gt = data(1, b=8)
    mask = np.array([1, 1, 0, 1, 0, 1, 1, 1], bool)
    out = summarize(jnp.asarray(pred), jnp.asarray(gt), jnp.asarray(mask), ks=(20, 5))
    assert set(out) == {f"{m}_{k}" for m in ("minADE", "minFDE", "ADE_at_minFDE") for k in (20, 5)}
    for k in (20, 5):
        _, ma, mf, af = np_ref(pred[:, :k], gt)
        np.testing.assert_allclose(float(out[f"minADE_{k}"]), ma[mask].mean(), rtol=1e-5)
        np.testing.assert_allclose(float(out[f"minFDE_{k}"]), mf[mask].mean(), rtol=1e-5)
        np.testing.assert_allclose(float(out[f"ADE_at_minFDE_{k}"]), af[mask].mean(), rtol=1e-5)
    # no mask = all agents; padded agents with garbage do not leak into masked means
    all_ = summarize(pred, gt, None, ks=(20,))
    np.testing.assert_allclose(float(all_["minADE_20"]), np_ref(pred, gt)[1].mean(), rtol=1e-5)
    pred2 = pred.copy(); pred2[~mask] = 1e6
    out2 = summarize(pred2, gt, mask, ks=(20, 5))
    for key in out:
        np.testing.assert_allclose(float(out2[key]), float(out[key]), rtol=1e-6)
    assert float(summarize(pred, gt, np.zeros(8, bool))["minADE_20"]) == 0.0


def test_jit_vmap():
    pred, gt = data(2)
    f = jax.jit(jax.vmap(min_fde))                 # extra leading axis
    out = f(pred[None].repeat(2, 0), gt[None].repeat(2, 0))
    np.testing.assert_allclose(np.asarray(out[1]), np_ref(pred, gt)[2], rtol=1e-5)


def test_decline_table_paper_numbers():
    rates = decline_table({20: 8.29, 14: 9.40, 8: 10.91, 2: 15.56})
    assert set(rates) == {14, 8, 2}
    assert {k: round(v, 2) for k, v in rates.items()} == {14: 13.39, 8: 16.06, 2: 42.62}


def test_endpoint_nll_vs_scipy_mixture_and_uniform_baseline():
    from scipy.stats import multivariate_normal
    rng = np.random.default_rng(3)
    pts = rng.normal(0, 2, (4, 9, 2)).astype(np.float32)
    w = rng.uniform(0, 1, (4, 9)).astype(np.float32)
    w[:, -2:] = 0.0                                           # padding
    truth = rng.normal(0, 2, (4, 2)).astype(np.float32)
    h = 0.8
    ref = [-np.log(sum(wi / wa.sum() * multivariate_normal(c, h * h * np.eye(2)).pdf(t)
                       for c, wi in zip(pa, wa) if wi > 0)) for pa, wa, t in zip(pts, w, truth)]
    got = np.asarray(metrics.endpoint_nll(pts, w, truth, h))
    np.testing.assert_allclose(got, ref, rtol=1e-4)
    # all the weight on the candidate at the truth beats uniform weights by the hand-computed gap
    pts[0, 0] = truth[0] + 100.0
    pts[0, 1] = truth[0]
    one_hot = np.zeros((1, 9), np.float32)
    one_hot[0, 1] = 1.0
    sharp = float(metrics.endpoint_nll(pts[:1], one_hot, truth[:1], h)[0])
    np.testing.assert_allclose(sharp, np.log(2 * np.pi * h * h), rtol=1e-5)
    assert sharp < float(metrics.endpoint_nll(pts[:1], np.ones((1, 9), np.float32), truth[:1], h)[0])


def test_nearest_candidate_by_hand():
    pts = np.array([[[0, 0], [3, 4], [1, 1]]], np.float32)
    valid = np.array([[False, True, True]])
    d = metrics.nearest_candidate(pts, valid, np.zeros((1, 2), np.float32))
    np.testing.assert_allclose(np.asarray(d), [np.sqrt(2)], rtol=1e-6)


def test_expected_min_distance_by_hand_and_by_sampling():
    """Two candidates at distances 1 and 3 with weights a, 1 - a: the nearest of k draws is
    the first unless all k miss it, E = 1 (1 - (1 - a)^k) + 3 (1 - a)^k; and a random case
    against the mean of many sampled draws, padding (weight 0) included."""
    pts = jnp.asarray([[[1.0, 0.0], [0.0, 3.0], [50.0, 50.0]]])
    truth = jnp.zeros((1, 2))
    for a in (0.0, 0.3, 1.0):
        w = jnp.asarray([[a, 1 - a, 0.0]])
        got = float(metrics.expected_min_distance(pts, w, truth, 4)[0])
        np.testing.assert_allclose(got, 1 * (1 - (1 - a) ** 4) + 3 * (1 - a) ** 4, rtol=1e-5)
    rng = np.random.default_rng(0)
    n, k = 12, 5
    pts = rng.normal(size=(1, n, 2)).astype(np.float32)
    w = rng.random(n) ** 3
    w[[2, 7]] = 0.0
    w = (w / w.sum()).astype(np.float32)
    y = rng.normal(size=(1, 2)).astype(np.float32)
    d = np.linalg.norm(pts[0] - y, axis=-1)
    draws = rng.choice(n, size=(200_000, k), p=w / w.sum())
    want = d[draws].min(1).mean()
    got = float(metrics.expected_min_distance(jnp.asarray(pts), jnp.asarray(w[None]),
                                              jnp.asarray(y), k)[0])
    np.testing.assert_allclose(got, want, rtol=5e-3)
    # a weight moved to the nearest candidate lowers it, and the gradient says so
    g = jax.grad(lambda ww: metrics.expected_min_distance(jnp.asarray(pts), ww, jnp.asarray(y),
                                                          k).sum())(jnp.asarray(w[None]))
    assert np.argmin(np.asarray(g)[0]) == np.argmin(np.where(w > 0, d, np.inf))
