"""`Samples`: every target agent of one split, on the host, in absolute world units.

S = number of samples, N = `DataConfig.max_neighbors`, T_obs / T_pred = observed / predicted steps.
"""
from __future__ import annotations

import copy
import dataclasses
from typing import Any, Sequence

import numpy as np

_ARRAYS = ("obs", "fut", "nbr", "nbr_fut", "nbr_mask", "agent_type", "scene",
           "agent_id", "start_frame", "nbr_count")


@dataclasses.dataclass(frozen=True, eq=False)
class Samples:
    """One split's samples.

    Attributes:
      obs: [S, T_obs, 2] float32, observed past of the target.
      fut: [S, T_pred, 2] float32, future of the target.
      nbr: [S, N, T_obs, 2] float32, neighbours' observed steps (zeros where masked),
        nearest first at the last observed step.
      nbr_fut: [S, N, T_pred, 2] float32, neighbours' future steps. Kept ONLY for
        time-reversal augmentation; never put into a `Batch`.
      nbr_mask: [S, N] bool, valid neighbours.
      agent_type: [S] int32, object type (ApolloScape 1-5, else 0).
      scene: [S] int32, index into `scene_names` (one scene per source file).
      scene_names: names of the scenes (file stems).
      units: 'm' or 'px'.
      identity: {'dataset', 'split', 'files': [(relative path, sha256[:16], rows)],
        't_obs', 't_pred', 'max_neighbors', 'reversed'} - what the samples were built from.
      agent_id: [S] float64, the target's id in its file (diagnostics).
      start_frame: [S] float64, the frame of the window's first step in its file (diagnostics).
      nbr_count: [S] int32, neighbours found before the `max_neighbors` cap.
    """
    obs: np.ndarray
    fut: np.ndarray
    nbr: np.ndarray
    nbr_fut: np.ndarray
    nbr_mask: np.ndarray
    agent_type: np.ndarray
    scene: np.ndarray
    scene_names: tuple[str, ...]
    units: str
    identity: dict
    agent_id: np.ndarray
    start_frame: np.ndarray
    nbr_count: np.ndarray

    def __post_init__(self):
        s = self.obs.shape[0]
        for name in _ARRAYS:
            a = getattr(self, name)
            if a.shape[0] != s:
                raise ValueError(f"Samples.{name} has {a.shape[0]} rows, obs has {s}")
        n = self.nbr_mask.shape[1]
        if self.nbr.shape[:3] != (s, n, self.obs.shape[1]) or \
                self.nbr_fut.shape[:3] != (s, n, self.fut.shape[1]):
            raise ValueError("Samples neighbour arrays do not match obs / fut / nbr_mask")

    def __len__(self) -> int:
        return int(self.obs.shape[0])

    @property
    def t_obs(self) -> int:
        return int(self.obs.shape[1])

    @property
    def t_pred(self) -> int:
        return int(self.fut.shape[1])

    @property
    def max_neighbors(self) -> int:
        return int(self.nbr_mask.shape[1])

    def __eq__(self, other: Any) -> bool:
        if not isinstance(other, Samples):
            return NotImplemented
        return (self.scene_names == other.scene_names and self.units == other.units
                and self.identity == other.identity
                and all(np.array_equal(getattr(self, k), getattr(other, k)) for k in _ARRAYS))

    __hash__ = None  # arrays are mutable; Samples is not hashable

    def _replace(self, **arrays: Any) -> "Samples":
        return dataclasses.replace(self, **arrays)

    def subset(self, idx: Any) -> "Samples":
        """The samples at `idx` (integer indices or a boolean mask [S]), in that order."""
        idx = np.asarray(idx)
        if idx.dtype == bool:
            idx = np.flatnonzero(idx)
        return self._replace(**{k: getattr(self, k)[idx] for k in _ARRAYS})

    def reversed(self) -> "Samples":
        """Time-reversed copies (MemoNet SDD augmentation).

        For target and neighbours the whole T_obs + T_pred trajectory is flipped in time;
        the new obs are the first T_obs steps of the flipped trajectory (the old last steps,
        newest first) and the new fut the rest. The neighbour set and order are kept as they
        are (no re-ranking), masked neighbours stay zero. An involution:
        `s.reversed().reversed() == s`.
        """
        t_obs = self.t_obs
        full = np.concatenate([self.obs, self.fut], axis=1)[:, ::-1]
        nfull = np.concatenate([self.nbr, self.nbr_fut], axis=2)[:, :, ::-1]
        identity = copy.deepcopy(self.identity)
        identity["reversed"] = not identity.get("reversed", False)
        return self._replace(
            obs=np.ascontiguousarray(full[:, :t_obs]),
            fut=np.ascontiguousarray(full[:, t_obs:]),
            nbr=np.ascontiguousarray(nfull[:, :, :t_obs]),
            nbr_fut=np.ascontiguousarray(nfull[:, :, t_obs:]),
            identity=identity,
        )

    def mirrored(self) -> "Samples":
        """Mirror images (y -> -y for target and neighbours, past and future). Masked
        neighbours stay zero. An involution: `s.mirrored().mirrored() == s`."""
        flip = np.asarray([1.0, -1.0], np.float32)
        identity = copy.deepcopy(self.identity)
        if identity.pop("mirrored", False) is False:
            identity["mirrored"] = True
        return self._replace(obs=self.obs * flip, fut=self.fut * flip, nbr=self.nbr * flip,
                             nbr_fut=self.nbr_fut * flip, identity=identity)


