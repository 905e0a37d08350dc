import functools

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from helpers import random_batch, tiny_config
from dpiu_jax import config as config_lib
from dpiu_jax import memory, model
from dpiu_jax.data import DATASETS, iterate_batches, load_split


def _random_banks(cfg, key):
    f, cap = cfg.model.feat_dim, cfg.memory.capacity
    out = []
    for r in range(len(cfg.model.windows)):
        k = jax.random.fold_in(key, r)
        a, b, c = jax.random.split(k, 3)
        out.append(memory.Bank(jax.random.normal(a, (cap, 2 * f)), jax.random.normal(b, (cap, f)),
                               jax.random.normal(c, (cap, 2)), jax.random.normal(c, (cap, 2)),
                               jnp.arange(cap) < cap - 7))
    return tuple(out)


def _cfg_for(dataset):
    cfg = tiny_config()
    if dataset == "apolloscape":
        return config_lib.replace(cfg, **{"data.dataset": dataset, "data.t_obs": 6, "data.t_pred": 6,
                                          "model.windows": (6, 5, 3)})
    return config_lib.replace(cfg, **{"data.dataset": dataset})


@pytest.mark.parametrize("dataset", [d if d == "synthetic" else pytest.param(d, marks=pytest.mark.slow)
                                     for d in DATASETS])
def test_forward_on_every_dataset_layout(dataset, request):
    cfg = _cfg_for(dataset)
    root = None if dataset == "synthetic" else request.getfixturevalue("data_root")
    samples = load_split(dataset, "test", root, cfg.data)
    batch = next(iterate_batches(samples.subset(np.arange(min(len(samples), 6))), 6))
    params = model.init_params(jax.random.key(0), cfg)
    pred = jax.jit(functools.partial(model.predict, cfg=cfg, k=4))(
        params, _random_banks(cfg, jax.random.key(1)), batch, jax.random.key(2))
    assert pred.traj.shape == (6, 4, cfg.data.t_pred, 2)
    assert np.isfinite(np.asarray(pred.traj)).all()
    np.testing.assert_allclose(np.asarray(pred.probs).sum(-1), 1.0, rtol=1e-5)
    # The last point of every trajectory is its intention (both in world coordinates).
    np.testing.assert_allclose(pred.traj[:, :, -1], pred.intentions, rtol=1e-5, atol=1e-3)


def test_predict_ignores_the_future_and_does_not_retrace():
    cfg = tiny_config()
    params = model.init_params(jax.random.key(0), cfg)
    banks = _random_banks(cfg, jax.random.key(1))
    def predict(params, banks, batch, key):
        return model.predict(params, banks, batch, key, cfg, 3)

    fn = jax.jit(chex.assert_max_traces(predict, n=1))
    rng = np.random.default_rng(0)
    b = random_batch(rng, n=cfg.data.max_neighbors)
    ref = fn(params, banks, b, jax.random.key(5))
    for t in range(b.fut.shape[1]):
        fut = b.fut.copy()
        fut[:, t] += 50.0
        got = fn(params, banks, b._replace(fut=fut), jax.random.key(5))
        for x, y in zip(ref, got):
            np.testing.assert_array_equal(x, y)


