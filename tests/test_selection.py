"""Intention selections (dpiu_jax/selection.py) against SciPy and slow NumPy references."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import minimize

from dpiu_jax import config as config_lib
from dpiu_jax import intent, selection
from dpiu_jax.config import IntentConfig


def cloud(seed, n=60):
    rng = np.random.default_rng(seed)
    x = np.concatenate([rng.normal(c, 1.5, (n // 3, 2)) for c in ((0, 0), (20, 5), (5, 25))])
    return x.astype(np.float32), rng.uniform(0.1, 2.0, len(x)).astype(np.float32)


def test_weiszfeld_reaches_scipys_weighted_geometric_median():
    x, w = cloud(0)
    c, m = selection.weiszfeld(jnp.asarray(x), jnp.asarray(w), jnp.asarray(x[:1]), 200)
    ref = minimize(lambda c: np.sum(w * np.linalg.norm(x - c, axis=1)), x.mean(0),
                   method="Nelder-Mead", options={"xatol": 1e-6, "fatol": 1e-8}).x
    np.testing.assert_allclose(np.asarray(c)[0], ref, atol=1e-2)
    np.testing.assert_allclose(float(m[0]), w.sum(), rtol=1e-6)


def numpy_weiszfeld(x, w, init, iters, eps=1e-6):
    c, x64, w64 = np.array(init, np.float64), x.astype(np.float64), w.astype(np.float64)
    for _ in range(iters):
        d = np.sqrt(((x64[:, None] - c[None]) ** 2).sum(-1) + eps ** 2)
        a = d.argmin(1)
        for j in range(len(c)):
            r = w64[a == j] / d[a == j, j]
            if r.sum() > 0:
                c[j] = (r[:, None] * x64[a == j]).sum(0) / r.sum()
    a = ((x64[:, None] - c[None]) ** 2).sum(-1).argmin(1)
    return c, np.array([w64[a == j].sum() for j in range(len(c))])


def test_weiszfeld_steps_equal_numpy():
    x, w = cloud(1)
    w[::7] = 0.0
    init = x[[0, 5, 30, 45]] + np.float32(0.37)           # off the points: no 1/eps weights
    c, m = selection.weiszfeld(jnp.asarray(x), jnp.asarray(w), jnp.asarray(init), 6)
    rc, rm = numpy_weiszfeld(x, w, init, 6)
    np.testing.assert_allclose(np.asarray(c), rc, atol=1e-4)
    np.testing.assert_allclose(np.asarray(m), rm, rtol=1e-5)
    for sq in (False, True):
        d = np.sqrt(((x[:, None] - rc[None]) ** 2).sum(-1) + 1e-12).min(1)
        np.testing.assert_allclose(float(selection.objective(x, w, rc.astype(np.float32), sq)),
                                   np.sum(w * (d * d if sq else d)), rtol=1e-5)


def numpy_greedy(x, w, k):
    d = np.linalg.norm(x[:, None] - x[None], axis=-1)
    chosen = [int(np.argmin(np.where(w > 0, d @ w, np.inf)))]
    cur = d[chosen[0]].copy()
    for _ in range(k - 1):
        gain = np.maximum(cur[None] - d, 0) @ w
        j = int(np.argmax(np.where(w > 0, gain, -1)))
        chosen.append(j)
        cur = np.minimum(cur, d[j])
    return x[chosen]


def test_greedy_facility_matches_numpy_and_never_picks_padding():
    x, w = cloud(1)
    w[::4] = 0.0                                   # padding rows
    got = np.asarray(selection.greedy_facility(jnp.asarray(x), jnp.asarray(w), 6))
    np.testing.assert_allclose(got, numpy_greedy(x.astype(np.float64), w.astype(np.float64), 6),
                               atol=1e-5)
    padded = {tuple(r) for r in x[w == 0]}
    assert not any(tuple(r) in padded for r in got)


def test_restarts_keep_the_run_of_lowest_objective():
    x, w = jnp.asarray(cloud(2)[0]), jnp.asarray(cloud(2)[1])
    key = jax.random.key(7)
    best_c, _ = selection.select_centers(x, w, key, 5, 10, "kmeans", restarts=6)
    runs = [selection.select_centers(x, w, k, 5, 10, "kmeans")[0]
            for k in jax.random.split(key, 6)]
    objs = [float(selection.objective(x, w, c, squared=True)) for c in runs]
    np.testing.assert_allclose(np.asarray(best_c), np.asarray(runs[int(np.argmin(objs))]), atol=1e-6)


@pytest.mark.slow
def test_temperature_is_a_rescaling_of_the_scale_weights_and_variants_run_in_the_chain():
    """Without the prior (omega then acts in the merge only), scores / T give exactly the chain
    of omega / T (halving is exact in floating point); with it, the selection variants give K
    finite intentions with probabilities summing to 1."""
    rng = np.random.default_rng(3)
    coarse = tuple(jnp.asarray(rng.normal(0, 3, (4, n, 2)), jnp.float32) for n in (30, 36, 42))
    scores = tuple(jnp.asarray(rng.uniform(-1, 1, (4, n)), jnp.float32) for n in (30, 36, 42))
    cfg = IntentConfig(num_retrieved=(30, 36, 42), num_intentions=8, num_clusters=(3, 4, 5),
                       omega=(8.0, 7.0, 6.0))
    key = jax.random.key(0)
    flat = config_lib.replace(cfg, use_prior=False)
    a = intent.predict_intentions(coarse, scores, key, config_lib.replace(flat, temperature=2.0), 8)
    b = intent.predict_intentions(coarse, scores, key, config_lib.replace(flat, omega=(4.0, 3.5, 3.0)), 8)
    np.testing.assert_array_equal(np.asarray(a[0]), np.asarray(b[0]))
    np.testing.assert_array_equal(np.asarray(a[1]), np.asarray(b[1]))
    for ov in ({"selection": "facility"},
               {"selection_restarts": 4}, {"temperature": 0.5}):
        ints, probs = intent.predict_intentions(coarse, scores, key, config_lib.replace(cfg, **ov), 8)
        assert ints.shape == (4, 8, 2) and np.isfinite(np.asarray(ints)).all()
        np.testing.assert_allclose(np.asarray(probs).sum(-1), 1.0, rtol=1e-5)


def test_unknown_selection_is_refused():
    with pytest.raises(ValueError, match="unknown selection method"):
        selection.select_centers(jnp.zeros((4, 2)), jnp.ones(4), jax.random.key(0), 2, 3, "median")


def test_greedy_cover_over_other_sites_matches_numpy_and_is_nested():
    """Sites apart from the points: the first pick is the brute-force best single site, each
    later one the allowed, unchosen site of largest gain (a NumPy greedy), and the first k'
    of a k-long order are the k'-long order."""
    x, w = cloud(3)
    rng = np.random.default_rng(3)
    sites = rng.normal(size=(9, 2)).astype(np.float32) * 2
    allowed = np.ones(9, bool)
    allowed[[1, 5]] = False
    got = np.asarray(selection.greedy_cover(jnp.asarray(x), jnp.asarray(w), jnp.asarray(sites),
                                            jnp.asarray(allowed), 5))
    d = np.linalg.norm(sites[:, None].astype(np.float64) - x[None], axis=-1)    # [S, N]
    want = [int(np.argmin(np.where(allowed, d @ w, np.inf)))]
    cur = d[want[0]]
    for _ in range(4):
        gain = np.maximum(cur[None] - d, 0) @ w
        gain[~allowed] = -1
        gain[want] = -1
        want.append(int(np.argmax(gain)))
        cur = np.minimum(cur, d[want[-1]])
    np.testing.assert_array_equal(got, want)
    assert not set(got) & {1, 5} and len(set(got)) == 5
    short = selection.greedy_cover(jnp.asarray(x), jnp.asarray(w), jnp.asarray(sites),
                                   jnp.asarray(allowed), 3)
    np.testing.assert_array_equal(np.asarray(short), got[:3])
