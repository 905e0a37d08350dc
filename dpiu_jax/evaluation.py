"""Evaluation shell: run a model or a baseline over a split, report tables and JSON."""
from __future__ import annotations

import functools
import json
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from dpiu_jax import baselines, compile_cache, metrics, model
from dpiu_jax.config import Config
from dpiu_jax.data import iterate_batches

EVAL_BATCH = 512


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
    cfg.intent.check_k(k)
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
            f"ADE_at_minFDE_{k}": float(metrics.ade_at_min_fde(t, g).mean()),
            f"accel_err_at_minFDE_{k}": float(metrics.accel_error_at_min_fde(t, g).mean())}


def evaluate_model(cfg, params, banks, samples, ks, eval_seed=None):
    result, preds = {}, {}
    total = 0.0
    for k in ks:
        (traj, ints, probs), sec = predict_split(cfg, params, banks, samples, k, eval_seed)
        total += sec
        result.update(scores(traj, samples.fut, k))
        result[f"oracle_intentions_{k}"] = intention_oracle(ints, samples.fut)
        preds[k] = (traj, ints, probs)
    result["seconds"] = total
    return result, preds


STD_DDOF = 1   # the spread over evaluation keys is the sample standard deviation


def evaluate_keys(cfg, params, banks, samples, ks, eval_seeds):
    """`evaluate_model` under each evaluation key of `eval_seeds` (two or more, distinct), the
    same compiled programs for every key (the key is a traced argument of `_predict_fn`).

    Returns (result, preds): per metric m of `evaluate_model` (minADE_K, minFDE_K,
    ADE_at_minFDE_K, oracle_intentions_K for each K) m = the mean over the keys, m_std = their
    sample standard deviation (`STD_DDOF` = 1) and m_per_key = the values in the order of
    `eval_seeds`; "seconds" = the prediction time summed over the keys, "seconds_per_key" the
    time of each; preds are the first key's (those of `evaluate_model`)."""
    seeds = [int(s) for s in eval_seeds]
    if len(seeds) < 2 or len(set(seeds)) != len(seeds):
        raise ValueError(f"evaluation keys {seeds}: give two or more distinct keys "
                         "(one key: evaluate_model)")
    banks = ready_banks(params, banks, cfg)      # prepared once for every key and K
    runs, first = [], None
    for s in seeds:
        res, preds = evaluate_model(cfg, params, banks, samples, ks, s)
        runs.append(res)
        first = preds if first is None else first
    result = {}
    for m in (m for m in runs[0] if m != "seconds"):
        vals = np.asarray([r[m] for r in runs], np.float64)
        result[m] = float(vals.mean())
        result[f"{m}_std"] = float(vals.std(ddof=STD_DDOF))
        result[f"{m}_per_key"] = [float(v) for v in vals]
    result["seconds"] = float(sum(r["seconds"] for r in runs))
    result["seconds_per_key"] = [float(r["seconds"]) for r in runs]
    return result, first


_candidates = jax.jit(model.candidates, static_argnames=("cfg",))


def bandwidth_grid(samples, n: int = 41) -> np.ndarray:
    """Candidate kernel widths for `calibration`, in world units: log-spaced from 1e-3 to 10
    times the split's median true displacement from the last observed point. [n]."""
    scale = float(np.median(np.linalg.norm(samples.fut[:, -1] - samples.obs[:, -1], axis=-1)))
    return np.geomspace(1e-3, 10.0, n) * max(scale, 1e-6)


