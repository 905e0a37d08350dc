"""The shipped checkpoints: each loads (checksums verified) and predicts on the current JAX stack;
a damaged copy is refused with one error naming the checkpoint and the array."""
from __future__ import annotations

import hashlib
import shutil
from pathlib import Path

import jax
import numpy as np
import pytest

from dpiu_jax import model
from dpiu_jax.data import iterate_batches, load_split
from dpiu_jax.models import load_checkpoint
from dpiu_jax.model_files import size_mb
from dpiu_jax import checkpoint
from helpers import largest_data_file, xor_middle

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = sorted(p.name for p in (ROOT / "checkpoints").iterdir() if p.is_dir())


MAX_MB = 10.0     # issue 13: a shipped model directory stays under 10 MB


def test_shipped_checkpoints_fit_the_size_limit():
    sizes = {d: size_mb(ROOT / "checkpoints" / d) for d in SHIPPED}
    too_big = {d: round(mb, 1) for d, mb in sizes.items() if mb > MAX_MB}
    assert len(sizes) == 7, f"expected the seven shipped models, found {sorted(sizes)}"
    assert not too_big, f"over {MAX_MB} MB: {too_big}"


def test_checksums_match_hashlib_and_see_every_change():
    a = np.arange(12, dtype=np.float32).reshape(3, 4)
    tree = {"w": a, "b": [np.zeros(2, np.int8)]}
    sums = checkpoint.checksums(tree)
    ref = hashlib.sha256(b"<f4(3, 4)" + a.tobytes()).hexdigest()
    assert sums["['w']"] == ref
    changed = a.copy()
    changed[1, 2] += 1
    for other in (changed, a.astype(np.float16), a.reshape(4, 3)):  # any element, cast, shape
        assert checkpoint.checksums({"w": other})["['w']"] != ref
    checkpoint.verify("x", tree, sums)              # intact: no error
    with pytest.raises(checkpoint.CheckpointError, match=r"x: array \['w'\] is damaged"):
        checkpoint.verify("x", {"w": changed, "b": tree["b"]}, sums)


def test_shipped_checkpoints_record_checksums():
    for d in SHIPPED:
        raw = (checkpoint.model_dir(ROOT / "checkpoints" / d))
        meta_files = list(raw.glob("*/meta/metadata"))
        assert len(meta_files) == 1, d
        assert checkpoint.CHECKSUMS in meta_files[0].read_text(), d


@pytest.mark.slow
@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_checkpoint_loads_and_predicts(name, data_root):
    cfg, params, banks, meta = load_checkpoint(ROOT / "checkpoints" / name)
    samples = load_split(cfg.data.dataset, "test", data_root, cfg.data)
    batch = next(iterate_batches(samples, 8))
    pred = jax.jit(model.predict, static_argnames=("cfg", "k"))(
        params, banks, batch, jax.random.key(0), cfg=cfg, k=20)
    b = batch.obs.shape[0]
    assert pred.traj.shape == (b, 20, cfg.data.t_pred, 2)
    assert np.isfinite(np.asarray(pred.traj)).all()
    np.testing.assert_allclose(np.asarray(pred.probs).sum(-1), 1.0, rtol=1e-4)
    # the last point of every trajectory is its intention (eq. 22), in world units
    np.testing.assert_allclose(pred.traj[:, :, -1], pred.intentions, rtol=1e-4, atol=1e-3)


@pytest.mark.parametrize("name", SHIPPED)
def test_saved_parameter_shapes_are_those_of_the_config(name):
    """`load_checkpoint` restores with the shapes read from the checkpoint itself: they must be
    the ones its config builds (same tree, shapes and dtypes as `model.init_params`)."""
    import functools

    from dpiu_jax import config as config_lib
    path = ROOT / "checkpoints" / name
    cfg = config_lib.from_dict(checkpoint.read_model_meta(path)["config"])
    ref = jax.eval_shape(functools.partial(model.init_params, cfg=cfg), jax.random.key(0))
    got = checkpoint.saved_params_like(path)
    assert {"ae", "addr", "gen"} <= set(got) <= set(ref)     # "disc" only in older checkpoints
    ref = {k: v for k, v in ref.items() if k in got}
    assert jax.tree_util.tree_structure(got) == jax.tree_util.tree_structure(ref)
    for a, b in zip(jax.tree.leaves(got), jax.tree.leaves(ref)):
        assert (a.shape, a.dtype) == (b.shape, b.dtype)


def test_damaged_checkpoint_is_refused(tmp_path):
    src = ROOT / "checkpoints" / "apolloscape"
    dst = tmp_path / "apolloscape"
    shutil.copytree(src, dst)
    xor_middle(largest_data_file(dst))
    with pytest.raises(checkpoint.CheckpointError) as e:
        load_checkpoint(dst)
    msg = str(e.value)
    assert str(dst) in msg and "is damaged" in msg, msg
    assert "['params']" in msg or "['banks']" in msg, msg          # names the array
    load_checkpoint(src)                                         # the original still loads


def test_retrained_table_vi_rows_are_the_recipe_with_one_part_off():
    """scripts/ablation_args.py: a retrained row trains the dataset's own recipe with the part
    off (no --set of any recipe field but the part, the window and, without the inclination
    the chain stage trains, the chain runs)."""
    import importlib.util
    spec = importlib.util.spec_from_file_location("ablation_args", ROOT / "scripts" / "ablation_args.py")
    ab = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(ab)

    def sets(argv):
        return [argv[i + 1] for i, a in enumerate(argv) if a == "--set"]

    assert sets(ab.args("sdd", "no_dropout", "train")) == ["train.init_stage='addr_warm'",
                                                          "intent.use_dropout=False"]
    assert sets(ab.args("sdd", "no_inclination", "train"))[-2:] == ["intent.use_inclination=False",
                                                                   "train.chain=()"]
    assert ab.args("univ", "no_multiscale", "train") == ["--dataset", "univ", "--set", "model.windows=(8,)"]
    assert ab.args("sdd", "no_dropout", "off") == ["intent.use_dropout=False"]
