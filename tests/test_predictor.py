"""`dpiu_jax.Predictor` and `dpiu_jax.compile_cache`: equal to model.predict on the shipped SDD
model, padding never changes a real row, one trace per (bucket, k), neighbour selection, and
the cache folder rules (in a subprocess: the test process's JAX config is left alone), traced
programs kept across processes (`compile_cache.program`)."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import jax
import numpy as np
import pytest

from helpers import largest_data_file, random_batch, random_model, xor_middle
from dpiu_jax import compile_cache, model
from dpiu_jax import models
from dpiu_jax.predictor import BUCKETS, Predictor, select_neighbours

ROOT = Path(__file__).resolve().parents[1]

CACHE_SCRIPT = """
import json, os, sys
import dpiu_jax.memory
out = {"orbax_on_import": any(m.startswith("orbax") for m in sys.modules)}
from dpiu_jax import Predictor
import jax
out["dir_after_import"] = jax.config.jax_compilation_cache_dir
from dpiu_jax import compile_cache
tmp = sys.argv[1]
def compile_into(path, n):
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0)   # cache even tiny ones
    jax.jit(lambda x: x * n + 1)(jax.numpy.ones(n)).block_until_ready()
    return sum(len(f) for _, _, f in os.walk(path)) if os.path.isdir(path) else 0
os.environ["XDG_CACHE_HOME"] = os.path.join(tmp, "xdg")
out["xdg"] = compile_cache.enable()
out["thresholds"] = [jax.config.jax_persistent_cache_min_compile_time_secs,
                     jax.config.jax_persistent_cache_min_entry_size_bytes]
