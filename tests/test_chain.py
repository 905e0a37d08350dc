"""The trained intent chain: the addresser's score kinds, leave-one-out retrieval and the chain
stage's loss terms, each against NumPy or a hand-computed case."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from helpers import tiny_config
from dpiu_jax import config as config_lib
from dpiu_jax import memory, model
from dpiu_jax.data import load_split
from dpiu_jax.nn import Addresser
from dpiu_jax.train import loop, stages


def _np_unit(x):
    return x / np.maximum(np.linalg.norm(x, axis=-1, keepdims=True), 1e-8)


def test_leave_one_out_retrieval_matches_numpy():
    """No returned row shares the query's group; the rest is the brute-force top-k of the
    cosine over the other valid rows (chunks of 16 over 53 rows: the scan and a remainder)."""
    rng = np.random.default_rng(0)
    m, b, d, k = 53, 6, 5, 7
    keys = rng.normal(size=(m, d)).astype(np.float32)
    q = rng.normal(size=(b, d)).astype(np.float32)
    valid = rng.uniform(size=m) > 0.2
    kg = rng.integers(0, 4, m).astype(np.int32)
    qg = rng.integers(0, 4, b).astype(np.int32)
    s, i = memory.retrieve(jnp.asarray(q), jnp.asarray(keys), jnp.asarray(valid), k, chunk_size=16,
                           groups=(jnp.asarray(qg), jnp.asarray(kg)))
    s, i = np.asarray(s), np.asarray(i)
    sim = _np_unit(q) @ _np_unit(keys).T
    for r in range(b):
        ok = valid & (kg != qg[r])
        want = np.argsort(-np.where(ok, sim[r], -np.inf), kind="stable")[:k]
        np.testing.assert_array_equal(i[r], want)
        np.testing.assert_allclose(s[r], sim[r, want], rtol=1e-5, atol=1e-6)
        assert not np.any(kg[i[r]] == qg[r])
    # two columns (a track and a time block): a row sharing either is held out
    kg2 = np.stack([kg, rng.integers(0, 3, m)], 1).astype(np.int32)
    qg2 = np.stack([qg, rng.integers(0, 3, b)], 1).astype(np.int32)
    _, i2 = memory.retrieve(jnp.asarray(q), jnp.asarray(keys), jnp.asarray(valid), k,
                            chunk_size=16, groups=(jnp.asarray(qg2), jnp.asarray(kg2)))
    for r in range(b):
        ok = valid & np.all(kg2 != qg2[r], axis=1)
        want = np.argsort(-np.where(ok, sim[r], -np.inf), kind="stable")[:k]
        want = np.where(ok[want], want, -1)
        np.testing.assert_array_equal(np.asarray(i2)[r], want)
    # without groups: the plain retrieval, unchanged
    s0, i0 = memory.retrieve(jnp.asarray(q), jnp.asarray(keys), jnp.asarray(valid), k, chunk_size=16)
    want0 = np.argsort(-np.where(valid, sim, -np.inf), axis=1, kind="stable")[:, :k]
    np.testing.assert_array_equal(np.asarray(i0), want0)


@pytest.mark.parametrize("kind", ["cosine", "scaled", "attention"])
def test_addresser_kinds_match_numpy(kind):
    """cosine, scaled cosine, and for "attention" the scaled cosine plus the gate times an MLP
    over the concatenated [q; key; value] (the split first layer and the precomputed memory
    half give the same numbers); the pseudo-label stage's score leaves the MLP out."""
    from dpiu_jax.nn import MLP
    d, v = 6, 3
    a = Addresser(dim=d, hidden=(8,), kind=kind, value_dim=v, attention_hidden=(5, 4))
    rng = np.random.default_rng(1)
    q = jnp.asarray(rng.normal(size=(2, d)), jnp.float32)
    key = jnp.asarray(rng.normal(size=(2, 4, d)), jnp.float32)
    val = jnp.asarray(rng.normal(size=(2, 4, v)), jnp.float32)
    p = a.init(jax.random.key(0), q, key, val)
    if kind != "cosine":
        p = jax.tree_util.tree_map(lambda x: x, p)
        p["params"]["log_scale"] = jnp.asarray(0.7)
    else:
        assert "log_scale" not in p["params"]
    if kind == "attention":
        np.testing.assert_allclose(np.asarray(a.apply(p, q, key, val)),       # gate 0 at init
                                   np.asarray(a.apply(p, a.apply(p, q, method=Addresser.query_side),
                                                      a.apply(p, key, val, method=Addresser.memory_side),
                                                      attend=False, method=Addresser.pair_score)))
        p["params"]["attention_gate"] = jnp.asarray(-1.3)
    else:
        assert "attention_gate" not in p["params"]
    got = np.asarray(a.apply(p, q, key, val))
    eq = np.asarray(a.apply(p, q, method=Addresser.embed_query), np.float64)
    em = np.asarray(a.apply(p, key, val, method=Addresser.embed_memory), np.float64)
    cos = (_np_unit(eq)[:, None] * _np_unit(em)).sum(-1)
    want = cos * (np.exp(0.7) if kind != "cosine" else 1.0)
    if kind == "attention":
        x = jnp.concatenate([jnp.broadcast_to(q[:, None], (2, 4, d)), key, val], -1)
        mlp_out = MLP(2 * d + v, (5, 4), 1).apply({"params": p["params"]["attention_w"]}, x)
        want = want - 1.3 * np.asarray(mlp_out, np.float64)[..., 0]
        # the value enters the score: another value, another score
        assert not np.allclose(got, np.asarray(a.apply(p, q, key, val + 1.0)))
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("kind", ["scaled", "attention"])
def test_ready_banks_and_both_score_paths_agree_for_every_kind(kind):
    """`prepare_banks` moves the memory side out of the call (the scores `coarse_intentions`
    takes from `ReadyBank`s), and `model.address` gives the same scores on its two paths."""
    cfg = config_lib.replace(tiny_config(), **{"model.addresser": kind})
    f, m = cfg.model.feat_dim, 64
    addr = model.modules(cfg).addr[0]
    ks = jax.random.split(jax.random.key(1), 4)
    p = addr.init(ks[3], jnp.zeros((1, 2 * f)), jnp.zeros((1, 2, 2 * f)), jnp.zeros((1, 2, f)))
    extra = {"attention_gate": jnp.asarray(0.8)} if kind == "attention" else {}
    p = {"params": dict(p["params"], log_scale=jnp.asarray(1.3), **extra)}
    bank = memory.Bank(jax.random.normal(ks[0], (m, 2 * f)), jax.random.normal(ks[1], (m, f)),
                       jnp.zeros((m, 2)), jnp.zeros((m, 2)), jnp.arange(m) < 60)
    params = {"addr": (p,) * 3}
    ready = model.prepare_banks(params, (bank,) * 3, cfg)[0]
    q = jax.random.normal(ks[2], (2, 2 * f))
    cand = jnp.asarray([[0, 5, 9], [3, 0, 63]])
    address = jax.jit(lambda p, q, b, c: model.address(addr, p, q, b, c))
    small = address(p, q, bank, cand)
    whole = address(p, jnp.tile(q, (40, 1)), bank, jnp.tile(cand, (40, 1)))[:2]
    from_ready = addr.apply(p, addr.apply(p, q, method=Addresser.query_side), ready.mem_side[cand],
                            method=Addresser.pair_score)
    np.testing.assert_allclose(np.asarray(small), np.asarray(whole), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(np.asarray(from_ready), np.asarray(whole), rtol=1e-5, atol=1e-5)


def _terms(logits, points, truth, cfg, best=True):
    return [np.asarray(t) for t in stages.chain_terms(jnp.asarray(logits), jnp.asarray(points),
                                                      jnp.asarray(truth), jax.random.key(0), cfg,
                                                      best_of_k=best)]


def test_chain_terms_against_numpy_and_a_hand_computed_best_of_k():
    cfg = config_lib.replace(tiny_config(), **{"intent.kde_bandwidth": 0.5,
                                               "intent.num_intentions": 4})
    h = 0.5
    logits = np.array([[0.3, -1.0, 2.0, -np.inf, 0.1], [1.0, -np.inf, -np.inf, 0.0, 0.5]], np.float32)
    points = np.array([[[0, 0], [1, 0], [0, 2], [9, 9], [3, 3]],
                       [[1, 1], [5, 5], [6, 6], [-1, 0], [2, -2]]], np.float32)
    truth = np.array([[0.5, 1.5], [0.0, 0.0]], np.float32)
    nll, l_int, best, cover = _terms(logits, points, truth, cfg)
    for b in range(2):
        ok = np.isfinite(logits[b])
        p = np.exp(logits[b][ok] - logits[b][ok].max())
        p /= p.sum()
        y = points[b][ok]
        dens = p * np.exp(-0.5 * ((y - truth[b]) ** 2).sum(-1) / h ** 2) / (2 * np.pi * h ** 2)
        np.testing.assert_allclose(nll[b], -np.log(dens.sum()), rtol=1e-5)
        y_max = p @ y
        np.testing.assert_allclose(l_int[b], np.linalg.norm(y_max - truth[b]) / h, rtol=1e-5)
        # 3 valid candidates, K_e - 1 = 3 clusters: every candidate is a centre
        want = min(np.linalg.norm(y_max - truth[b]), np.linalg.norm(y - truth[b], axis=-1).min()) / h
        np.testing.assert_allclose(best[b], want, rtol=1e-4)
        # the nearest of K_e = 4 draws: P(nearest >= the j-th closest) = (1 - F_{j-1})^4
        d = np.sort(np.linalg.norm(y - truth[b], axis=-1))
        pd = p[np.argsort(np.linalg.norm(y - truth[b], axis=-1))]
        tail = np.concatenate([[1.0], 1.0 - np.cumsum(pd)]).clip(0, 1) ** 4
        np.testing.assert_allclose(cover[b], (d * (tail[:-1] - tail[1:])).sum() / h, rtol=1e-4)
    assert np.all(_terms(logits, points, truth, cfg, best=False)[2] == 0)


def test_rank_terms_against_numpy():
    """rank: the endpoint NLL under softmax(pre-decode logits); distill: KL(p || q) of the
    inclination with the candidate head against the pre-decode one, with no gradient into p."""
    cfg = config_lib.replace(tiny_config(), **{"intent.kde_bandwidth": 0.5})
    h = 0.5
    pre = np.array([[0.3, -1.0, 2.0, -np.inf, 0.1], [1.0, -np.inf, 0.2, 0.0, 0.5]], np.float32)
    logits = pre + np.array([[0.5, 1.0, -2.0, 0.0, 0.3], [0.0, 0.0, 1.5, -0.4, 0.1]], np.float32)
    points = np.random.default_rng(4).normal(size=(2, 5, 2)).astype(np.float32)
    truth = np.array([[0.5, 0.5], [0.0, -1.0]], np.float32)
    rank, distill = (np.asarray(t) for t in stages.rank_terms(
        jnp.asarray(logits), jnp.asarray(pre), jnp.asarray(points), jnp.asarray(truth), cfg))
    for b in range(2):
        ok = np.isfinite(pre[b])
        q = np.exp(pre[b][ok] - pre[b][ok].max())
        q /= q.sum()
        p = np.exp(logits[b][ok] - logits[b][ok].max())
        p /= p.sum()
        y = points[b][ok]
        dens = q * np.exp(-0.5 * ((y - truth[b]) ** 2).sum(-1) / h ** 2) / (2 * np.pi * h ** 2)
        np.testing.assert_allclose(rank[b], -np.log(dens.sum()), rtol=1e-5)
        np.testing.assert_allclose(distill[b], (p * np.log(p / q)).sum(), rtol=1e-4, atol=1e-6)
    g = jax.grad(lambda lg: stages.rank_terms(lg, jnp.asarray(pre), jnp.asarray(points),
                                              jnp.asarray(truth), cfg)[1].sum())(jnp.asarray(logits))
    assert np.all(np.asarray(g) == 0)
    same = stages.rank_terms(jnp.asarray(pre), jnp.asarray(pre), jnp.asarray(points),
                             jnp.asarray(truth), cfg)[1]
    np.testing.assert_allclose(np.asarray(same), 0.0, atol=1e-6)


def test_chain_nll_gradient_raises_the_candidate_nearest_the_truth():
    """d nll / d logit_i = p_i - r_i (r = the posterior responsibilities): negative for the
    candidate at the truth, positive for the far ones."""
    cfg = config_lib.replace(tiny_config(), **{"intent.kde_bandwidth": 0.3})
    logits = jnp.zeros((1, 4))
    points = jnp.asarray([[[0.0, 0.0], [2.0, 0.0], [0.0, 2.0], [3.0, 3.0]]])
    truth = jnp.asarray([[0.05, 0.0]])
    g = jax.grad(lambda lg: stages.chain_terms(lg, points, truth, jax.random.key(0), cfg,
                                               best_of_k=False)[0].sum())(logits)
    g = np.asarray(g)[0]
    assert g[0] < -0.5 and np.all(g[1:] > 0)
    np.testing.assert_allclose(g.sum(), 0.0, atol=1e-6)


def test_track_groups_join_copies_and_separate_agents():
    cfg = tiny_config()
    s = load_split("synthetic", "train", None, cfg.data)
    both = loop.bank_samples(s, ("reverse", "mirror"))
    g = loop.track_groups(both)
    n = len(s)
    np.testing.assert_array_equal(g[:n], g[n:2 * n])          # reversed copies: same track
    np.testing.assert_array_equal(g[:n], g[3 * n:])           # mirrored reversed copies too
    pairs = {(int(a), float(b)) for a, b in zip(s.scene, s.agent_id)}
    assert len(np.unique(g)) == len(pairs)


def test_scene_time_holdout_separates_exactly_the_overlapping_windows():
    """Brute force over every pair of samples in three scenes with windows starting on a
    10-frame grid (W = 4 steps = 40 frames): two samples share a group iff they share a
    track, or a scene and starts closer than W (always) or than 2 W (sometimes); farther
    apart or in other scenes, never."""
    rng = np.random.default_rng(0)
    s = load_split("synthetic", "train", None, tiny_config().data)
    n = len(s)
    s = s._replace(scene=rng.integers(0, 3, n).astype(np.int32),
                   agent_id=rng.integers(0, 6, n).astype(np.float64),
                   start_frame=10.0 * rng.integers(0, 30, n))
    g = loop.holdout_groups(s, 4, "scene_time")
    assert g.shape == (n, 3)
    np.testing.assert_array_equal(g[:, 0], loop.track_groups(s))
    np.testing.assert_array_equal(loop.holdout_groups(s, 4, "track"), g[:, :1])
    shared = np.any(g[:, None, :] == g[None, :, :], axis=-1)
    same_scene = s.scene[:, None] == s.scene[None, :]
    same_track = same_scene & (s.agent_id[:, None] == s.agent_id[None, :])
    dt = np.abs(s.start_frame[:, None] - s.start_frame[None, :])
    assert np.all(shared[same_track | (same_scene & (dt < 40))])
    assert not np.any(shared[~same_track & ~(same_scene & (dt < 80))])
    assert np.any(shared[~same_track & same_scene & (dt >= 40)])  # the blocks are 2 W long
    with pytest.raises(ValueError, match="chain_holdout"):
        loop.holdout_groups(s, 4, "scene")


@pytest.mark.slow
def test_chain_gradients_are_finite_with_zero_padding_rows_in_the_bank():
    """Fresh addressers (zero biases) map a bank's zero padding rows to zero embeddings: the
    normalisation must not turn their 0/0 into NaN gradients."""
    cfg = tiny_config()
    s = load_split("synthetic", "train", None, cfg.data)
    run = loop.fresh_run(cfg)
    sources = []
    banks, _ = loop.build_banks(cfg, run["ae"].params, s, sources=sources)
    assert not bool(np.asarray(banks[0].valid).all())             # there are padding rows
    tracks = loop.track_groups(s)
    bank_groups = tuple(np.concatenate([tracks[r], np.full(cfg.memory.capacity - len(r), -1)])
                        .astype(np.int32) for r in sources)
    idx = np.arange(cfg.train.batch_size)
    from dpiu_jax.data.batching import batch_from_samples
    b = batch_from_samples(s, idx, cfg.train.batch_size)
    data = jax.jit(stages.chain_features, static_argnames=("cfg",))(
        run["ae"].params, banks, bank_groups, b, tracks[idx], cfg=cfg)
    for c, r in zip(data.cand, sources):                       # leave-one-out held
        own = tracks[idx][:, None] == tracks[r][np.maximum(np.asarray(c), 0)]
        assert not own.any()
    truth = stages.prepare(b, cfg)[1][:, -1]
    g = jax.jit(jax.grad(lambda p: stages.chain_loss(p, banks, data, truth, jnp.asarray(b.mask),
                                                     jax.random.key(0), cfg)[0]))(run["addr"].params)
    assert all(np.isfinite(np.asarray(x)).all() for x in jax.tree.leaves(g))
    assert any(np.abs(np.asarray(x)).max() > 0 for x in jax.tree.leaves(g))


def test_candidate_head_is_gate_times_an_mlp_of_query_and_candidate():
    from dpiu_jax.nn import MLP
    d = 6
    a = Addresser(dim=d, hidden=(8,), kind="scaled", candidate_hidden=(5, 4))
    rng = np.random.default_rng(3)
    q = jnp.asarray(rng.normal(size=(2, d)), jnp.float32)
    y = jnp.asarray(rng.normal(size=(2, 7, 2)), jnp.float32)
    p = a.init(jax.random.key(0), q, jnp.zeros((2, 7, d)), None, y)
    np.testing.assert_array_equal(a.apply(p, q, y, method=Addresser.candidate_score), 0.0)  # gate 0
    p["params"]["candidate_gate"] = jnp.asarray(-1.7)
    got = np.asarray(a.apply(p, q, y, method=Addresser.candidate_score))
    x = jnp.concatenate([jnp.broadcast_to(q[:, None], (2, 7, d)), y], -1)
    want = -1.7 * np.asarray(MLP(d + 2, (5, 4), 1).apply({"params": p["params"]["candidate_w"]}, x))[..., 0]
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-6)
    full = np.asarray(a.apply(p, q, jnp.ones((2, 7, d)), None, y))
    base = np.asarray(a.apply(p, q, jnp.ones((2, 7, d))))
    np.testing.assert_allclose(full, base + want, rtol=1e-5, atol=1e-5)
