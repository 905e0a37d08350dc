"""ApolloScape trajectory reader (meters, 2 fps, frame step 1), this project's offline split.

Layout: `<root>/apolloscape/prediction_train/result_<recording>_<part>_frame.txt`, each line
`frame id type x y z length width height heading` (10 columns, CRLF). Only x, y and the type
(1 small vehicle, 2 big vehicle, 3 pedestrian, 4 bicyclist, 5 others) are kept; the type of a
sample is its type at the last observed step.
Split by recording (shared/data/apolloscape/SPLIT.md): train 9048-9060, val 9061, test 9062-9063.
The official `prediction_test/` has no future ground truth and is not used.
Samples follow `windows.same_window_samples` (apolloscape configs use t_obs = t_pred = 6).
"""
from __future__ import annotations

import re
from pathlib import Path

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


def split_files(split: str, root: str | Path) -> list[Path]:
    """The `prediction_train` files of one split's recordings, in name order."""
    folder = Path(root) / "apolloscape" / "prediction_train"
    recordings = set(SPLIT_RECORDINGS[split])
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


def load(split: str, root: str | Path, cfg: DataConfig) -> samples_lib.Samples:
    """All samples of one split."""
    parts, names, idents = [], [], []
    for k, path in enumerate(split_files(split, root)):
        table = read_table(path, 10)
        tracks = windows.tracks_from_table(table, frame=0, agent=1, x=3, y=4, agent_type=2)
        parts.append(windows.same_window_samples(tracks, cfg.t_obs, cfg.t_pred,
                                                 cfg.max_neighbors, scene=k))
        names.append(path.stem)
        idents.append((relative_name(path, root), table.sha256[:16], len(table)))
    return samples_lib.build(parts, scene_names=names, units="m",
                             identity=dict(dataset="apolloscape", split=split, files=idents),
                             t_obs=cfg.t_obs, t_pred=cfg.t_pred, max_neighbors=cfg.max_neighbors)
