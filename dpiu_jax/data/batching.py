"""Fixed-shape `Batch`es from `Samples`.

Every batch has exactly `batch_size` rows: the last one is padded with copies of its first
index and `mask=False`. Shuffling is a pure function of (seed, epoch), so a resumed run sees
the same order. Neighbour futures (`Samples.nbr_fut`) never enter a `Batch`.
"""
from __future__ import annotations

from typing import Iterator

import numpy as np

from dpiu_jax.batch import Batch
from dpiu_jax.data.samples import Samples


def num_batches(n: int, batch_size: int) -> int:
    """ceil(n / batch_size): batches per epoch for n samples."""
    if batch_size <= 0:
        raise ValueError(f"batch_size must be positive, got {batch_size}")
    return -(-int(n) // int(batch_size))


def epoch_order(n: int, *, shuffle: bool, seed: int = 0, epoch: int = 0) -> np.ndarray:
    """[n] int64 sample order of one epoch (identity when not shuffling)."""
    if not shuffle:
        return np.arange(n, dtype=np.int64)
    return np.random.default_rng([int(seed), int(epoch)]).permutation(n).astype(np.int64)


def padded_rows(idx: np.ndarray, batch_size: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(rows [B] int64, mask [B] bool): `idx` padded to `batch_size` rows (default len(idx))
    with copies of `idx[0]`, mask False on the padding. The rows every batch is made of."""
    idx = np.asarray(idx, dtype=np.int64)
    if len(idx) == 0:
        raise ValueError("batch_from_samples needs at least one index")
    b = len(idx) if batch_size is None else int(batch_size)
    if len(idx) > b:
        raise ValueError(f"{len(idx)} indices do not fit a batch of {b}")
    mask = np.zeros(b, bool)
    mask[: len(idx)] = True
    return np.concatenate([idx, np.full(b - len(idx), idx[0], np.int64)]), mask


def batch_from_samples(samples: Samples, idx: np.ndarray, batch_size: int | None = None) -> Batch:
    """The `Batch` of samples `idx`, padded to `batch_size` rows (default len(idx)).

    Padding rows copy `idx[0]` and have mask False (`padded_rows`). Shapes: obs [B, T_obs, 2],
    fut [B, T_pred, 2], nbr [B, N, T_obs, 2], nbr_mask [B, N], mask [B], agent_type [B].
    """
    full, mask = padded_rows(idx, batch_size)
    return Batch(obs=samples.obs[full].astype(np.float32),
                 fut=samples.fut[full].astype(np.float32),
                 nbr=samples.nbr[full].astype(np.float32),
                 nbr_mask=samples.nbr_mask[full].astype(bool),
                 mask=mask,
                 agent_type=samples.agent_type[full].astype(np.int32))


def epoch_batches(n: int, batch_size: int, *, shuffle: bool = False, seed: int = 0,
                  epoch: int = 0) -> Iterator[np.ndarray]:
    """The sample indices of each of the `num_batches(n, batch_size)` batches of one epoch
    (before padding; `iterate_batches` makes the batches of exactly these)."""
    order = epoch_order(n, shuffle=shuffle, seed=seed, epoch=epoch)
    for k in range(num_batches(n, batch_size)):
        yield order[k * batch_size:(k + 1) * batch_size]


def iterate_batches(samples: Samples, batch_size: int, *, shuffle: bool = False, seed: int = 0,
                    epoch: int = 0) -> Iterator[Batch]:
    """All samples once, in `num_batches(len(samples), batch_size)` fixed-shape batches."""
    for idx in epoch_batches(len(samples), batch_size, shuffle=shuffle, seed=seed, epoch=epoch):
        yield batch_from_samples(samples, idx, batch_size)