out["xdg_files"] = compile_into(out["xdg"], 3)
os.environ["DPIU_JAX_CACHE"] = os.path.join(tmp, "env")
out["env"] = compile_cache.enable()
out["env_files"] = compile_into(out["env"], 4)
out["arg"] = compile_cache.enable(os.path.join(tmp, "arg"))
os.environ["DPIU_JAX_CACHE"] = "0"
out["off"] = compile_cache.enable()
out["dir_after_off"] = jax.config.jax_compilation_cache_dir
out["programs_after_off"] = compile_cache.programs_dir()
print(json.dumps(out))
"""


def _tiny_predictor():
    """The tiny test config with random parameters (shapes from eval_shape: no eager init)
    and random banks."""
    cfg, params, banks = random_model()
    return Predictor(cfg, params, banks)


@pytest.fixture(scope="module")
def sdd(data_root, tmp_path_factory):
    """The shipped SDD Predictor, the first 8 test samples as a Batch, and model.predict on it.

    A persistent cache in a temporary folder makes the second compilation of the same program
    (Predictor's jit after the reference jit) a cache hit; JAX's settings are restored after."""
    from dpiu_jax.data import iterate_batches, load_split
    from jax.experimental.compilation_cache import compilation_cache as cc
    names = ("jax_compilation_cache_dir", "jax_persistent_cache_min_compile_time_secs",
             "jax_persistent_cache_min_entry_size_bytes")
    old = {n: getattr(jax.config, n) for n in names}
    try:
        p = Predictor.load(ROOT / "checkpoints" / "sdd", compile_cache=tmp_path_factory.mktemp("cache"))
        batch = next(iterate_batches(load_split("sdd", "test", data_root, p.cfg.data), 8))
        ref = jax.jit(model.predict, static_argnames=("cfg", "k"))(
            p.params, p.banks, batch, jax.random.key(7), cfg=p.cfg, k=20)
        yield p, batch, [np.asarray(x) for x in ref]
    finally:
        for n, v in old.items():
            jax.config.update(n, v)
        cc.reset_cache()


@pytest.mark.slow
def test_sdd_equals_model_predict_and_padding_changes_no_row(sdd):
    p, b, ref = sdd
    out = p.predict(b.obs, b.nbr, b.nbr_mask, k=20, key=jax.random.key(7))
    assert out.traj.shape == (8, 20, 12, 2) and out.intentions.shape == (8, 20, 2)
    for got, want in zip(out, ref):
        np.testing.assert_array_equal(got, want)           # same program, same key: bit-equal
    # 5 agents are padded to the bucket of 8 (copies of agent 0, mask False): the real rows
    # equal those of the batch of 8 real agents, because rows never interact and the random
    # draws are row-separable.
    out5 = p.predict(b.obs[:5], b.nbr[:5], b.nbr_mask[:5], k=20, key=jax.random.key(7))
    for got, want in zip(out5, ref):
        np.testing.assert_array_equal(got, want[:5])
    # more neighbours than max_neighbors: the nearest valid ones are kept, in loader order
    extra = np.full((8, 5, 8, 2), 1e4, np.float32)
    nbr = np.concatenate([b.nbr, extra], 1)
    mask = np.concatenate([b.nbr_mask, np.zeros((8, 5), bool)], 1)
    for got, want in zip(p.predict(b.obs, nbr, mask, k=20, key=jax.random.key(7)), ref):
        np.testing.assert_array_equal(got, want)
    np.testing.assert_allclose(out.probs.sum(-1), 1.0, rtol=1e-5)
    assert dict(p.traces) == {(8, 20): 1}


@pytest.mark.slow
def test_one_trace_per_bucket_and_chunks_of_64():
    p = _tiny_predictor()
    k, t_obs, n_nbr = 6, p.cfg.data.t_obs, p.cfg.data.max_neighbors
    b = random_batch(np.random.default_rng(0), b=200, n=n_nbr + 2, n_valid=n_nbr - 1)
    key = jax.random.key(3)
    for n in (1, 2, 3, 5, 9, 17, 33, 64, 80, 1, 3, 9, 33, 80):
        out = p.predict(b.obs[:n], b.nbr[:n], b.nbr_mask[:n], k=k, key=key)
        assert out.traj.shape == (n, k, p.cfg.data.t_pred, 2)
        assert out.probs.shape == (n, k) and out.intentions.shape == (n, k, 2)
    assert dict(p.traces) == {(s, k): 1 for s in BUCKETS}
    full = p.predict(b.obs, b.nbr, b.nbr_mask, k=k, key=key)          # chunks 3 x 64 + 8
    for c in range(4):
        rows = slice(64 * c, 64 * (c + 1))
        part = p.predict(b.obs[rows], b.nbr[rows], b.nbr_mask[rows], k=k,
                         key=key if c == 0 else jax.random.fold_in(key, c))
        for f, h in zip(full, part):
            np.testing.assert_array_equal(f[rows], h)
    assert dict(p.traces) == {(s, k): 1 for s in BUCKETS}
    empty = p.predict(np.zeros((0, t_obs, 2)), k=k)
    assert empty.traj.shape == (0, k, p.cfg.data.t_pred, 2)
    with pytest.raises(ValueError, match="past must be"):
        p.predict(np.zeros((2, t_obs + 1, 2)), k=k)
    with pytest.raises(ValueError, match="neighbours must be"):
        p.predict(np.zeros((2, t_obs, 2)), np.zeros((3, 1, t_obs, 2)), k=k)
    with pytest.raises(ValueError, match="k = 20 futures asked for, but this model gives 1 to 6"):
        p.predict(np.zeros((2, t_obs, 2)))


def test_select_neighbours_pads_or_keeps_the_nearest():
    past = np.zeros((1, 3, 2))
    nbr = np.zeros((1, 4, 3, 2))
    nbr[0, :, -1, 0] = [5.0, 1.0, 0.5, 1.0]                  # distances at the last step
    mask = np.array([[True, True, False, True]])
    got, m = select_neighbours(past, nbr, mask, 2)            # nearest valid, ties in order
    np.testing.assert_array_equal(got[0, :, -1, 0], [1.0, 1.0])
    np.testing.assert_array_equal(m, [[True, True]])
    got, m = select_neighbours(past, nbr, mask, 6)            # kept as given, zero rows appended
    np.testing.assert_array_equal(got[0, :4], nbr[0])
    assert got.shape == (1, 6, 3, 2) and not got[0, 4:].any()
    np.testing.assert_array_equal(m, [[True, True, False, True, False, False]])


def test_compile_cache_folders_and_no_change_on_import(tmp_path, monkeypatch):
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    monkeypatch.delenv("XDG_CACHE_HOME", raising=False)
    assert compile_cache.default_dir() == tmp_path / "home" / ".cache" / "dpiu-jax" / "jax-cache"
    drop = ("DPIU_JAX_CACHE", "XDG_CACHE_HOME", "JAX_COMPILATION_CACHE_DIR",
            "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES")
    env = {k: v for k, v in os.environ.items() if k not in drop}
    env.update(PYTHONPATH=str(ROOT), JAX_PLATFORMS="cpu", HOME=str(tmp_path / "home"))
    r = subprocess.run([sys.executable, "-c", CACHE_SCRIPT, str(tmp_path)], env=env, cwd=tmp_path,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert not out["orbax_on_import"] and out["dir_after_import"] is None
    assert out["xdg"] == str(tmp_path / "xdg" / "dpiu-jax" / "jax-cache")
    assert out["thresholds"] == [compile_cache.MIN_COMPILE_SECONDS, -1]
    assert out["xdg_files"] > 0 and out["env_files"] > 0     # the second folder took effect
    assert out["env"] == str(tmp_path / "env") and out["arg"] == str(tmp_path / "arg")
    assert out["off"] is None and out["dir_after_off"] == str(tmp_path / "arg")
    assert out["programs_after_off"] is None
    assert not (tmp_path / "home").exists()
    env["JAX_COMPILATION_CACHE_DIR"] = str(tmp_path / "jax")     # a folder JAX was given wins
    r = subprocess.run([sys.executable, "-c", "from dpiu_jax import compile_cache as c; "
                        "print(c.enable())"], env=env, cwd=tmp_path, capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0 and r.stdout.strip() == str(tmp_path / "jax"), r.stderr[-2000:]


@pytest.fixture
def program_cache(tmp_path):
    """compile_cache.enable at a temporary folder; JAX's settings and the module's restored."""
    from jax.experimental.compilation_cache import compilation_cache as cc
    names = ("jax_compilation_cache_dir", "jax_persistent_cache_min_compile_time_secs",
             "jax_persistent_cache_min_entry_size_bytes")
    old = {n: getattr(jax.config, n) for n in names}, compile_cache._programs
    compile_cache.enable(tmp_path / "cache")
    try:
        yield compile_cache.programs_dir()
    finally:
        for n, v in old[0].items():
            jax.config.update(n, v)
        compile_cache._programs = old[1]
        cc.reset_cache()


@pytest.mark.slow
def test_programs_are_traced_once_per_machine_and_give_the_same_bits(program_cache):
    """A second Predictor (as a new process would) runs the program the first one exported,
    without tracing, bit for bit (that the exported program equals jax.jit(model.predict):
    test_sdd_equals_model_predict..., whose fixture turns the cache on); a damaged program file is exported again; another k or
    another config is another program."""
    b = random_batch(np.random.default_rng(1), b=5, n=4, n_valid=2)
    key = jax.random.key(5)
    first = _tiny_predictor()
    ref = first.predict(b.obs, b.nbr, b.nbr_mask, k=6, key=key)
    assert dict(first.traces) == {(8, 6): 1}
    files = sorted(program_cache.glob("predict-*.jaxexport"))
    assert len(files) == 1
    second = _tiny_predictor()
    got = second.predict(b.obs, b.nbr, b.nbr_mask, k=6, key=key)
    assert dict(second.traces) == {}                               # loaded, not traced
    for x, y in zip(got, ref):
        np.testing.assert_array_equal(x, y)
    files[0].write_bytes(b"damaged")
    third = _tiny_predictor()
    for x, y in zip(third.predict(b.obs, b.nbr, b.nbr_mask, k=6, key=key), ref):
        np.testing.assert_array_equal(x, y)
    assert dict(third.traces) == {(8, 6): 1} and files[0].stat().st_size > 100
    third.predict(b.obs, b.nbr, b.nbr_mask, k=4, key=key)
    assert len(list(program_cache.glob("predict-*.jaxexport"))) == 2
    assert not list(program_cache.glob(".*tmp"))                  # nothing half-written left


@pytest.mark.slow
def test_prepared_models_are_read_back_bit_for_bit_and_never_hide_damage(program_cache, tmp_path,
                                                                         monkeypatch):
    """`compile_cache.prepared_model` (`Predictor.load`, evaluate.py): the first load writes the
    restored parameters and prepared banks, a second reads them back without orbax and equals
    `load_checkpoint` + `ready_banks` bit for bit; a damaged cache file is rebuilt; a damaged
    checkpoint file misses the cache and is refused as without it."""
    import shutil

    from dpiu_jax import evaluation
    from dpiu_jax.predictor import load_prepared
    from dpiu_jax import checkpoint
    ckpt = tmp_path / "apolloscape"
    shutil.copytree(ROOT / "checkpoints" / "apolloscape", ckpt)
    cfg, params, banks, meta = models.load_checkpoint(ckpt)
    ref = jax.device_get((params, evaluation.ready_banks(params, banks, cfg)))
    prepared = program_cache.parent / "dpiu-models"

    def same(got):
        g_cfg, g_params, g_banks, g_meta = got
        assert g_cfg == cfg and g_meta == meta and isinstance(g_banks[0], model.ReadyBank)
        g = jax.device_get((g_params, g_banks))
        assert jax.tree.structure(g) == jax.tree.structure(ref)
        for a, b in zip(jax.tree.leaves(g), jax.tree.leaves(ref)):
            assert a.dtype == b.dtype and a.shape == b.shape
            np.testing.assert_array_equal(a, b)

    same(load_prepared(ckpt))                                      # built, then written
    (cached,) = prepared.glob("*.pkl")
    with monkeypatch.context() as m:                               # read back: no checkpoint read
        m.setattr(models, "load_resolved", lambda *a, **k: pytest.fail("restored again"))
        same(load_prepared(ckpt))
    xor_middle(cached)                                             # damaged cache: rebuilt
    same(load_prepared(ckpt))
    assert list(prepared.glob("*.pkl")) == [cached] and not list(prepared.glob(".*tmp"))
    xor_middle(largest_data_file(ckpt))                            # damaged checkpoint: refused
    with pytest.raises(checkpoint.CheckpointError, match="is damaged"):
        load_prepared(ckpt)
