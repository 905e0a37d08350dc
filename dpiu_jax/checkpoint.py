"""Orbax checkpoints: the resumable run state and the exported (shipped) model.

Layout of a workdir:
  ckpt/<n>/      resumable run states (every train state, banks, JSON meta), atomic, last 2 kept
  model/<n>/     the exported model: best inference params (no discriminator) + memory banks
                 (float16 or int8, `memory.store_dtype`) + JSON meta
  config.json    the resolved config; metrics.jsonl, the training log
"""
from __future__ import annotations

import errno
import functools
import hashlib
import json
import os
import importlib.metadata
import platform
import shutil
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import orbax.checkpoint as ocp

from dpiu_jax.model_files import model_dir


class CheckpointError(Exception):
    """A checkpoint that is missing, incomplete or incompatible with the code or config."""


def _disk_full(e: BaseException) -> bool:
    """Whether `e` (or what caused it) is a full disk: ENOSPC, or tensorstore's words for it."""
    while e is not None:
        if getattr(e, "errno", None) == errno.ENOSPC or "No space left on device" in str(e):
            return True
        e = e.__cause__ or e.__context__
    return False


PACKAGES = ("jax", "jaxlib", "flax", "optax", "orbax-checkpoint", "chex", "numpy", "dpiu-jax")


def versions() -> dict:
    out = {"python": platform.python_version()}
    for p in PACKAGES:
        try:
            out[p] = importlib.metadata.version(p)
        except importlib.metadata.PackageNotFoundError:
            out[p] = None
    return out


def _abstract(tree):
    return jax.tree.map(ocp.utils.to_shape_dtype_struct, tree)


DATA_FILE_BYTES = 8 << 20
CHECKSUMS = "array_sha256"      # meta key: {array path: sha256 of its bytes, dtype and shape}


def checksums(tree) -> dict[str, str]:
    """sha256 of every array of a pytree, keyed by its path (`jax.tree_util.keystr`). The hash
    covers dtype, shape and the C-order bytes, so any changed element, float cast or reshape
    shows; integer and bool arrays are hashed as int64 (their values, whatever their width)."""
    out = {}
    for path, leaf in jax.tree_util.tree_leaves_with_path(tree):
        a = np.asarray(leaf)
        if a.dtype.kind in "biu":   # integer counters may come back wider (Python int -> int64)
            a = a.astype(np.int64)
        a = np.ascontiguousarray(a)
        h = hashlib.sha256(f"{a.dtype.str}{a.shape}".encode())
        h.update(a.tobytes())
        out[jax.tree_util.keystr(path)] = h.hexdigest()
    return out


def verify(where: str, tree, expected: dict[str, str]) -> None:
    """Raise CheckpointError naming `where` and the first array whose checksum differs."""
    got = checksums(tree)
    missing = sorted(set(expected) - set(got))
    if missing:
        raise CheckpointError(f"{where}: array {missing[0]} recorded in the metadata is missing")
    for name, digest in got.items():
        if name in expected and expected[name] != digest:
            raise CheckpointError(
                f"{where}: array {name} is damaged (its sha256 differs from the one recorded "
                "when it was saved); restore the checkpoint from a clean copy")