def empty_arrays(t_obs: int, t_pred: int, max_neighbors: int) -> dict[str, np.ndarray]:
    """The `_ARRAYS` fields with zero rows."""
    n = max_neighbors
    return dict(
        obs=np.zeros((0, t_obs, 2), np.float32), fut=np.zeros((0, t_pred, 2), np.float32),
        nbr=np.zeros((0, n, t_obs, 2), np.float32), nbr_fut=np.zeros((0, n, t_pred, 2), np.float32),
        nbr_mask=np.zeros((0, n), bool), agent_type=np.zeros((0,), np.int32),
        scene=np.zeros((0,), np.int32), agent_id=np.zeros((0,), np.float64),
        start_frame=np.zeros((0,), np.float64), nbr_count=np.zeros((0,), np.int32))


def concatenate(parts: Sequence[Samples]) -> Samples:
    """Concatenate samples that share scene_names, units and shapes (e.g. `[s, s.reversed()]`).

    The identity is the first part's, with 'parts' listing every part's 'reversed' flag.
    """
    if not parts:
        raise ValueError("concatenate needs at least one Samples")
    first = parts[0]
    for p in parts[1:]:
        if p.scene_names != first.scene_names or p.units != first.units:
            raise ValueError("concatenate: scene_names / units differ")
    identity = copy.deepcopy(first.identity)
    identity["parts"] = [bool(p.identity.get("reversed", False)) for p in parts]
    arrays = {k: np.concatenate([getattr(p, k) for p in parts], axis=0) for k in _ARRAYS}
    return dataclasses.replace(first, identity=identity, **arrays)


def build(parts: Sequence[dict[str, np.ndarray]], *, scene_names: Sequence[str], units: str,
          identity: dict, t_obs: int, t_pred: int, max_neighbors: int) -> Samples:
    """A `Samples` from per-file array dicts (the `_ARRAYS` keys, as made by `windows`)."""
    parts = [empty_arrays(t_obs, t_pred, max_neighbors)] + list(parts)
    arrays = {k: np.concatenate([p[k] for p in parts], axis=0) for k in _ARRAYS}
    dtypes = dict(obs=np.float32, fut=np.float32, nbr=np.float32, nbr_fut=np.float32,
                  nbr_mask=bool, agent_type=np.int32, scene=np.int32, agent_id=np.float64,
                  start_frame=np.float64, nbr_count=np.int32)
    arrays = {k: np.ascontiguousarray(v, dtype=dtypes[k]) for k, v in arrays.items()}
    identity = dict(identity, t_obs=t_obs, t_pred=t_pred, max_neighbors=max_neighbors,
                    reversed=False)
    return Samples(scene_names=tuple(scene_names), units=units, identity=identity, **arrays)