def test_kinematic_path_by_hand_and_against_a_solved_quadratic():
    """x(t) = v t + (y - v T)(t/T)^2: by hand for T = 2, and for T = 12 the quadratic through
    x(0) = 0 with x'(0) = v and x(T) = y, solved as a linear system in numpy."""
    past = jnp.asarray([[[-3.0, 1.0], [-1.0, 0.0], [0.0, 0.0]]])            # v = (1, 0)
    got = np.asarray(model.kinematic_path(past, jnp.asarray([[[4.0, 2.0]]]), 2))
    np.testing.assert_allclose(got, [[[[1.5, 0.5], [4.0, 2.0]]]])
    rng = np.random.default_rng(3)
    past = rng.normal(size=(4, 8, 2)).astype(np.float32)
    past -= past[:, -1:]
    ints = rng.normal(size=(4, 5, 2)).astype(np.float32) * 5
    got = np.asarray(model.kinematic_path(jnp.asarray(past), jnp.asarray(ints), 12))
    v = past[:, -1] - past[:, -2]
    for b in range(4):
        for k in range(5):
            # x(t) = c1 t + c2 t^2 per axis: x'(0) = c1 = v, x(12) = 12 c1 + 144 c2 = y
            coef = np.linalg.solve([[1.0, 0.0], [12.0, 144.0]], np.stack([v[b], ints[b, k]]))
            t = np.arange(1, 13)[:, None]
            np.testing.assert_allclose(got[b, k], t * coef[0] + t ** 2 * coef[1], rtol=1e-5, atol=1e-5)