def calibration(cfg: Config, params, banks, samples, bandwidths) -> dict:
    """Does the inclination (eq. 13) say where the truth lies? Over a split: the mean NLL
    (nats per agent) of the true endpoint under the mixture of Gaussians at the chain's coarse
    candidates (`model.candidates`), weighted by p and by uniform weights on the same support,
    at every width of `bandwidths` [H] (`metrics.endpoint_nll`); and the mean distance of the
    truth to its nearest candidate (the oracle of the candidate set).

    Returns {"bandwidths": [H], "nll_inclination": [H], "nll_uniform": [H],
    "oracle_candidates": float, "candidates": mean number of weighted candidates}."""
    banks = ready_banks(params, banks, cfg)
    hs = jnp.asarray(bandwidths, jnp.float32)
    nll = jax.jit(jax.vmap(metrics.endpoint_nll, in_axes=(None, None, None, 0)))
    tot_p, tot_u, oracle, count, n = 0.0, 0.0, 0.0, 0.0, 0
    for b in iterate_batches(samples, EVAL_BATCH):
        points, p, valid = _candidates(params, banks, b, cfg=cfg)
        m = jnp.asarray(b.mask)
        truth = jnp.asarray(b.fut)[:, -1]
        uniform = valid / jnp.maximum(valid.sum(-1, keepdims=True), 1)
        tot_p += np.asarray(jnp.where(m, nll(points, p, truth, hs), 0.0).sum(-1))
        tot_u += np.asarray(jnp.where(m, nll(points, uniform, truth, hs), 0.0).sum(-1))
        oracle += float(jnp.where(m, metrics.nearest_candidate(points, valid, truth), 0.0).sum())
        count += float(jnp.where(m, valid.sum(-1), 0).sum())
        n += int(m.sum())
    return {"bandwidths": np.asarray(hs), "nll_inclination": tot_p / n, "nll_uniform": tot_u / n,
            "oracle_candidates": oracle / n, "candidates": count / n}


def fitted_width(grid: dict) -> float:
    """The kernel width of a `calibration` grid at which uniform weights score best: the one
    width both weightings are compared at."""
    return float(grid["bandwidths"][int(np.argmin(grid["nll_uniform"]))])


def calibration_record(cfg: Config, params, banks, samples, val_samples) -> dict:
    """`calibration` at the one width that fits uniform weights best on `val_samples` (the same
    width for both weightings, never fitted on the split reported): the JSON fields
    nll_inclination, nll_uniform (nats per agent), nll_bandwidth (world units),
    oracle_candidates (world units) and candidates."""
    grid = calibration(cfg, params, banks, val_samples, bandwidth_grid(val_samples))
    h = fitted_width(grid)
    out = grid if samples is val_samples else calibration(cfg, params, banks, samples, [h])
    i = int(np.argmin(np.abs(out["bandwidths"] - h)))
    return {"nll_inclination": float(out["nll_inclination"][i]),
            "nll_uniform": float(out["nll_uniform"][i]), "nll_bandwidth": h,
            "oracle_candidates": out["oracle_candidates"], "candidates": out["candidates"]}


def intention_oracle(ints: np.ndarray, fut: np.ndarray) -> float:
    """Mean distance of the truth's endpoint to the nearest of the K intentions: [S, K, 2],
    [S, T, 2] -> float (the best of the chosen, to set beside `oracle_candidates`)."""
    return float(np.linalg.norm(ints - fut[:, None, -1], axis=-1).min(-1).mean())


def evaluate_baseline(name: str, samples, ks, t_pred: int):
    if name != "constant-velocity":
        raise ValueError(f"unknown baseline {name!r}; available: constant-velocity")
    result, t0 = {}, time.perf_counter()
    for k in ks:
        traj = np.asarray(baselines.constant_velocity(jnp.asarray(samples.obs), t_pred, k))
        result.update(scores(traj, samples.fut, k))
    result["seconds"] = time.perf_counter() - t0
    return result


def format_line(dataset, split, n, units, ks, result, eval_seeds=None) -> str:
    """One line of a run's numbers; with `eval_seeds` (an `evaluate_keys` result) each metric
    reads "mean ± std [value of each key]"."""
    parts = [f"Dataset: {dataset}, split: {split}, n: {n}, units: {units}"]
    if eval_seeds:
        parts.append(f"eval keys {' '.join(map(str, eval_seeds))}: mean ± sample std "
                     f"(ddof={STD_DDOF}) [per key]")

    def cell(m):
        if not eval_seeds:
            return f"{result[m]:.4f}"
        per = " ".join(f"{v:.4f}" for v in result[f"{m}_per_key"])
        return f"{result[m]:.4f} ± {result[f'{m}_std']:.4f} [{per}]"
    for k in ks:
        parts.append(f"K={k}: minADE {cell(f'minADE_{k}')} minFDE {cell(f'minFDE_{k}')} "
                     f"ADE@minFDE {cell(f'ADE_at_minFDE_{k}')}")
    if "nll_inclination" in result:
        parts.append(f"endpoint NLL: inclination {result['nll_inclination']:.4f} uniform "
                     f"{result['nll_uniform']:.4f} nats | nearest of {result['candidates']:.0f} "
                     f"candidates {result['oracle_candidates']:.4f}")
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
