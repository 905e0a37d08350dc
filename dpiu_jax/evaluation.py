"""Evaluation shell: run a model or a baseline over a split, report tables and JSON."""
from __future__ import annotations

import functools
import json
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from dpiu_jax import baselines, compile_cache, memory, metrics, model
from dpiu_jax.config import Config
from dpiu_jax.data import iterate_batches
from dpiu_jax.train import checkpoint, loop

EVAL_BATCH = 512


def load_checkpoint(path, cfg_override: Config | None = None):
    """(cfg, params, banks, meta) from a model directory or a training workdir. The banks
    come without their padding rows (`memory.trim`: same predictions, less work)."""
    from dpiu_jax import config as config_lib
    meta = checkpoint.read_model_meta(path)
    cfg = cfg_override or config_lib.from_dict(meta["config"])
    like = checkpoint.saved_params_like(path)   # the arrays' own shapes (tests/test_shipped.py)
    if cfg_override is not None:   # the given config's (an incompatible checkpoint fails to restore)
        full = jax.eval_shape(functools.partial(model.init_params, cfg=cfg), jax.random.key(0))
        like = {k: v for k, v in full.items() if k in like}   # older checkpoints hold "disc" too
    empty = jax.eval_shape(functools.partial(loop.empty_banks, cfg, exported=True))
    params, banks, meta = checkpoint.load_model(path, like, empty, cfg.memory.store_dtype)
    # host-side decoding and trimming, then one transfer (eager jnp ops would each compile)
    params, banks = jax.device_put((params, tuple(memory.trim(b) for b in banks)))
    return cfg, params, banks, meta


def ready_banks(params, banks, cfg: Config) -> tuple:
    """`model.prepare_banks` (jitted) unless the banks are ReadyBanks already."""
    if isinstance(banks[0], model.ReadyBank):
        return tuple(banks)
    return _prepare(params, tuple(banks), cfg)


_prepare = jax.jit(model.prepare_banks, static_argnames=("cfg",))


_programs: dict = {}


def _predict_fn(cfg: Config, k: int, params, banks, batch, key):
    """The jitted `model.predict` for arguments shaped like these (banks: `memory.Bank` or
    `model.ReadyBank`), once per process; traced programs persist across processes when the
    compilation cache is on (`compile_cache.program`)."""
    sig = (cfg, k, compile_cache.signature(params, banks, batch, key))
    if sig not in _programs:
        _programs[sig] = compile_cache.program(
            "predict", functools.partial(model.predict, cfg=cfg, k=k), params, banks, batch, key,
            static=(cfg, k))
    return _programs[sig]


def predict_split(cfg: Config, params, banks, samples, k: int, eval_seed: int | None = None):
    """All predictions of a split with the fixed evaluation key: (traj [S, k, T, 2],
    intentions [S, k, 2], probs [S, k]) as numpy, and the seconds taken (after compilation)."""
    banks = ready_banks(params, banks, cfg)
    key = jax.random.key(cfg.train.eval_seed if eval_seed is None else eval_seed)
    batches = list(iterate_batches(samples, EVAL_BATCH))
    fn = _predict_fn(cfg, k, params, banks, batches[0], key)
    jax.block_until_ready(fn(params, banks, batches[0], jax.random.fold_in(key, 0)))   # compile
    t0 = time.perf_counter()
    outs = [fn(params, banks, b, jax.random.fold_in(key, i)) for i, b in enumerate(batches)]
    outs = jax.block_until_ready(outs)
    seconds = time.perf_counter() - t0
    masks = [np.asarray(b.mask) for b in batches]
    cat = lambda xs: np.concatenate([np.asarray(x)[m] for x, m in zip(xs, masks)])
    return (cat([o.traj for o in outs]), cat([o.intentions for o in outs]),
            cat([o.probs for o in outs])), seconds


def scores(traj: np.ndarray, fut: np.ndarray, k: int) -> dict:
    t, g = jnp.asarray(traj), jnp.asarray(fut)
    return {f"minADE_{k}": float(metrics.min_ade(t, g).mean()),
            f"minFDE_{k}": float(metrics.min_fde(t, g).mean()),
            f"ADE_at_minFDE_{k}": float(metrics.ade_at_min_fde(t, g).mean())}


def evaluate_model(cfg, params, banks, samples, ks, eval_seed=None):
    result, preds = {}, {}
    total = 0.0
    for k in ks:
        (traj, ints, probs), sec = predict_split(cfg, params, banks, samples, k, eval_seed)
        total += sec
        result.update(scores(traj, samples.fut, k))
        preds[k] = (traj, ints, probs)
    result["seconds"] = total
    return result, preds


def evaluate_baseline(name: str, samples, ks, t_pred: int):
    if name != "constant-velocity":
        raise ValueError(f"unknown baseline {name!r}; available: constant-velocity")
    result, t0 = {}, time.perf_counter()
    for k in ks:
        traj = np.asarray(baselines.constant_velocity(jnp.asarray(samples.obs), t_pred, k))
        result.update(scores(traj, samples.fut, k))
    result["seconds"] = time.perf_counter() - t0
    return result


def format_line(dataset, split, n, units, ks, result) -> str:
    parts = [f"Dataset: {dataset}, split: {split}, n: {n}, units: {units}"]
    for k in ks:
        parts.append(f"K={k}: minADE {result[f'minADE_{k}']:.4f} minFDE {result[f'minFDE_{k}']:.4f} "
                     f"ADE@minFDE {result[f'ADE_at_minFDE_{k}']:.4f}")
    return " | ".join(parts)


def format_table(ks, result, units) -> str:
    rows = [f"| K | minADE ({units}) | minFDE ({units}) | ADE@minFDE ({units}) |", "|---|---|---|---|"]
    for k in ks:
        rows.append(f"| {k} | {result[f'minADE_{k}']:.4f} | {result[f'minFDE_{k}']:.4f} | "
                    f"{result[f'ADE_at_minFDE_{k}']:.4f} |")
    return "\n".join(rows)


def write_json(path, record: dict) -> None:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(record, indent=2) + "\n")
