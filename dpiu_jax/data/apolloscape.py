"""ApolloScape trajectory reader (meters, 2 fps, frame step 1), this project's offline split.

Layout: `<root>/apolloscape/prediction_train/result_<recording>_<part>_frame.txt`, each line
`frame id type x y z length width height heading` (10 columns, CRLF). Only x, y and the type
(1 small vehicle, 2 big vehicle, 3 pedestrian, 4 bicyclist, 5 others) are kept; the type of a
sample is its type at the last observed step.
Split by recording (shared/data/apolloscape/SPLIT.md): train 9048-9060, val 9061, test 9062-9063
(`DataConfig.apolloscape_val` "recording"). With "time_blocks" the validation split is instead
the last `VAL_FRACTION` of the frames of every file of 9048-9061 (at least one whole window) and
training the frames before it, so validation comes from every recording the model trains on and
no window spans the cut; the test split is the same either way (docs/data.md).
The official `prediction_test/` has no future ground truth and is not used.
Samples follow `windows.same_window_samples` (apolloscape configs use t_obs = t_pred = 6).
"""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from dpiu_jax.config import DataConfig
from dpiu_jax.data import samples as samples_lib
from dpiu_jax.data import windows
from dpiu_jax.data.errors import DataError, list_txt_files, read_table, relative_name

SPLIT_RECORDINGS = {
    "train": tuple(range(9048, 9061)),
    "val": (9061,),
    "test": (9062, 9063),
}
_NAME = re.compile(r"result_(\d+)_(\d+)_frame")
VAL_MODES = ("recording", "time_blocks")
VAL_FRACTION = 0.15      # "time_blocks": the share of each file's frames, at its end, for validation


def split_files(split: str, root: str | Path, recordings=None) -> list[Path]:
    """The `prediction_train` files of one split's recordings (or of `recordings`), in name
    order."""
    folder = Path(root) / "apolloscape" / "prediction_train"
    recordings = set(SPLIT_RECORDINGS[split] if recordings is None else recordings)
    files = []
    for path in list_txt_files(folder):
        m = _NAME.fullmatch(path.stem)
        if m is None:
            raise DataError("unexpected file name (want result_<recording>_<part>_frame.txt)", path)
        if int(m.group(1)) in recordings:
            files.append(path)
    if not files:
        raise DataError(f"no files of recordings {sorted(recordings)} for split {split!r}", folder)
    return files


def time_block(tracks: windows.Tracks, split: str, t_window: int) -> windows.Tracks:
    """The rows of one file's tracks on `split`'s side of its validation cut: "val" the last
    max(t_window, round(VAL_FRACTION x frames)) frames, "train" the frames before them."""
    f0, f1 = tracks.frame.min(), tracks.frame.max()
    step = windows.frame_step(tracks.frame) or 1.0
    n = int(round((f1 - f0) / step)) + 1
    cut = f1 - (max(t_window, int(round(VAL_FRACTION * n))) - 1) * step
    keep = tracks.frame >= cut - 1e-6 if split == "val" else tracks.frame < cut - 1e-6
    return tracks.take(np.flatnonzero(keep))


def load(split: str, root: str | Path, cfg: DataConfig) -> samples_lib.Samples:
    """All samples of one split (`DataConfig.apolloscape_val` chooses the validation split)."""
    if cfg.apolloscape_val not in VAL_MODES:
        raise ValueError(f"data.apolloscape_val must be one of {VAL_MODES}, not {cfg.apolloscape_val!r}")
    blocks = cfg.apolloscape_val == "time_blocks" and split != "test"
    recordings = SPLIT_RECORDINGS["train"] + SPLIT_RECORDINGS["val"] if blocks else None
    parts, names, idents = [], [], []
    for k, path in enumerate(split_files(split, root, recordings)):
        table = read_table(path, 10)
        tracks = windows.tracks_from_table(table, frame=0, agent=1, x=3, y=4, agent_type=2)
        if blocks:
            tracks = time_block(tracks, split, cfg.t_obs + cfg.t_pred)
        parts.append(windows.same_window_samples(tracks, cfg.t_obs, cfg.t_pred,
                                                 cfg.max_neighbors, scene=k))
        names.append(path.stem)
        idents.append((relative_name(path, root), table.sha256[:16], len(table)))
    return samples_lib.build(parts, scene_names=names, units="m",
                             identity=dict(dataset="apolloscape", split=split, files=idents,
                                           **({"val": "time_blocks"} if blocks else {})),
                             t_obs=cfg.t_obs, t_pred=cfg.t_pred, max_neighbors=cfg.max_neighbors)
