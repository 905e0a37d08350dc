"""Stanford Drone Dataset reader, TrajNet split in pixels (PECNet / MemoNet protocol).

Layout: `<root>/sdd/trajnet_pixels/{train,test}/*.txt`, each line `frame id x y` (pixels,
frames 12 apart = 0.4 s, CRLF). Every id is one 20-step tracklet; the generic window rule
(`windows.find_windows`) turns each into one sample.

Neighbours follow PECNet's social pooling (method-notes §1.1), per file:
  * the tracklets are taken in file order (first appearance); the first remaining one seeds a
    group, and every other remaining tracklet that passes the filter *with the seed* joins it;
    repeat until none remain (groups are not transitive closures);
  * time filter: min(|t1[0] - t2[:t_obs]|, |t2[0] - t1[:t_obs]|) <= 0 frames (they share a frame);
  * space filter: the minimum distance over all pairs of their first t_obs points (across
    time) <= `DataConfig.sdd_dist_thresh` (100 px);
  * neighbours of a target = the other members of its group, index-aligned by step (a
    neighbour's step k is its own k-th point, as in PECNet's stacked tracklets), the
    `max_neighbors` nearest at the last observed step.

Validation: MemoNet has none; here the whole train files in `VAL_FILES` (865 of the 8494 train
tracklets, 10.2 %, four scenes) form `val` and are excluded from `train`.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from dpiu_jax.config import DataConfig
from dpiu_jax.data import samples as samples_lib
from dpiu_jax.data import windows
from dpiu_jax.data.errors import list_txt_files, read_table, relative_name

VAL_FILES = ("bookstore_3", "gates_3", "hyang_7", "nexus_3")
TIME_THRESH = 0.0  # frames; PECNet/MemoNet `time_thresh=0`


def split_files(split: str, root: str | Path) -> list[Path]:
    """The text files of one split, in name order."""
    base = Path(root) / "sdd" / "trajnet_pixels"
    if split == "test":
        return list_txt_files(base / "test")
    if split == "val":
        return list_txt_files(base / "train", names=VAL_FILES)
    return [p for p in list_txt_files(base / "train") if p.stem not in VAL_FILES]


def pecnet_groups(win: windows.Windows, t_obs: int, dist_thresh: float,
                  time_thresh: float = TIME_THRESH) -> np.ndarray:
    """[S] int group label of every tracklet of one file (labels in seed order)."""
    S = len(win)
    group = -np.ones(S, np.int64)
    if S == 0:
        return group
    order = np.argsort(win.line, kind="stable")          # first appearance in the file
    steps = (win.step or 0.0) * np.arange(t_obs)
    past = win.traj[:, :t_obs]                            # [S, t_obs, 2]
    label = 0
    for s in order:
        if group[s] >= 0:
            continue
        group[s] = label
        rest = order[group[order] < 0]
        if len(rest):
            d0 = win.start_frame[s] - win.start_frame[rest]           # [R]
            dt = np.minimum(np.abs(d0[:, None] - steps).min(axis=1),
                            np.abs(-d0[:, None] - steps).min(axis=1))
            near = rest[dt <= time_thresh]                             # cheap filter first
            dd = np.linalg.norm(past[near][:, :, None, :] - past[s][None, None, :, :], axis=-1)
            group[near[dd.min(axis=(1, 2)) <= dist_thresh]] = label
        label += 1
    return group


def load(split: str, root: str | Path, cfg: DataConfig) -> samples_lib.Samples:
    """All samples of one split (`train`, `val` or `test`)."""
    parts, names, idents = [], [], []
    for k, path in enumerate(split_files(split, root)):
        table = read_table(path, 4)
        win = windows.find_windows(windows.tracks_from_table(table, 0, 1, 2, 3),
                                   cfg.t_obs, cfg.t_pred)
        group = pecnet_groups(win, cfg.t_obs, cfg.sdd_dist_thresh)
        idx, count = windows.nearest_in_group(group, win.traj[:, cfg.t_obs - 1], cfg.max_neighbors)
        parts.append(windows.sample_arrays(win, idx, count, cfg.t_obs, scene=k))
        names.append(path.stem)
        idents.append((relative_name(path, root), table.sha256[:16], len(table)))
    return samples_lib.build(parts, scene_names=names, units="px",
                             identity=dict(dataset="sdd", split=split, files=idents),
                             t_obs=cfg.t_obs, t_pred=cfg.t_pred, max_neighbors=cfg.max_neighbors)