def test_kinematic_weight_mixes_the_generator_with_the_world_kinematic_path():
    """model.kinematic_weight w: w = 0 gives the generator's floats, w = 1 the constant-
    acceleration path computed in world coordinates from the observed velocity (rotation and
    speed scale on), w = 0.5 their midpoint; intentions and probabilities never move."""
    base = config_lib.replace(tiny_config(), **{"data.rotate": True,
                                                "data.scale": config_lib.ScaleConfig("constant", 0.0, 0.8)})
    params = model.init_params(jax.random.key(0), base)
    banks = _random_banks(base, jax.random.key(1))
    b = random_batch(np.random.default_rng(0), n=base.data.max_neighbors)
    def run(w):
        cfg = base if w is None else config_lib.replace(base, **{"model.kinematic_weight": w})
        return model.predict(params, banks, b, jax.random.key(5), cfg, 3)

    ref, zero, one, half = run(None), run(0.0), run(1.0), run(0.5)
    for x, y in zip(ref, zero):
        np.testing.assert_array_equal(x, y)
    obs, ints = np.asarray(b.obs), np.asarray(ref.intentions)
    v, o = obs[:, -1] - obs[:, -2], obs[:, -1]
    t = np.arange(1, base.data.t_pred + 1)[:, None] / base.data.t_pred
    want = (o[:, None, None] + v[:, None, None] * t * base.data.t_pred
            + (ints - o[:, None] - v[:, None] * base.data.t_pred)[:, :, None] * t ** 2)
    np.testing.assert_allclose(np.asarray(one.traj), want, rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(np.asarray(half.traj), 0.5 * (np.asarray(ref.traj) + want),
                               rtol=1e-4, atol=1e-4)
    for p in (one, half):
        np.testing.assert_array_equal(p.intentions, ref.intentions)
        np.testing.assert_array_equal(p.probs, ref.probs)
    with pytest.raises(ValueError, match="kinematic_weight"):
        config_lib.replace(base, **{"model.kinematic_weight": 1.5})


def test_invalid_bank_items_are_never_retrieved():
    cfg = tiny_config()
    params = model.init_params(jax.random.key(0), cfg)
    banks = _random_banks(cfg, jax.random.key(1))
    # make invalid items the most similar to everything: they must still not be used
    banks = tuple(bk._replace(keys=bk.keys.at[-7:].set(100.0)) for bk in banks)
    from dpiu_jax.transforms import normalize
    b = random_batch(np.random.default_rng(1), n=cfg.data.max_neighbors)
    inputs, _ = normalize(b, cfg.data)
    feats = model.encode(params, inputs, cfg)
    for r, (q, bank) in enumerate(zip(feats, banks)):
        _, cand = memory.retrieve(q, bank.keys, bank.valid, cfg.intent.prefilter[r])
        assert not np.isin(np.asarray(cand), np.arange(cfg.memory.capacity - 7, cfg.memory.capacity)).any()


@pytest.mark.parametrize("batch", [1, 40])
def test_addresser_scores_match_a_numpy_cosine_on_both_paths(batch):
    """`model.address` embeds either the candidate rows (B x P < M) or the whole bank: both must
    give cos(W_q q, W_m k) for every candidate, here against a NumPy cosine of explicit embeddings."""
    cfg = tiny_config()
    mods = model.modules(cfg)
    params = model.init_params(jax.random.key(0), cfg)
    addr, p = mods.addr[0], params["addr"][0]
    d, m, n_cand = 2 * cfg.model.feat_dim, 100, 5          # batch 1: 5 < 100; batch 40: 200 > 100
    keys = jax.random.normal(jax.random.key(1), (m, d))
    q = jax.random.normal(jax.random.key(2), (batch, d))
    cand = jax.random.randint(jax.random.key(3), (batch, n_cand), -1, m)
    bank = memory.Bank(keys, keys[:, : d // 2], None, None, None)
    got = np.asarray(model.address(addr, p, q, bank, cand))
    eq = np.asarray(addr.apply(p, q, method=type(addr).embed_query), np.float64)
    em = np.stack([np.asarray(addr.apply(p, keys[i][None], method=type(addr).embed_memory)[0],
                              np.float64) for i in range(m)])
    rows = em[np.maximum(np.asarray(cand), 0)]                                 # [B, P, D]
    want = (eq[:, None] * rows).sum(-1) / (np.linalg.norm(eq, axis=-1)[:, None]
                                           * np.linalg.norm(rows, axis=-1))
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-5)
    fast = np.asarray(model.address(addr, p, q, bank, cand, contract=True))   # training's form
    np.testing.assert_allclose(fast, want, rtol=1e-5, atol=1e-5)


def test_ready_banks_give_the_same_floats_as_raw_banks():
    """`prepare_banks` only moves query-independent work out of the call: the coarse
    intentions and their scores are bit-identical to those from the raw banks (here on the
    whole-bank addressing path, B x P > M)."""
    from dpiu_jax.transforms import normalize
    cfg = tiny_config()
    params = model.init_params(jax.random.key(0), cfg)
    banks = _random_banks(cfg, jax.random.key(1))
    b = random_batch(np.random.default_rng(1), b=40, n=cfg.data.max_neighbors)
    inputs, _ = normalize(b, cfg.data)
    assert 40 * cfg.intent.prefilter[0] >= cfg.memory.capacity
    fn = jax.jit(model.coarse_intentions, static_argnames="cfg")
    raw = fn(params, banks, inputs, cfg=cfg)
    ready = fn(params, model.prepare_banks(params, banks, cfg), inputs, cfg=cfg)
    for x, y in zip(jax.tree.leaves(raw[:2]), jax.tree.leaves(ready[:2])):
        np.testing.assert_array_equal(x, y)


def test_overrides_parse_literals_and_refuse_typos():
    cfg = tiny_config()
    ov = config_lib.parse_overrides(["train.seed=3", "intent.selection='facility'",
                                     "train.lr_schedule=linear", "intent.omega=(8.0, 7.0, 6.0)",
                                     " intent.use_prior = False"])
    assert ov == {"train.seed": 3, "intent.selection": "facility", "train.lr_schedule": "linear",
                  "intent.omega": (8.0, 7.0, 6.0), "intent.use_prior": False}
    new = config_lib.replace(cfg, **ov)
    assert (new.train.seed, new.intent.selection, new.intent.use_prior) == (3, "facility", False)
    assert new.model == cfg.model
    with pytest.raises(ValueError, match="KEY=VALUE"):
        config_lib.parse_overrides(["train.seed"])
    with pytest.raises(ValueError, match="no field 'sed'"):
        config_lib.replace(cfg, **config_lib.parse_overrides(["train.sed=3"]))
    with pytest.raises(ValueError, match="use_prior holds bool"):     # a typo is not a string
        config_lib.replace(cfg, **config_lib.parse_overrides(["intent.use_prior=Flase"]))