class Manager:
    """Thin wrapper over `ocp.CheckpointManager` saving `Composite(state=..., meta=...)`."""

    def __init__(self, directory: str | Path, max_to_keep: int = 2):
        self.directory = Path(directory).absolute()
        # Synchronous saves: every save is waited for anyway, and orbax's asynchronous commit
        # threads give up after a wall-clock timeout (1200 s), which a process suspended in
        # the middle of a save (SIGSTOP, a laptop's sleep) exceeds, killing the training.
        self._mngr = ocp.CheckpointManager(
            self.directory, options=ocp.CheckpointManagerOptions(
                max_to_keep=max_to_keep, create=True, enable_async_checkpointing=False))

    def latest(self) -> int | None:
        return self._mngr.latest_step()

    def save(self, step: int, state: Any, meta: dict) -> None:
        """Save `state` with `meta` (JSON) plus the sha256 of every array (`CHECKSUMS`)."""
        meta = {**meta, CHECKSUMS: checksums(state)}
        # OCDBT data files of at most ~DATA_FILE_BYTES each (a larger single array still gets
        # its own file), so that no shipped checkpoint file grows with the bank size.
        try:
            self._mngr.save(step, args=ocp.args.Composite(
                state=ocp.args.PyTreeSave(state, ocdbt_target_data_file_size=DATA_FILE_BYTES),
                meta=ocp.args.JsonSave(meta)), force=True)
            self._mngr.wait_until_finished()
        except Exception as e:
            if not _disk_full(e):
                raise
            self._disk_full_error(step, state)

    def _disk_full_error(self, step: int, state: Any):
        """Remove the half-written checkpoint and raise one line: where, how much is needed."""
        for tmp in self.directory.glob(f"{step}.orbax-checkpoint-tmp*"):
            shutil.rmtree(tmp, ignore_errors=True)
        need = sum(np.asarray(a).nbytes for a in jax.tree.leaves(state)) / 2**20
        free = shutil.disk_usage(self.directory).free / 2**20
        last = self.latest()
        kept = (f"the last good checkpoint ({self.directory}/{last}) is kept: free some space "
                "and run the same command again to resume from it") if last is not None else \
            "no checkpoint was written yet"
        raise CheckpointError(f"the disk holding {self.directory} is full: checkpoint {step} "
                              f"needs about {need:.1f} MiB, {free:.1f} MiB are free; {kept}")

    def restore(self, like: Any, step: int | None = None, numpy: bool = False
                ) -> tuple[Any, dict]:
        """(state shaped like `like`, meta); `numpy`: the arrays as host numpy arrays."""
        step = self.latest() if step is None else step
        if step is None:
            raise CheckpointError(f"{self.directory}: no checkpoint found")
        try:
            abstract = _abstract(like)
            if numpy:
                args = jax.tree.map(lambda a: ocp.RestoreArgs(restore_type=np.ndarray, dtype=a.dtype),
                                    abstract)
            else:
                args = ocp.checkpoint_utils.construct_restore_args(abstract)
            r = self._mngr.restore(step, args=ocp.args.Composite(
                state=ocp.args.PyTreeRestore(abstract, restore_args=args),
                meta=ocp.args.JsonRestore()))
        except Exception as e:  # orbax raises many types; report one clear error
            raise CheckpointError(
                f"{self.directory}/{step}: cannot be read ({type(e).__name__}: {str(e)[:300]}). "
                "It may be incomplete, from another config, or from an incompatible version.") from None
        meta = dict(r["meta"])
        expected = meta.pop(CHECKSUMS, None)
        if expected is not None:   # checkpoints written before checksums existed have none
            verify(f"{self.directory}/{step}", r["state"], expected)
        return r["state"], meta

    def restore_meta(self, step: int | None = None) -> dict:
        step = self.latest() if step is None else step
        if step is None:
            raise CheckpointError(f"{self.directory}: no checkpoint found")
        try:
            meta = self._mngr.restore(step, args=ocp.args.Composite(meta=ocp.args.JsonRestore()))["meta"]
        except Exception as e:
            raise CheckpointError(f"{self.directory}/{step}: metadata cannot be read ({e})") from None
        return {k: v for k, v in meta.items() if k != CHECKSUMS}

    def close(self) -> None:
        self._mngr.close()


def cast_banks(banks, dtype):
    """Cast the float arrays of the memory banks (keys, values, starts, dests) to dtype."""
    return jax.tree.map(lambda x: x.astype(dtype) if jnp.issubdtype(x.dtype, jnp.floating) else x, banks)


def int8_rows(x):
    """[n, D] float -> (int8 [n, D], float16 scale [n]) with x ~ q * scale (per-row max-abs)."""
    s = (jnp.max(jnp.abs(x), axis=1) / 127).astype(jnp.float16)
    s = jnp.where(s == 0, jnp.float16(1), s)
    q = jnp.clip(jnp.round(x / s.astype(jnp.float32)[:, None]), -127, 127).astype(jnp.int8)
    return q, s


def encode_banks(banks, store_dtype: str):
    """The banks as stored in a model checkpoint: float arrays cast to `store_dtype`
    ('float32', 'float16'), or with 'int8' the keys and values as int8 with one float16 scale
    per row ({"keys", "key_scale", "values", "value_scale"} replacing the two arrays; starts and
    destinations float16)."""
    if store_dtype != "int8":
        return cast_banks(banks, jnp.dtype(store_dtype))
    out = []
    for b in banks:
        kq, ks = int8_rows(jnp.asarray(b.keys, jnp.float32))
        vq, vs = int8_rows(jnp.asarray(b.values, jnp.float32))
        out.append({"keys": kq, "key_scale": ks, "values": vq, "value_scale": vs,
                    "starts": jnp.asarray(b.starts, jnp.float16),
                    "dests": jnp.asarray(b.dests, jnp.float16), "valid": b.valid})
    return tuple(out)


def decode_banks(stored, store_dtype: str, like_banks):
    """Inverse of `encode_banks`, on the host: float32 numpy `memory.Bank`s (of the type of
    `like_banks`). The casts are exact and the int8 rows take one float32 product each, the
    same bits as on the device."""
    f32 = lambda x: np.asarray(x, np.float32)
    if store_dtype != "int8":
        return tuple(type(lb)(*(f32(x) if np.issubdtype(np.asarray(x).dtype, np.floating)
                                else np.asarray(x) for x in b))
                     for b, lb in zip(stored, like_banks))
    return tuple(type(lb)(f32(d["keys"]) * f32(d["key_scale"])[:, None],
                          f32(d["values"]) * f32(d["value_scale"])[:, None],
                          f32(d["starts"]), f32(d["dests"]), np.asarray(d["valid"], bool))
                 for d, lb in zip(stored, like_banks))


