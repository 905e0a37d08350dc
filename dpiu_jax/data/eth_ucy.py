"""ETH-UCY reader, Social-GAN leave-one-scene-out layout (meters, frames 10 apart = 0.4 s).

Layout: `<root>/eth_ucy/<scene>/{train,val,test}/*.txt`, each line `frame ped_id x y`
(tab-separated; frame and id may be written as floats). One scene name per file (its stem).
Samples follow `windows.same_window_samples`: every agent complete in a T-step window,
neighbours = the other agents complete in the same window.
"""
from __future__ import annotations

from pathlib import Path

from dpiu_jax.config import DataConfig
from dpiu_jax.data import samples as samples_lib
from dpiu_jax.data import windows
from dpiu_jax.data.errors import list_txt_files, read_table, relative_name

SCENES = ("eth", "hotel", "univ", "zara1", "zara2")
SPLITS = ("train", "val", "test")


def load(scene: str, split: str, root: str | Path, cfg: DataConfig) -> samples_lib.Samples:
    """All samples of `<root>/eth_ucy/<scene>/<split>/*.txt`, files in name order."""
    files = list_txt_files(Path(root) / "eth_ucy" / scene / split)
    parts, names, idents = [], [], []
    for k, path in enumerate(files):
        table = read_table(path, 4)
        tracks = windows.tracks_from_table(table, frame=0, agent=1, x=2, y=3)
        parts.append(windows.same_window_samples(tracks, cfg.t_obs, cfg.t_pred,
                                                 cfg.max_neighbors, scene=k))
        names.append(path.stem)
        idents.append((relative_name(path, root), table.sha256[:16], len(table)))
    return samples_lib.build(parts, scene_names=names, units="m",
                             identity=dict(dataset=scene, split=split, files=idents),
                             t_obs=cfg.t_obs, t_pred=cfg.t_pred, max_neighbors=cfg.max_neighbors)
