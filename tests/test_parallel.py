"""Data parallelism: a 4-device Auto mesh gives the same losses and parameters as 1 device
(autoencoder, cGAN, chain- and joint-stage steps).

The comparison runs in a subprocess (this file run as a script) because the number of
simulated CPU devices must be fixed before JAX initialises its backend.
"""
import functools
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
N_DEV = 4
STEPS = 3


def _worker() -> dict:
    import jax
    import numpy as np

    from dpiu_jax import configs
    from dpiu_jax.data import iterate_batches, load_split
    from dpiu_jax.data.batching import batch_from_samples, epoch_batches
    from dpiu_jax.train import loop, parallel, stages

    assert jax.device_count() == N_DEV, jax.devices()
    cfg = configs.load("test")
    samples = load_split("synthetic", "train", None, cfg.data)
    rows = [next(epoch_batches(len(samples), cfg.train.batch_size, shuffle=True, seed=0, epoch=e))
            for e in range(STEPS)]
    batches = [batch_from_samples(samples, idx, cfg.train.batch_size) for idx in rows]
    assert len(batches) == STEPS

    def run(mesh):
        ae = jax.jit(functools.partial(stages.ae_step, cfg=cfg))
        gan = jax.jit(functools.partial(stages.gan_step, cfg=cfg))
        chain = jax.jit(functools.partial(stages.chain_step, cfg=cfg))
        joint = jax.jit(functools.partial(stages.joint_step, cfg=cfg))
        if mesh is not None:
            ae, gan = parallel.data_parallel(ae, mesh), parallel.data_parallel(gan, mesh)
            chain = parallel.data_parallel(chain, mesh)
            joint = parallel.data_parallel(joint, mesh)
        st = loop.fresh_run(cfg)
        if mesh is not None:
            st = parallel.replicate(st, mesh)
        key = jax.random.key(0)
        ae_losses, gan_losses, chain_losses = [], [], []
        a = st["ae"]
        for i, b in enumerate(batches):
            a, loss = ae(a, b, jax.random.fold_in(key, i))
            ae_losses.append(float(loss))
        g, d = st["gen"], st["disc"]
        for i, b in enumerate(batches):
            g, d, logs = gan(g, d, a.params, b, jax.random.fold_in(key, 100 + i))
            gan_losses.append([float(logs[k]) for k in ("g_loss", "d_loss", "traj_loss")])
        # the chain stage: addresser updates through the intent chain on leave-one-out data
        sources = []
        banks, _ = loop.build_banks(cfg, a.params, samples, sources=sources)
        tracks = loop.track_groups(samples)
        bank_groups = tuple(np.concatenate([tracks[src], np.full(cfg.memory.capacity - len(src), -1)])
                            .astype(np.int32) for src in sources)
        feats = jax.jit(functools.partial(stages.chain_features, cfg=cfg))
        c = st["addr"]
        for i, (b, idx) in enumerate(zip(batches, rows)):
            data = feats(a.params, banks, bank_groups, b, tracks[idx])
            c, loss, terms = chain(c, banks, b, data, jax.random.fold_in(key, 200 + i))
            chain_losses.append([float(loss)] + [float(t) for t in terms])
        # the joint stage: every module at once, leave-one-out candidates decoded in the step
        jg = stages.make_state({"ae": a.params, "addr": c.params, "gen": g.params}, 1e-3, 1.0)
        jd = stages.make_state(d.params, 1e-3, 1.0)
        if mesh is not None:
            jg, jd = parallel.replicate(jg, mesh), parallel.replicate(jd, mesh)
        for i, (b, idx) in enumerate(zip(batches, rows)):
            jg, jd, logs = joint(jg, jd, banks, bank_groups, b, stages.Tracks(tracks[idx]),
                                 jax.random.fold_in(key, 300 + i))
            chain_losses.append([float(logs[k]) for k in ("loss", "ae_loss", "chain_loss",
                                                           "gen_loss")])
        shard_info = None
        if mesh is not None:
            leaf = jax.tree.leaves(g.params)[0]
            shard_info = {"n_devices": len(leaf.sharding.device_set),
                          "replicated": bool(leaf.sharding.is_fully_replicated)}
        flat = [np.asarray(x).ravel() for x in jax.tree.leaves((a.params, g.params, d.params,
                                                                  c.params, jg.params, jd.params))]
        return ae_losses, gan_losses, chain_losses, np.concatenate(flat), shard_info

    l1, g1, c1, p1, _ = run(None)
    l4, g4, c4, p4, info = run(parallel.make_mesh(N_DEV))
    np.testing.assert_allclose(l4, l1, rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(g4, g1, rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(np.concatenate(c4), np.concatenate(c1), rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(p4, p1, rtol=1e-4, atol=1e-5)
    try:
        parallel.shard_batch(iterate_batches(samples, 30).__next__(), parallel.make_mesh(N_DEV))
        raise AssertionError("batch 30 on 4 devices should fail")
    except ValueError as e:
        assert "not divisible" in str(e)
    return {"ae": l1, "gan": g1, "chain": c1, "max_param_diff": float(np.abs(p4 - p1).max()),
            "n_params": int(p1.size), "sharding": info}


@pytest.mark.slow
def test_mesh_matches_single_device():
    env = dict(os.environ, XLA_FLAGS=f"--xla_force_host_platform_device_count={N_DEV}",
               JAX_PLATFORMS="cpu", PYTHONPATH=str(ROOT))
    env.pop("JAX_NUM_CPU_DEVICES", None)
    r = subprocess.run([sys.executable, __file__], cwd=ROOT, env=env, capture_output=True,
                       text=True, timeout=900)   # a hang guard, not a speed check
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["sharding"] == {"n_devices": N_DEV, "replicated": True}
    assert len(out["ae"]) == STEPS and len(out["gan"]) == STEPS and len(out["chain"]) == 2 * STEPS
    assert out["max_param_diff"] < 1e-4


def test_mesh_errors():
    import jax

    from dpiu_jax.train import parallel
    with pytest.raises(ValueError, match="only"):
        parallel.make_mesh(jax.device_count() + 1)
    with pytest.raises(ValueError, match="at least one"):
        parallel.make_mesh(0)


if __name__ == "__main__":
    print(json.dumps(_worker()))
