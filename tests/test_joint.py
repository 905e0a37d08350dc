"""The joint stage (Section IV-B): all modules fine-tuned together through the intent chain."""
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from helpers import tiny_config
from dpiu_jax import config as config_lib
from dpiu_jax import models
from dpiu_jax.data import load_split
from dpiu_jax.data.batching import batch_from_samples
from dpiu_jax.train import loop, stages

# compiling the joint loss and its gradient takes about a minute on two cores: the slow tier
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def setup():
    """A fresh tiny model, its banks with every row's track, one batch and its tracks, and the
    joint loss with its gradient, jitted once (weights 0.5 / 2 / 3, no best-of-K term)."""
    cfg = config_lib.replace(tiny_config(), **{"train.chain": ({"epochs": 1, "weights": (1.0, 0.5, 0.0)},),
                                                "train.joint_weights": (0.5, 2.0, 3.0)})
    s = load_split("synthetic", "train", None, cfg.data)
    run = loop.fresh_run(cfg)
    sources = []
    banks, _ = loop.build_banks(cfg, run["ae"].params, s, sources=sources)
    tracks = loop.track_groups(s)
    bank_groups = tuple(np.concatenate([tracks[r], np.full(cfg.memory.capacity - len(r), -1)])
                        .astype(np.int32) for r in sources)
    idx = np.arange(cfg.train.batch_size)
    b = batch_from_samples(s, idx, cfg.train.batch_size)
    params = {k: run[k].params for k in ("ae", "addr", "gen")}
    disc = run["disc"].params

    def loss(p):
        inputs, fut, _ = stages.prepare(b, cfg)
        goal, z = stages._goal_and_noise(fut, jax.random.key(1), jax.random.key(2), cfg)
        return stages.joint_loss(p, disc, banks, bank_groups, inputs, fut, jnp.asarray(b.mask),
                                 tracks[idx], goal, z, jax.random.key(3), cfg)
    vg = jax.jit(jax.value_and_grad(loss, has_aux=True))
    return cfg, params, disc, banks, bank_groups, b, tracks[idx], vg


def test_joint_terms_are_the_stages_own_losses(setup):
    """The joint loss is w_ae L_ae + w_chain L_chain + w_gen L_gen, each term the value its own
    stage computes: the chain term on `chain_features` (the chain stage's precomputed path),
    the generator's on f_past of the full scale."""
    cfg, params, disc, banks, bank_groups, b, groups, vg = setup
    (total, (y, terms)), _ = vg(params)
    inputs, fut, _ = stages.prepare(b, cfg)
    mask = jnp.asarray(b.mask)
    data = stages.chain_features(params["ae"], banks, bank_groups, b, groups, cfg)
    ae = stages.ae_loss(params["ae"], inputs, fut, mask, cfg)
    chain, _ = stages.chain_loss(params["addr"], banks, data, fut[:, -1], mask,
                                 jax.random.key(3), cfg, stages.joint_chain_weights(cfg))
    gen, _ = stages.g_loss(y, disc, inputs.past, fut, mask, cfg)
    np.testing.assert_allclose([terms["ae_loss"], terms["chain_loss"], terms["gen_loss"]],
                               [ae, chain, gen], rtol=2e-5)
    np.testing.assert_allclose(total, 0.5 * ae + 2.0 * chain + 3.0 * gen, rtol=2e-5)


def test_the_joint_gradient_reaches_every_module_as_finite_differences_say(setup):
    """The joint gradient along a random direction of the full-scale autoencoder's weights
    (encoders and decoder) matches a central finite difference of the loss; the addressers
    (which only the chain term reaches) and the generator get gradients too."""
    cfg, params, disc, banks, bank_groups, b, groups, vg = setup
    _, g = vg(params)
    for part in ("addr", "gen"):
        assert any(np.abs(np.asarray(x)).max() > 0 for x in jax.tree.leaves(g[part]))
    rng = np.random.default_rng(0)
    d = jax.tree.map(lambda x: jnp.asarray(rng.normal(size=x.shape), x.dtype), params["ae"][0])
    along = sum(float(jnp.vdot(gx, dx)) for gx, dx in
                zip(jax.tree.leaves(g["ae"][0]), jax.tree.leaves(d)))
    assert abs(along) > 1e-4

    def shifted(eps):
        ae = list(params["ae"])
        ae[0] = jax.tree.map(lambda x, dx: x + eps * dx, params["ae"][0], d)
        return float(vg(dict(params, ae=tuple(ae)))[0][0])
    eps = 1e-3
    fd = (shifted(eps) - shifted(-eps)) / (2 * eps)
    np.testing.assert_allclose(along, fd, rtol=0.05, atol=1e-4)


def test_joint_stage_from_a_trained_model_resumes_exactly(trained, tmp_path, monkeypatch):
    """`--init-from` a trained model with only the joint stage: it changes the autoencoders,
    and a run "killed" after its 2nd and 4th save ends where an uninterrupted one does."""
    cfg = config_lib.replace(tiny_config(), **{"train.chain": (), "train.joint_epochs": 2,
                                                "train.joint_lr": 1e-3, "train.ckpt_every_steps": 2})
    ref = tmp_path / "ref"
    loop.train_and_evaluate(cfg, ref, progress=False, log=lambda *_: None, init_from=str(trained))
    original = loop.Trainer.save
    calls = {"n": 0}

    class Stop(Exception):
        pass

    def flaky_save(self):
        original(self)
        calls["n"] += 1
        if calls["n"] in (2, 4):
            raise Stop

    monkeypatch.setattr(loop.Trainer, "save", flaky_save)
    for _ in range(3):
        try:
            loop.train_and_evaluate(cfg, tmp_path / "res", progress=False, log=lambda *_: None,
                                    init_from=str(trained))
            break
        except Stop:
            pass
    assert calls["n"] > 4
    _, p1, b1, m1 = models.load_checkpoint(ref)
    _, p2, b2, _ = models.load_checkpoint(tmp_path / "res")
    assert "joint" in m1["seconds"] and "joint" in m1["best"]
    recs = [json.loads(x) for x in (ref / "metrics.jsonl").read_text().splitlines()]
    joint = [r for r in recs if r.get("stage") == "joint"]
    assert [r["epoch"] for r in joint] == [0, 1, 2]             # the start competes, then 2 epochs
    assert all(np.isfinite(r["val_score"]) for r in joint)
    assert all(np.isfinite(r["train_loss"]) for r in joint[1:])
    for x, y in zip(jax.tree.leaves((p1, b1)), jax.tree.leaves((p2, b2))):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-5, atol=1e-6)
