"""`Predictor`: a trained model behind one call, in world units, at any number of agents.

    from dpiu_jax import Predictor
    p = Predictor.load("sdd")            # a shipped model's name, or a path
    out = p.predict(past, neighbours, neighbour_mask, k=20, key=jax.random.key(0))
    out.traj, out.intentions, out.probs     # [N, k, T_pred, 2], [N, k, 2], [N, k]: world units

    scene = dpiu_jax.data.tracks.read_tracks("scene.csv", fps=25)    # your own tracks
    f = p.predict_tracks(scene, at=None, k=20)      # every agent with a full past at the last frame
    f[3].traj, f.frames                             # [k, T_pred, 2] in the file's units; [T_pred]

Agents run in chunks of `BUCKETS[-1]` (64), the last one padded to the next power of two
(`BUCKETS`), so the cost grows with N in steps of at most 2x of the remainder, never of the
whole scene (80 agents cost a batch of 64 plus one of 16, not a batch of 128), and each
(bucket, k) is traced and compiled once per Predictor, lazily.
"""
from __future__ import annotations

import collections
import os

import jax
import numpy as np

from dpiu_jax import compile_cache as _cache
from dpiu_jax.batch import Batch, Prediction
from dpiu_jax.memory import ReadyBank

BUCKETS = (1, 2, 4, 8, 16, 32, 64)      # chunks of 64; a remainder pads to a power of two


def load_prepared(path: str | os.PathLike):
    """(cfg, params, banks as `model.ReadyBank`s, meta) of a shipped model's name
    (`dpiu_jax.models`), a model directory or a training workdir: `models.load_resolved` and
    `model.prepare_banks`, or, when the cache is on,
    the same arrays read back from the prepared-model cache (`compile_cache.prepared_model`),
    which skips orbax altogether."""
    from dpiu_jax import models
    path = models.resolve(path)

    def build():
        from dpiu_jax.evaluation import ready_banks
        cfg, params, banks, meta = models.load_resolved(path)
        return cfg, params, ready_banks(params, banks, cfg), meta
    return _cache.prepared_model(path, build)


def select_neighbours(past: np.ndarray, nbr: np.ndarray, mask: np.ndarray, n: int):
    """Pad or cut the neighbour axis to n: [N, M, T, 2], [N, M] -> [N, n, T, 2], [N, n].

    With M <= n the given order is kept and zero rows (mask False) are appended. With M > n
    the n valid neighbours nearest to the target at the last observed step are kept, nearest
    first, ties in the given order: the data loaders' rule (`data.windows.nearest_in_group`).
    """
    m = nbr.shape[1]
    if m > n:
        d = np.linalg.norm(nbr[:, :, -1] - past[:, None, -1], axis=-1)
        idx = np.argsort(np.where(mask, d, np.inf), axis=1, kind="stable")[:, :n]
        return np.take_along_axis(nbr, idx[:, :, None, None], 1), np.take_along_axis(mask, idx, 1)
    pad = ((0, 0), (0, n - m))
    return np.pad(nbr, pad + ((0, 0), (0, 0))), np.pad(mask, pad)