def as_stored(banks, store_dtype: str):
    """The banks as a model checkpoint stores and loads them (`encode_banks`, then
    `decode_banks`): what evaluate.py retrieves from, for a trainer that validates what it
    will ship. Float32 numpy `memory.Bank`s."""
    return decode_banks(encode_banks(banks, store_dtype), store_dtype, banks)


TRAINING_ONLY = ("disc",)     # parameters a model checkpoint leaves out: inference never uses them


def save_model(path: str | Path, params: dict, banks: tuple, meta: dict, store_dtype: str) -> None:
    """Write the exported model: the inference parameters (not `TRAINING_ONLY`'s), the banks
    encoded as `store_dtype`, the JSON meta and the checksums of every array."""
    m = Manager(model_dir_for_write(path), max_to_keep=1)
    step = (m.latest() or 0) + 1
    params = {k: v for k, v in params.items() if k not in TRAINING_ONLY}
    m.save(step, {"params": params, "banks": encode_banks(banks, store_dtype)}, meta)
    m.close()


def model_dir_for_write(path: str | Path) -> Path:
    return Path(path) / "model"


def load_model(path: str | Path, like_params: dict, like_banks: tuple, store_dtype: str):
    """Restore (params, banks as float32, meta) from a model directory or workdir, as host
    numpy arrays (like_params, like_banks: arrays or `jax.ShapeDtypeStruct`s)."""
    d = model_dir(path)
    if not d.is_dir():
        raise CheckpointError(f"{path}: no model checkpoint here (expected {d}/<step>/)")
    m = Manager(d, max_to_keep=1)
    like = {"params": like_params, "banks": jax.eval_shape(functools.partial(encode_banks, store_dtype=store_dtype), like_banks)}
    state, meta = m.restore(like, numpy=True)
    m.close()
    return state["params"], decode_banks(state["banks"], store_dtype, like_banks), meta


def _tuples(tree):
    """Orbax metadata lists every sequence as a list; the parameter trees hold tuples."""
    if isinstance(tree, dict):
        return {k: _tuples(v) for k, v in tree.items()}
    if isinstance(tree, (list, tuple)):
        return tuple(_tuples(v) for v in tree)
    return tree


def saved_params_like(path: str | Path) -> dict:
    """The parameter tree of a model checkpoint as `jax.ShapeDtypeStruct`s, read from the
    checkpoint's own array metadata (milliseconds, where tracing `model.init_params` for a
    template takes seconds). For a checkpoint restored with the config it was saved with."""
    d = model_dir(path)
    m = Manager(d, max_to_keep=1)
    step = m.latest()
    m.close()
    if step is None:
        raise CheckpointError(f"{path}: no model checkpoint here (expected {d}/<step>/)")
    try:
        md = ocp.PyTreeCheckpointHandler().metadata((d / str(step) / "state").absolute())
        tree = md.tree if hasattr(md, "tree") else md
        return _tuples(jax.tree.map(lambda a: jax.ShapeDtypeStruct(tuple(a.shape), a.dtype),
                                    dict(tree)["params"]))
    except Exception as e:  # orbax raises many types; report one clear error
        raise CheckpointError(f"{d}/{step}: array metadata cannot be read "
                              f"({type(e).__name__}: {str(e)[:300]})") from None


def rewrite_model_meta(path: str | Path, meta: dict) -> None:
    """Replace the metadata (JSON) of a model checkpoint's latest step atomically, keeping its
    array files and their recorded checksums: for inference settings, which no array depends on."""
    d = model_dir(path)
    m = Manager(d, max_to_keep=1)
    step = m.latest()
    m.close()
    target = d / str(step) / "meta" / "metadata"
    if step is None or not target.is_file():
        raise CheckpointError(f"{path}: no model metadata at {target}")
    old = json.loads(target.read_text())
    tmp = target.with_name("metadata.tmp")
    tmp.write_text(json.dumps({**meta, CHECKSUMS: old[CHECKSUMS]}))
    os.replace(tmp, target)


def read_model_meta(path: str | Path) -> dict:
    d = model_dir(path)
    if not d.is_dir():
        raise CheckpointError(f"{path}: no model checkpoint here (expected {d}/<step>/)")
    m = Manager(d, max_to_keep=1)
    meta = m.restore_meta()
    m.close()
    return meta


__all__ = ["CheckpointError", "Manager", "versions", "checksums", "verify", "save_model", "load_model", "read_model_meta", "saved_params_like", "TRAINING_ONLY",
           "model_dir", "cast_banks", "int8_rows", "encode_banks", "decode_banks"]
