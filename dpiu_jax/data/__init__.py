"""Datasets: benchmark readers, the sample rule, `Samples` and fixed-shape batching.

    from dpiu_jax.data import load_split, iterate_batches
    s = load_split("eth", "test", None, cfg.data)      # Samples (host numpy)
    for batch in iterate_batches(s, 256, shuffle=True, seed=0, epoch=e): ...

Datasets: eth, hotel, univ, zara1, zara2 (ETH-UCY, meters), sdd (TrajNet, pixels),
apolloscape (meters, 6/6 steps), synthetic (built in, meters). Splits: train, val, test.
Your own tracks (`tracks`, docs/own-data.md): a `DataConfig` with `tracks_fps` > 0 reads
`<data_root>/<split>/*.{txt,csv}` instead, resampled to the time step of `dataset`.
Every bad input raises `DataError` naming the file (and line).
"""
from __future__ import annotations

import os
from pathlib import Path

from dpiu_jax.config import DataConfig
from dpiu_jax.data import apolloscape, eth_ucy, sdd, synthetic, tracks
from dpiu_jax.data.datasets import DATASETS, STEP_SECONDS, UNITS
from dpiu_jax.data.batching import batch_from_samples, iterate_batches, num_batches
from dpiu_jax.data.errors import DataError
from dpiu_jax.data.samples import Samples, concatenate

SPLITS = ("train", "val", "test")

__all__ = ["DATASETS", "SPLITS", "STEP_SECONDS", "UNITS", "DataError", "Samples",
           "batch_from_samples", "concatenate", "default_data_root", "iterate_batches",
           "load_split", "num_batches"]


def default_data_root() -> str:
    """`$DPIU_DATA` if set, else `./data`."""
    return os.environ.get("DPIU_DATA") or "./data"


def load_split(dataset: str, split: str, data_root: str | os.PathLike | None,
               cfg: DataConfig) -> Samples:
    """The samples of one dataset split.

    Args:
      dataset: one of `DATASETS`.
      split: 'train', 'val' or 'test'.
      data_root: folder holding eth_ucy/, sdd/, apolloscape/; None -> `default_data_root()`.
        Unused for 'synthetic'.
      cfg: t_obs, t_pred, max_neighbors, sdd_dist_thresh and the synthetic sizes are read.
        With `cfg.tracks_fps` > 0, data_root is a folder of your own tracks (its train/, val/,
        test/), read by `tracks.load_folder` with the time step and units of `dataset`.
    Raises DataError on an unknown dataset / split and on any bad input file.
    """
    if dataset not in DATASETS:
        raise DataError(f"unknown dataset {dataset!r}; valid names: {', '.join(DATASETS)}")
    if split not in SPLITS:
        raise DataError(f"unknown split {split!r}; valid splits: {', '.join(SPLITS)}")
    if cfg.tracks_fps:                          # own tracks in the format of `tracks`
        if data_root is None:
            raise DataError("this config reads your own tracks (data.tracks_fps = "
                            f"{cfg.tracks_fps:g}): give their folder (--data DIR)")
        if not Path(data_root).is_dir():
            raise DataError("tracks folder not found", data_root)
        return tracks.load_folder(split, data_root, cfg, STEP_SECONDS[dataset], UNITS[dataset])
    if dataset == "synthetic":
        return synthetic.load(split, cfg)
    root = Path(default_data_root() if data_root is None else data_root)
    if not root.is_dir():
        raise DataError("data root not found (set --data-root or $DPIU_DATA; get the data with "
                        "`python -m dpiu_jax.data.download eth_ucy sdd apolloscape --to DIR`)", root)
    if dataset == "sdd":
        return sdd.load(split, root, cfg)
    if dataset == "apolloscape":
        return apolloscape.load(split, root, cfg)
    return eth_ucy.load(dataset, split, root, cfg)