class Predictor:
    """A trained DPIU model (config, parameters, memory banks) for inference.

    `predict` splits the agents into chunks of `BUCKETS[-1]` and pads the last to the next of
    `BUCKETS` (padding rows copy the chunk's first agent, with `Batch.mask` False, and are
    dropped) and runs `model.predict` under one `jax.jit`;
    `traces[(bucket, k)]` counts how often each shape was traced (1 after its first call).
    Rows never interact and the random draws are row-separable (threefry keys and normals
    are counter-based per element with `jax_threefry_partitionable`, JAX's default), so the
    padding does not change the real rows: n <= 64 agents give, bit for bit, the first n
    rows of `model.predict` (jitted, same key) on any batch of the bucket's size that starts
    with them (tested on SDD). A batch of another size is another XLA program (and
    `model.address` picks its W_m order from the shape): it agrees up to float round-off
    (about 1e-4 px on SDD), which a flipped k-means or top-k decision can amplify.
    """

    def __init__(self, cfg, params, banks, meta: dict | None = None):
        self.cfg, self.meta = cfg, meta or {}
        # once, not every call: on the device, the bank's query-independent work done
        self.params = jax.device_put(params)
        self.banks = jax.device_put(tuple(banks))
        if not isinstance(self.banks[0], ReadyBank):
            from dpiu_jax.evaluation import ready_banks
            self.banks = ready_banks(self.params, self.banks, cfg)
        self.traces: collections.Counter = collections.Counter()
        self._programs: dict = {}

    def _predict(self, params, banks, batch, key, k: int):
        """The jitted `model.predict` of this bucket size and k (`compile_cache.program`: a
        program traced by an earlier process is reused when the cache is on)."""
        b = batch.obs.shape[0]
        fn = self._programs.get((b, k))
        if fn is None:
            def predict(params, banks, batch, key):
                self.traces[(b, k)] += 1
                from dpiu_jax import model   # flax: only when tracing, not for a cached program
                return model.predict(params, banks, batch, key, cfg=self.cfg, k=k)
            fn = self._programs[(b, k)] = _cache.program(
                "predict", predict, params, banks, batch, key, static=(self.cfg, k))
        return fn(params, banks, batch, key)

    @classmethod
    def load(cls, path: str | os.PathLike, compile_cache: bool | str | os.PathLike = True
             ) -> "Predictor":
        """A shipped model's name (`dpiu_jax.models.NAMES`: "sdd", "eth", ...; fetched and
        verified on first use outside a checkout), a model directory or a training workdir
        (`load_prepared`).

        compile_cache: True turns on the persistent compilation cache
        (`dpiu_jax.compile_cache.enable`: `$DPIU_JAX_CACHE`, else the user's cache folder),
        a path puts it there, False leaves JAX's settings alone.
        """
        if compile_cache is not False:
            _cache.enable(None if compile_cache is True else compile_cache)
        return cls(*load_prepared(path))

    def predict(self, past, neighbours=None, neighbour_mask=None, *, k: int = 20,
                key: jax.Array | None = None) -> Prediction:
        """K futures per agent, in the units of the dataset files (meters or pixels).

        Args:
          past: [N, T_obs, 2] observed positions of the N target agents (T_obs = cfg.data.t_obs).
          neighbours: [N, M, T_obs, 2] observed positions of each target's neighbours, on
            the same time steps; None: no neighbours. Cut or padded to cfg.data.max_neighbors
            (`select_neighbours`: the nearest at the last observed step when M is larger).
          neighbour_mask: [N, M] bool, valid neighbours; None: those with finite positions.
          k: futures per agent, 1 <= k <= cfg.intent.num_intentions.
          key: PRNG key; None: `jax.random.key(cfg.train.eval_seed)`. Chunk c of
            `BUCKETS[-1]` agents uses `key` for c = 0, else `jax.random.fold_in(key, c)`
            (`evaluation.predict_split` folds in every batch index, 0 included).
        Returns:
          `batch.Prediction` (what `model.predict` returns) of numpy arrays: traj
          [N, k, T_pred, 2] and intentions [N, k, 2] in world units, probs [N, k] (summing to 1
          per agent, descending).
        """
        d = self.cfg.data
        self.cfg.intent.check_k(k)
        obs = np.asarray(past, np.float32)
        n = obs.shape[0] if obs.ndim == 3 else -1
        if obs.shape != (n, d.t_obs, 2):
            raise ValueError(f"past must be [N, {d.t_obs}, 2], got {obs.shape}")
        nbr = (np.zeros((n, 0, d.t_obs, 2), np.float32) if neighbours is None
               else np.asarray(neighbours, np.float32))
        if nbr.ndim != 4 or nbr.shape[0] != n or nbr.shape[2:] != (d.t_obs, 2):
            raise ValueError(f"neighbours must be [{n}, M, {d.t_obs}, 2], got {nbr.shape}")
        mask = (np.isfinite(nbr).all((2, 3)) if neighbour_mask is None
                else np.asarray(neighbour_mask, bool))
        if mask.shape != nbr.shape[:2]:
            raise ValueError(f"neighbour_mask must be {list(nbr.shape[:2])}, got {mask.shape}")
        nbr = np.where(mask[:, :, None, None], np.nan_to_num(nbr), 0.0).astype(np.float32)
        nbr, mask = select_neighbours(obs, nbr, mask, d.max_neighbors)
        key = jax.random.key(self.cfg.train.eval_seed) if key is None else key
        size, outs = BUCKETS[-1], []
        for c, s in enumerate(range(0, n, size)):
            m = min(size, n - s)
            b = next(x for x in BUCKETS if x >= m)
            rows = np.concatenate([np.arange(s, s + m), np.full(b - m, s)])
            batch = Batch(obs=obs[rows], fut=np.zeros((b, d.t_pred, 2), np.float32),
                          nbr=nbr[rows], nbr_mask=mask[rows], mask=np.arange(b) < m,
                          agent_type=np.zeros(b, np.int32))
            kc = key if c == 0 else jax.random.fold_in(key, c)
            outs.append((m, self._predict(self.params, self.banks, batch, kc, k=int(k))))
        if not outs:
            return Prediction(np.zeros((0, k, d.t_pred, 2), np.float32),
                              np.zeros((0, k, 2), np.float32), np.zeros((0, k), np.float32))
        cat = lambda i: np.concatenate([np.asarray(o[i])[:m] for m, o in outs])
        return Prediction(cat(0), cat(1), cat(2))

    def predict_tracks(self, tracks, at: float | None = None, *, k: int = 20,
                       key: jax.Array | None = None):
        """K futures of every agent of a scene that has a full observed window ending at
        frame `at`, with its neighbours chosen as in training (docs/own-data.md).

        Args:
          tracks: `data.tracks.SceneTracks` (`read_tracks(path, fps, units)` or
            `SceneTracks.from_arrays`), in its own frames and units (meters, or pixels with
            `px_per_m` where the model's units differ).
          at: the frame the observed windows end at; None: the scene's last frame.
          k, key: as in `predict` (agents in id order).
        Returns:
          `data.tracks.SceneForecast`: id -> `Forecast` (traj [k, T_pred, 2] and intentions
          [k, 2] in the input's units, probs [k]), with the forecast steps' `frames` and
          `times` (seconds) and the ids at `at` that were not forecast (`waiting`).
        Raises DataError when nobody has a full window at `at` (or `at` lies outside the
        scene), and ValueError on a k the model cannot give.

        The tracks are resampled to the model's step (`data.STEP_SECONDS` of its dataset) on
        a grid through `at` (`data.tracks.scene_windows`); an agent's window is t_obs grid
        points without a gap longer than one step; its neighbours are the other agents with
        such a window, the max_neighbors nearest at `at` (`data.windows.same_window_neighbours`).
        """
        from dpiu_jax.data import STEP_SECONDS, UNITS
        from dpiu_jax.data import tracks as tracks_lib
        d = self.cfg.data
        self.cfg.intent.check_k(k)
        win = tracks_lib.scene_windows(tracks, d.t_obs, d.max_neighbors, STEP_SECONDS[d.dataset],
                                       UNITS[d.dataset], at)
        out = self.predict(win.obs, win.nbr, win.nbr_mask, k=k, key=key)
        return tracks_lib.scene_forecast(tracks, win, out.traj, out.intentions, out.probs,
                                         d.t_pred)
