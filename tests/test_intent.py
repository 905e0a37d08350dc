"""The eq. 12-21 chain: shapes, invariances, blob recovery, every ablation switch."""
import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from dpiu_jax import intent
from dpiu_jax.config import IntentConfig
from dpiu_jax.intent import merge_coarse, num_kept, predict_intentions

BLOBS = np.array([[0, 0], [100, 0], [0, 100], [100, 100]], np.float32)
L = (20, 30, 40)
CFG = IntentConfig(num_retrieved=L, num_intentions=5, num_clusters=(4, 4, 4), kde_bandwidth=10.0,
                   kmeans_iters=10)


def blob_inputs(seed, b=3, std=0.5):
    """Every scale's coarse intentions sit on the 4 blobs (each blob gets items)."""
    rng = np.random.default_rng(seed)
    coarse, scores = [], []
    for l in L:
        lab = np.tile(np.arange(4), (b, l // 4 + 1))[:, :l]
        lab = rng.permuted(lab, axis=1)
        coarse.append((BLOBS[lab] + rng.normal(0, std, (b, l, 2))).astype(np.float32))
        scores.append(-np.sort(-rng.uniform(0.2, 1.0, (b, l)), axis=1).astype(np.float32))
    return tuple(coarse), tuple(scores)


def random_inputs(seed, b=3):
    rng = np.random.default_rng(seed)
    coarse = tuple(rng.normal(0, 30, (b, l, 2)).astype(np.float32) for l in L)
    scores = tuple(-np.sort(-rng.uniform(-1, 1, (b, l)), axis=1).astype(np.float32) for l in L)
    return coarse, scores


def check_output(y, p, b, k):
    assert y.shape == (b, k, 2) and p.shape == (b, k)
    p = np.asarray(p)
    assert np.all(np.isfinite(np.asarray(y))) and np.all(p >= 0)
    np.testing.assert_allclose(p.sum(1), 1.0, atol=1e-5)
    assert np.all(np.diff(p, axis=1) <= 1e-7)


def test_exports():
    for name in ("kmeans", "gaussian_kde", "soft_argmax", "filter_redundant", "retrieve",
                 "predict_intentions"):
        assert callable(getattr(intent, name))


def test_shapes_probs_and_no_retrace():
    c, s = random_inputs(0)
    predict_intentions(c, s, jax.random.PRNGKey(0), CFG, 5)
    size = predict_intentions._cache_size()
    for seed in range(1, 4):
        c, s = random_inputs(seed)
        y, p = predict_intentions(c, s, jax.random.PRNGKey(seed), CFG, 5)
        check_output(y, p, 3, 5)
    assert predict_intentions._cache_size() == size          # same shapes: no retrace


def test_recovers_blob_centres():
    # K_e = 5 = soft-argmax point + K_e - 1 = 4 clusters, one per blob.
    c, s = blob_inputs(0)
    y, p = predict_intentions(c, s, jax.random.PRNGKey(0), CFG, 5)
    check_output(y, p, 3, 5)
    y = np.asarray(y)
    for b in range(3):
        d = np.linalg.norm(y[b][:, None] - BLOBS[None], axis=-1)       # [5, 4]
        assert np.all(d.min(0) < 0.5), d.min(0)                           # every blob recovered
        # y_max (weighted mean of everything) lies inside the blobs' hull
        assert np.all((y[b] >= -2) & (y[b] <= 102))


def _match(y1, p1, y2, p2, tol=1e-3):
    for b in range(y1.shape[0]):
        d = np.linalg.norm(y1[b][:, None] - y2[b][None], axis=-1)
        j = d.argmin(1)
        assert np.all(d.min(1) < tol) and len(set(j)) == len(j)
        np.testing.assert_allclose(p1[b], p2[b][j], atol=1e-4)


def test_permutation_invariance_within_scales():
    c, s = blob_inputs(1)
    rng = np.random.default_rng(0)
    perms = [np.stack([rng.permutation(l) for _ in range(3)]) for l in L]
    c2 = tuple(np.take_along_axis(ci, pi[..., None], 1) for ci, pi in zip(c, perms))
    s2 = tuple(np.take_along_axis(si, pi, 1) for si, pi in zip(s, perms))
    y1, p1 = predict_intentions(c, s, jax.random.PRNGKey(3), CFG, 5)
    y2, p2 = predict_intentions(c2, s2, jax.random.PRNGKey(3), CFG, 5)
    _match(np.asarray(y1), np.asarray(p1), np.asarray(y2), np.asarray(p2))


def test_dropout_ignores_low_scores_and_missing_items():
    c, s = blob_inputs(2)
    key = jax.random.PRNGKey(1)
    y1, p1 = predict_intentions(c, s, key, CFG, 5)
    # move the dropped (lowest-score) items far away: no effect
    c2 = []
    for ci, l in zip(c, L):
        ci = ci.copy()
        ci[:, num_kept(l, CFG):] = 1e4
        c2.append(ci)
    y2, p2 = predict_intentions(tuple(c2), s, key, CFG, 5)
    np.testing.assert_allclose(np.asarray(y2), np.asarray(y1), atol=1e-4)
    np.testing.assert_allclose(np.asarray(p2), np.asarray(p1), atol=1e-5)
    # -inf scores mark missing items (retrieve padding): never used, even when more are
    # missing than the dropout removes
    miss = [np.arange(l) >= l - (l - num_kept(l, CFG)) - 3 for l in L]
    s3 = tuple(np.where(m, -np.inf, si).astype(np.float32) for si, m in zip(s, miss))
    c3 = tuple(np.where(m[None, :, None], np.float32(1e4), ci) for ci, m in zip(c, miss))
    y3, p3 = predict_intentions(c3, s3, key, CFG, 5)
    check_output(y3, p3, 3, 5)
    assert np.abs(np.asarray(y3)).max() < 200


def test_num_kept():
    assert [num_kept(l, IntentConfig()) for l in (120, 180, 240)] == [96, 144, 192]
    assert num_kept(120, IntentConfig(use_dropout=False)) == 120


def test_merge_coarse_exact_duplicates():
    y = jnp.array([[0, 0], [1, 1], [0, 0], [5, 5], [1, 1], [0.1, 0]], jnp.float32)
    s = jnp.array([0.5, 0.2, 0.3, 0.1, 0.4, 0.6])
    v = jnp.array([True, True, True, True, True, True])
    sm, vm = merge_coarse(y, s, v)
    assert vm.tolist() == [True, True, False, True, False, True]
    np.testing.assert_allclose(np.asarray(sm), [0.8, 0.6, 0, 0.1, 0, 0.6], atol=1e-6)
    v2 = v.at[0].set(False)                      # an invalid item is never a representative
    sm, vm = merge_coarse(y, s, v2)
    assert vm.tolist() == [False, True, True, True, False, True]
    np.testing.assert_allclose(np.asarray(sm), [0, 0.6, 0.3, 0.1, 0, 0.6], atol=1e-6)


# Every ablation switch, grouped so that the test compiles only two variants (compiling the
# chain takes seconds on CPU); SWITCHES[0] is the no-prior check (omega = 1: the inclination is
# the plain softmax of the first scale's scores).
SWITCHES = [
    dict(use_prior=False, use_dropout=False, omega=(1.0, 1.0, 1.0), use_multiscale=False),
    dict(use_inclination=False),
]


def test_no_prior_probs_are_inclination_masses():
    c, s = blob_inputs(3)
    cfg = dataclasses.replace(CFG, **SWITCHES[0])
    y, p = predict_intentions(c, s, jax.random.PRNGKey(0), cfg, 5)
    for b in range(3):
        pts, sc = c[0][b], s[0][b]
        pi = np.exp(sc - sc.max()); pi /= pi.sum()
        p_max = float((pi * pi).sum())                  # beta = 1: w = p, p_max = sum p^2
        total = 1.0 + p_max                             # masses sum to 1, plus p_max
        for yi, pk in zip(np.asarray(y)[b], np.asarray(p)[b]):
            d = np.linalg.norm(BLOBS - yi, axis=1)
            if d.min() < 1.0:
                mass = pi[np.linalg.norm(pts - BLOBS[d.argmin()], axis=1) < 5].sum()
                np.testing.assert_allclose(pk, mass / total, rtol=1e-4)
            else:                                       # the soft-argmax point
                np.testing.assert_allclose(yi, pi @ pts, atol=1e-3)
                np.testing.assert_allclose(pk, p_max / total, rtol=1e-4)


@pytest.mark.parametrize("change", SWITCHES, ids=lambda d: ",".join(f"{k}={v}" for k, v in d.items()))
def test_config_switches_run(change):
    cfg = dataclasses.replace(CFG, **change)
    c, s = blob_inputs(4, b=3)
    y, p = predict_intentions(c, s, jax.random.PRNGKey(0), cfg, 5)
    check_output(y, p, 3, 5)
    # blob structure is still found by every variant
    d = np.linalg.norm(np.asarray(y)[:, :, None] - BLOBS[None, None], axis=-1).min(-1)
    assert np.sum(d < 1.0) >= 3 * 4


def test_default_config():
    rng = np.random.default_rng(0)
    cfg = IntentConfig()
    c = tuple(rng.normal(0, 50, (2, l, 2)).astype(np.float32) for l in cfg.num_retrieved)
    s = tuple(-np.sort(-rng.uniform(-1, 1, (2, l)), 1).astype(np.float32) for l in cfg.num_retrieved)
    y, p = predict_intentions(c, s, jax.random.PRNGKey(0), cfg, 20)
    check_output(y, p, 2, 20)


def test_inclination_is_the_chains_softmax_and_uniform_when_switched_off():
    coarse, scores = random_inputs(5)
    pts, p, valid = intent.inclination(coarse, scores, CFG)
    n = sum(num_kept(l, CFG) for l in L)
    assert pts.shape == (3, n, 2) and p.shape == valid.shape == (3, n)
    np.testing.assert_allclose(np.asarray(p).sum(1), 1.0, atol=1e-5)
    # eq. 13 by hand on the kept (top keep_frac) items of each scale, concatenated
    kept = [np.sort(s, axis=1)[:, ::-1][:, :num_kept(s.shape[1], CFG)] for s in scores]
    logits = np.concatenate([k * w for k, w in zip(kept, CFG.omega)], 1)
    ref = np.exp(logits - logits.max(1, keepdims=True))
    np.testing.assert_allclose(np.asarray(p), ref / ref.sum(1, keepdims=True), rtol=1e-4, atol=1e-7)
    _, pu, vu = intent.inclination(coarse, scores, dataclasses.replace(CFG, use_inclination=False))
    np.testing.assert_allclose(np.asarray(pu), 1.0 / n, rtol=1e-5)
    assert np.asarray(vu).all()


def test_cover_rank_keeps_the_intentions_that_cover_the_candidates():
    """With K_p <= `cover_rank_k` the K_p intentions are a NumPy greedy k-median over the
    K_e intentions of the p-weighted candidates (eq. 13), ordered by probability; at
    K_p = K_e the output is the default's."""
    c, s = blob_inputs(4)
    base = dataclasses.replace(CFG, **SWITCHES[0])
    cover = dataclasses.replace(base, cover_rank_k=base.num_intentions)
    key = jax.random.PRNGKey(0)
    k_e = base.num_intentions
    y_all, p_all = predict_intentions(c, s, key, base, k_e)
    np.testing.assert_array_equal(predict_intentions(c, s, key, cover, k_e)[0], y_all)
    pts, p, _ = intent.inclination(c, s, base)
    pts, p = np.asarray(pts, np.float64), np.asarray(p, np.float64)
    for k in (1, 2, 3):
        y, pr = predict_intentions(c, s, key, cover, k)
        assert np.all(np.diff(np.asarray(pr), axis=1) <= 0)
        for b in range(3):
            sites = np.asarray(y_all[b], np.float64)
            d = np.linalg.norm(sites[:, None] - pts[b][None], axis=-1)          # [K_e, N]
            chosen = [int(np.argmin(d @ p[b]))]
            for _ in range(k - 1):
                gain = np.maximum(d[chosen].min(0)[None] - d, 0) @ p[b]
                gain[chosen] = -1
                chosen.append(int(np.argmax(gain)))
            want = sorted(map(tuple, np.round(sites[chosen], 4)))
            assert sorted(map(tuple, np.round(np.asarray(y[b], np.float64), 4))) == want
