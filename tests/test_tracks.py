"""Own tracks (dpiu_jax.data.tracks, docs/own-data.md): the reader and its one-line errors, the
resampling against interpolation by hand, ETH-UCY test files re-written at 25 fps giving the
benchmark's windows and metrics, scene-level prediction (`Predictor.predict_tracks`) and its
neighbour rule, `dpiu-predict`, and training / fine-tuning / evaluating on a folder."""
from __future__ import annotations

import dataclasses
import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from helpers import random_model, tiny_config
from dpiu_jax.batch import Prediction
from dpiu_jax import models
from dpiu_jax.config import DataConfig
from dpiu_jax.data import STEP_SECONDS, DataError, load_split, samples, tracks
from dpiu_jax.predictor import Predictor

ROOT = Path(__file__).resolve().parents[1]
ETH_UCY = ("eth", "hotel", "univ", "zara1", "zara2")


def write(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def by_hand(frames, values, at_frames):
    """Linear interpolation written out (no np.interp): [R] frames, [R, D] values -> [G, D]."""
    out = []
    for g in at_frames:
        for i in range(len(frames) - 1):
            if frames[i] <= g <= frames[i + 1]:
                w = (g - frames[i]) / (frames[i + 1] - frames[i])
                out.append([(1 - w) * a + w * b for a, b in zip(values[i], values[i + 1])])
                break
        else:
            raise AssertionError(f"{g} outside {frames[0]}..{frames[-1]}")
    return np.asarray(out)


# ----------------------------------------------------------------------------- resampling
def test_resample_equals_interpolation_by_hand():
    """30 fps, uneven frames, curved paths, two interleaved ids: the grid points are the
    linear interpolations of the rows around them, at anchor + n x 12 frames."""
    rng = np.random.default_rng(0)
    rows = []
    for aid, f0 in ((7, 3.0), (2, 10.0)):
        frames = f0 + np.cumsum(rng.integers(1, 4, 120)).astype(float)    # 1-3 frames apart
        t = frames / 30
        xy = np.stack([np.sin(t) * 3 + aid, t ** 2], 1)
        rows += [(f, aid, x, y) for f, (x, y) in zip(frames, xy)]
    rows.sort()                                          # by frame: ids interleave
    a = np.asarray(rows)
    res = tracks.resample(a[:, 0], a[:, 1], a[:, 2:], np.arange(len(a)) + 1,
                          frames_per_step=30 * 0.4, anchor=5.0, min_steps=1)
    assert res.tracks == 2 and res.pieces == 2 and res.too_short == 0
    for aid in (2, 7):
        mine = a[a[:, 1] == aid]
        lo = math.ceil((mine[0, 0] - 5.0) / 12)
        hi = math.floor((mine[-1, 0] - 5.0) / 12)
        grid = 5.0 + 12.0 * np.arange(lo, hi + 1)
        got = res.agent == aid
        np.testing.assert_array_equal(res.step[got], np.arange(lo, hi + 1))
        np.testing.assert_allclose(res.xy[got], by_hand(mine[:, 0], mine[:, 2:], grid),
                                   rtol=0, atol=1e-12)
    # pieces are numbered by (id, time): id 2 first
    assert res.piece[res.agent == 2].max() < res.piece[res.agent == 7].min()


def test_gap_splits_a_track_and_short_pieces_are_counted():
    fps, step = 30, 12                                   # 0.4 s = 12 frames
    frames = np.r_[np.arange(0, 101), np.arange(115, 301)].astype(float)   # 15-frame gap
    xy = np.stack([frames * 0.1, np.zeros_like(frames)], 1)
    res = tracks.resample(frames, np.ones_like(frames), xy, np.arange(len(frames)),
                          frames_per_step=fps * 0.4, anchor=0.0, min_steps=1)
    assert res.pieces == 2 and res.too_short == 0
    np.testing.assert_array_equal(res.step, np.r_[np.arange(0, 9), np.arange(10, 26)])
    assert 9 not in res.step                             # frame 108: inside the gap, not made up
    np.testing.assert_allclose(res.xy[:, 0], res.step * step * 0.1)
    short = tracks.resample(frames, np.ones_like(frames), xy, np.arange(len(frames)),
                            frames_per_step=fps * 0.4, anchor=0.0, min_steps=10)
    assert short.too_short == 1 and short.kept == 1 and short.step.min() == 10
    # a gap of exactly one step is no gap
    even = np.r_[np.arange(0, 101), np.arange(112, 301)].astype(float)
    one = tracks.resample(even, np.ones_like(even), np.zeros((len(even), 2)), np.arange(len(even)),
                          frames_per_step=12.0, anchor=0.0)
    assert one.pieces == 1 and len(one.step) == 26


# ----------------------------------------------------------------------------- reading
def test_header_in_any_order_no_header_and_extra_columns_read_alike(tmp_path):
    want = np.array([[0, 1, 0.5, 1.5], [0, 2, 3.0, -1.0], [10, 1, 0.75, 1.5], [10, 2, 3.5, -1.25]])
    csv = write(tmp_path / "a.csv", "# a comment\r\nx, Y ,Frame,ped_id,label\r\n"
                + "".join(f"{r[2]},{r[3]},{r[0]:g},{r[1]:g},walker\r\n" for r in want))
    txt = write(tmp_path / "b.txt", "".join(f"{r[0]:g}\t{r[1]:g}\t{r[2]}\t{r[3]}\t9  9\n"
                                            for r in want))
    quoted = write(tmp_path / "c.csv", 'frame,id,x,y,note\n' + "".join(
        f'{r[0]:g},{r[1]:g},{r[2]},{r[3]},"a, b"\n' for r in want))
    for path in (csv, txt, quoted):
        s = tracks.read_tracks(path, fps=25)
        np.testing.assert_array_equal(np.c_[s.frame, s.agent, s.xy], want)
        np.testing.assert_array_equal(s.line, [3, 4, 5, 6] if path == csv else
                                      [1, 2, 3, 4] if path == txt else [2, 3, 4, 5])
        assert s.fps == 25 and s.units == "m" and len(s.sha256) == 64


BAD = {
    # name: (text, line, message part)
    "duplicate": ("frame,id,x,y\n0,1,0,0\n10,1,1,0\n10,1,1,0\n", 4, "duplicate of line 3"),
    "backwards": ("0 1 0 0\n10 1 1 0\n20 2 0 0\n5 1 2 0\n", 4, "goes backwards: after frame 10"),
    "nan": ("0 1 0 0\n10 1 nan 0\n", 2, "column 'x': not a finite number ('nan')"),
    "inf": ("frame,id,x,y\n0,1,0,-inf\n", 2, "column 'y': not a finite number"),
    "non_numeric": ("frame,id,x,y\n\n0,1,0,0\n10,1,abc,0\n", 4,
                    "column 'x': non-numeric value 'abc'"),
    "non_numeric_id": ("0 a 1 2\n", 1, "column 'id': non-numeric value 'a'"),
    "empty_value": ("frame,id,x,y\n0,1,,0\n", 2, "column 'x': empty value"),
    "missing_column": ("# made by hand\nframe,id,x\n0,1,2\n", 2, "the header names no 'y' column"),
    "twice": ("frame,id,x,y,X\n0,1,2,3,4\n", 1, "names the 'x' column twice"),
    "few_columns": ("0 1 2\n", 1, "expected at least 4 columns (frame, id, x, y), got 3"),
    "ragged": ("0 1 2 3\n10 1 2\n", 2, "expected 4 columns (as the first row), got 3"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_line_names_file_and_line(tmp_path, case):
    text, line, msg = BAD[case]
    path = write(tmp_path / "scene.csv", text)
    with pytest.raises(DataError) as e:
        tracks.read_tracks(path, fps=25)
    assert str(e.value).startswith(f"{path}:{line}: "), str(e.value)
    assert msg in str(e.value) and e.value.line == line and e.value.path == str(path)
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("fps", [0, -25, float("nan"), float("inf"), "fast"])
def test_non_positive_fps_and_bad_units(tmp_path, fps):
    path = write(tmp_path / "s.txt", "0 1 0 0\n")
    with pytest.raises(DataError, match="fps must be a positive number") as e:
        tracks.read_tracks(path, fps=fps)
    assert str(e.value).startswith(f"{path}: ")
    with pytest.raises(DataError, match="units must be one of m, px"):
        tracks.read_tracks(path, fps=25, units="km")


def test_empty_files_and_no_usable_track(tmp_path):
    for text, msg in (("", "no data rows"), ("# x\n\n", "no data rows"),
                      ("frame id x y\n", "no data rows after the header")):
        path = write(tmp_path / "e.txt", text)
        with pytest.raises(DataError, match=msg):
            tracks.read_tracks(path, fps=25)
    # 19 steps of 0.4 s: one short of a window of 8 + 12
    path = write(tmp_path / "short.txt", "".join(f"{10 * i} 1 {i} 0\n" for i in range(19)))
    scene = tracks.read_tracks(path, fps=25)
    with pytest.raises(DataError) as e:
        tracks.file_samples(scene, 8, 12, 4, 0.4, "m")
    assert str(e.value) == (f"{path}: no usable track: all 1 track pieces of the 1 ids are "
                            "shorter than 20 steps of 0.4 s (8 s) after resampling")
    with pytest.raises(DataError, match=r"at 1 fps consecutive frames lie 1 s apart.*--fps"):
        tracks.file_samples(tracks.read_tracks(path, fps=1), 8, 12, 4, 0.4, "m")


def test_units_and_the_scale_to_the_model():
    assert tracks.model_scale("m", None, "m") == 1 and tracks.model_scale("px", None, "px") == 1
    assert tracks.model_scale("px", 50.0, "m") == 1 / 50
    assert tracks.model_scale("m", 50.0, "px") == 50
    with pytest.raises(DataError, match="in px and the model works in m: give the scale"):
        tracks.model_scale("px", None, "m")


def folder(root: Path, fps: float, rng, scale: float = 1.0, files=(("train", 2), ("val", 1),
                                                                    ("test", 1)), n_agents=8):
    """A folder of walkers (meters x scale) at `fps`: every file 8 agents, 6-14 s each."""
    for split, n in files:
        for k in range(n):
            rows = []
            for i in range(n_agents):
                p0 = rng.uniform(-5, 5, 2)
                v = rng.normal(0, 1, 2)
                v = 1.2 * v / np.linalg.norm(v)
                f0, length = int(rng.integers(0, 60)), int(rng.integers(6 * fps, 14 * fps))
                for f in range(f0, f0 + length):
                    t = f / fps
                    x, y = (p0 + v * t + 0.1 * np.sin(t + i)) * scale
                    rows.append((f, i, x, y))
            rows.sort()
            write(root / split / f"scene{k}.txt", "".join(f"{f} {i} {x:.6f} {y:.6f}\n"
                                                          for f, i, x, y in rows))
    return root


def test_folder_in_pixels_with_a_scale_equals_the_folder_in_meters(tmp_path):
    m = folder(tmp_path / "m", 10, np.random.default_rng(3))
    px = folder(tmp_path / "px", 10, np.random.default_rng(3), scale=50.0)
    cfg = dataclasses.replace(DataConfig(dataset="eth"), tracks_fps=10.0)
    a = load_split("eth", "train", m, cfg)
    b = load_split("eth", "train", px, dataclasses.replace(cfg, tracks_units="px",
                                                           tracks_px_per_m=50.0))
    assert len(a) == len(b) > 0 and a.units == b.units == "m"
    np.testing.assert_allclose(b.obs, a.obs, atol=1e-5)
    np.testing.assert_allclose(b.nbr, a.nbr, atol=1e-5)
    assert a.identity["tracks"]["ids"] == 16 and a.identity["files"][0][0] == "train/scene0.txt"
    with pytest.raises(DataError, match="give the scale in pixels per meter"):
        load_split("eth", "train", px, dataclasses.replace(cfg, tracks_units="px"))
    with pytest.raises(DataError, match="give their folder"):
        load_split("eth", "train", None, cfg)
    with pytest.raises(DataError, match="split folder not found"):
        load_split("eth", "train", tmp_path, cfg)
    (tmp_path / "none" / "train").mkdir(parents=True)
    with pytest.raises(DataError, match=r"no track files \(\*.txt, \*.csv\)"):
        load_split("eth", "train", tmp_path / "none", cfg)


def test_with_tracks_takes_the_models_fps_and_refuses_what_it_cannot_convert(tmp_path):
    cfg = tiny_config()
    got = tracks.with_tracks(cfg, tmp_path / "mine", 12.5, None, None, rename=True)
    assert got.data.tracks_fps == 12.5 and got.data.tracks_units == "m" and got.name == "mine"
    assert tracks.with_tracks(got, tmp_path, None).data.tracks_fps == 12.5   # the model's own
    with pytest.raises(DataError, match="give the tracks' frame rate"):
        tracks.with_tracks(cfg, tmp_path, None)
    with pytest.raises(DataError, match="in px and the model works in m"):
        tracks.with_tracks(cfg, tmp_path, 25, "px")
    assert STEP_SECONDS["apolloscape"] == 0.5 and STEP_SECONDS["eth"] == STEP_SECONDS["sdd"] == 0.4


# ----------------------------------------------------------------------------- ETH-UCY at 25 fps
def write_25fps(src: Path, dest: Path) -> None:
    """An ETH-UCY file (frames 10 apart = 25 fps video) with every video frame filled in by
    linear interpolation between consecutive annotations of a pedestrian (none across a
    missing annotation), as CSV with a header in another column order."""
    a = np.loadtxt(src)
    out = []
    for pid in np.unique(a[:, 1]):
        t = a[a[:, 1] == pid]
        t = t[np.argsort(t[:, 0])]
        for j in range(len(t)):
            out.append((t[j, 0], pid, t[j, 2], t[j, 3]))
            if j + 1 < len(t) and t[j + 1, 0] - t[j, 0] == 10:
                for s in range(1, 10):
                    w = s / 10
                    out.append((t[j, 0] + s, pid, (1 - w) * t[j, 2] + w * t[j + 1, 2],
                                (1 - w) * t[j, 3] + w * t[j + 1, 3]))
    out.sort()
    write(dest, "id,y,frame,x\n" + "".join(f"{int(p)},{float(y)!r},{int(f)},{float(x)!r}\n"
                                           for f, p, x, y in out))


def resampled_split(data_root: str, split: str, tmp: Path, cfg: DataConfig):
    for src in sorted((Path(data_root) / "eth_ucy" / split / "test").glob("*.txt")):
        write_25fps(src, tmp / "test" / f"{src.stem}.csv")
    return (load_split(split, "test", data_root, cfg),
            load_split(split, "test", tmp, dataclasses.replace(cfg, tracks_fps=25.0)))


def assert_same_windows(ref: samples.Samples, got: samples.Samples):
    assert len(got) == len(ref) > 0 and got.scene_names == ref.scene_names
    for k in ("obs", "fut", "nbr", "nbr_fut"):
        np.testing.assert_allclose(getattr(got, k), getattr(ref, k), rtol=0, atol=1e-4, err_msg=k)
    for k in ("nbr_mask", "agent_id", "start_frame", "nbr_count", "scene"):
        np.testing.assert_array_equal(getattr(got, k), getattr(ref, k), err_msg=k)


def test_eth_ucy_zara1_at_25fps_gives_the_benchmark_windows_and_metrics(data_root, tmp_path):
    from dpiu_jax import evaluation
    ref, got = resampled_split(data_root, "zara1", tmp_path, DataConfig(dataset="zara1"))
    assert_same_windows(ref, got)
    r0 = evaluation.evaluate_baseline("constant-velocity", ref, [1], 12)
    r1 = evaluation.evaluate_baseline("constant-velocity", got, [1], 12)
    for m in ("minADE_1", "minFDE_1"):
        assert r1[m] == pytest.approx(r0[m], abs=1e-6)
    t = got.identity["tracks"]
    assert t["fps"] == 25 and t["step_s"] == 0.4 and t["ids"] == 148 and t["too_short"] > 0


@pytest.mark.slow
@pytest.mark.parametrize("split", ETH_UCY)
def test_eth_ucy_at_25fps_gives_the_shipped_models_metrics(data_root, tmp_path, split):
    """Every test split: the same windows, and the shipped model's minADE_20 / minFDE_20 on
    the re-read file equal those on the original file."""
    from dpiu_jax import evaluation
    cfg, params, banks, _ = models.load_checkpoint(ROOT / "checkpoints" / split)
    ref, got = resampled_split(data_root, split, tmp_path, cfg.data)
    assert_same_windows(ref, got)
    r0, _ = evaluation.evaluate_model(cfg, params, banks, ref, [20])
    r1, _ = evaluation.evaluate_model(cfg, params, banks, got, [20])
    for m in ("minADE_20", "minFDE_20"):
        assert r1[m] == pytest.approx(r0[m], abs=1e-4), (split, m)


# ----------------------------------------------------------------------------- predict_tracks
FPS, AT = 12.0, 150.0        # 0.4 s = 4.8 frames: the grid falls between the rows


def walker(aid, start, stop, p0, v, curve=0.0):
    frames = np.arange(start, stop + 1, dtype=float)
    t = frames / FPS
    xy = np.stack([p0[0] + v[0] * t, p0[1] + v[1] * t + curve * t ** 2], 1)
    return [(f, aid, x, y) for f, (x, y) in zip(frames, xy)]


def crowd():
    """Agent 1 and seven others complete over the window ending at AT; agent 99 arrives
    late (3 steps before AT) right next to agent 1; agent 50 left long before."""
    rows = walker(1, 0, 160, (0.0, 0.0), (1.0, 0.2), 0.01)
    for i, d in enumerate((5.0, 1.0, 3.0, 9.0, 2.0, 7.0, 4.0)):      # distances from agent 1
        rows += walker(10 + i, 20 + i, 155, (d, 3.0), (1.0, 0.2 - 0.3 / 12.5), 0.01)
    rows += walker(99, 140, 160, (0.2, 1.5), (1.0, 0.2))
    rows += walker(50, 0, 60, (0.0, 0.0), (0.5, 0.0))
    rows.sort()
    a = np.asarray(rows)
    return a


class StubPredictor(Predictor):
    """A Predictor whose model is a recorded stand-in (no network): `predict` returns, per
    future k, the last observed point moved by (step + k) x 0.1 along x, probability 1/k."""

    def __init__(self, cfg):                         # no parameters, no banks
        self.cfg, self.calls = cfg, []

    def predict(self, past, neighbours=None, neighbour_mask=None, *, k=20, key=None):
        self.calls.append((np.asarray(past), np.asarray(neighbours), np.asarray(neighbour_mask)))
        n, T = past.shape[0], self.cfg.data.t_pred
        steps = np.arange(1, T + 1)[None, None, :, None] + np.arange(k)[None, :, None, None]
        traj = past[:, None, None, -1] + steps * np.array([0.1, 0.0])
        return Prediction(traj, traj[:, :, -1], np.full((n, k), 1.0 / k))


def hand_window(a, aid, frames):
    mine = a[a[:, 1] == aid]
    return by_hand(mine[:, 0], mine[:, 2:], frames)


def test_predict_tracks_neighbours_are_the_nearest_complete_agents_capped():
    cfg = tiny_config()                                  # max_neighbors 4, 8 + 12 steps
    a = crowd()
    scene = tracks.SceneTracks.from_arrays(a[:, 0], a[:, 1], a[:, 2:], fps=FPS)
    p = StubPredictor(cfg)
    out = p.predict_tracks(scene, AT, k=3)
    frames = AT - 4.8 * np.arange(7, -1, -1)
    assert sorted(out) == [1, 10, 11, 12, 13, 14, 15, 16] and 99 not in out and 50 not in out
    assert out.waiting == (99,)
    np.testing.assert_allclose(out.past_frames, frames)
    np.testing.assert_allclose(out.frames, AT + 4.8 * np.arange(1, 13))
    np.testing.assert_allclose(out.times, out.frames / FPS)
    # agent 1: the 4 nearest of the 7 others at AT, by hand
    past = {i: hand_window(a, i, frames) for i in out}
    d = {i: np.linalg.norm(past[i][-1] - past[1][-1]) for i in out if i != 1}
    nearest = sorted(d, key=d.get)[:4]
    f = out[1]
    assert list(f.neighbours) == nearest == [11, 14, 12, 16] and f.neighbours_found == 7
    np.testing.assert_allclose(f.past, past[1], atol=1e-12)
    obs, nbr, mask = p.calls[0]
    row = list(out).index(1)
    np.testing.assert_allclose(obs[row], past[1], atol=1e-5)
    assert mask[row].all() and nbr.shape[1] == cfg.data.max_neighbors
    for j, i in enumerate(nearest):
        np.testing.assert_allclose(nbr[row, j], past[i], atol=1e-5)
    # the stand-in's futures come back as they were made (meters in, meters out)
    np.testing.assert_allclose(f.traj[2, 0], past[1][-1] + [0.3, 0.0], atol=1e-5)
    np.testing.assert_allclose(f.probs, 1 / 3)
    rows = out.to_csv().splitlines()
    assert rows[0] == "id,k,step,frame,time,x,y,prob" and len(rows) == 1 + 8 * 3 * 12
    first = rows[1].split(",")
    assert first[:3] == ["1", "0", "1"] and float(first[3]) == pytest.approx(AT + 4.8)
    assert float(first[4]) == pytest.approx((AT + 4.8) / FPS)


def test_predict_tracks_alone_in_pixels_and_with_nobody_ready():
    cfg = tiny_config()
    a = np.asarray(walker(3, 0, 100, (1.0, 2.0), (1.5, 0.0)))
    px = tracks.SceneTracks.from_arrays(a[:, 0], a[:, 1], a[:, 2:] * 40.0, fps=FPS, units="px",
                                        px_per_m=40.0)
    p = StubPredictor(cfg)
    out = p.predict_tracks(px, None, k=2)                # the last frame: 100
    assert list(out) == [3] and out.at == 100 and out[3].neighbours == ()
    obs, nbr, mask = p.calls[0]
    assert not mask.any() and not nbr.any()
    frames = 100 - 4.8 * np.arange(7, -1, -1)
    np.testing.assert_allclose(obs[0], hand_window(a, 3, frames), atol=1e-5)       # meters in
    np.testing.assert_allclose(out[3].past, hand_window(a, 3, frames) * 40, atol=1e-4)  # px out
    np.testing.assert_allclose(out[3].traj[1, 0], out[3].past[-1] + [0.2 * 40, 0], atol=1e-3)
    assert out.units == "px"
    with pytest.raises(DataError) as e:                  # 20 frames of past, 33.6 needed
        p.predict_tracks(px, 20, k=2)
    assert str(e.value) == ("<arrays>: no agent has a full observed window ending at frame 20: "
                            "8 steps of 0.4 s (frames -13.6 to 20 at 12 fps) without a gap of "
                            "more than one step; 1 ids are there at that frame (3) but with a "
                            "shorter past; pick another frame with --at")
    with pytest.raises(DataError, match="frame 101 lies outside the file's frames 0 to 100"):
        p.predict_tracks(px, 101, k=2)
    with pytest.raises(ValueError, match="k = 7 futures asked for"):
        p.predict_tracks(px, None, k=7)
    with pytest.raises(DataError, match="in px and the model works in m"):
        p.predict_tracks(dataclasses.replace(px, px_per_m=None), None, k=2)


@pytest.mark.slow
def test_predict_tracks_with_a_model_equals_predict_on_windows_made_by_hand():
    """The real network (the tiny config, random weights): predict_tracks gives what
    `Predictor.predict` gives on the windows and neighbours built by hand, bit for bit."""
    import jax

    cfg, params, banks = random_model()
    p = Predictor(cfg, params, banks)
    a = crowd()
    scene = tracks.SceneTracks.from_arrays(a[:, 0], a[:, 1], a[:, 2:], fps=FPS)
    out = p.predict_tracks(scene, AT, k=4, key=jax.random.key(2))
    frames = AT - 4.8 * np.arange(7, -1, -1)
    ids = sorted(out)
    past = np.stack([hand_window(a, i, frames) for i in ids])
    nbr = np.zeros((len(ids), 4, 8, 2))
    for r, i in enumerate(ids):
        d = np.linalg.norm(past[:, -1] - past[r, -1], axis=1)
        d[r] = np.inf
        nbr[r] = past[np.argsort(d, kind="stable")[:4]]
    ref = p.predict(past.astype(np.float32), nbr.astype(np.float32), np.ones((len(ids), 4), bool),
                    k=4, key=jax.random.key(2))
    for r, i in enumerate(ids):
        np.testing.assert_allclose(out[i].traj, ref.traj[r], atol=1e-4)
        np.testing.assert_allclose(out[i].probs, ref.probs[r], atol=1e-5)
        assert np.isfinite(out[i].traj).all() and out[i].probs.sum() == pytest.approx(1, abs=1e-5)
    alone = tracks.SceneTracks.from_arrays(*(lambda w: (w[:, 0], w[:, 1], w[:, 2:]))(
        np.asarray(walker(3, 0, 100, (1.0, 2.0), (1.5, 0.0)))), fps=FPS)
    one = p.predict_tracks(alone, None, k=4, key=jax.random.key(2))
    assert list(one) == [3] and one[3].neighbours == () and np.isfinite(one[3].traj).all()


# ----------------------------------------------------------------------------- command lines
def _run(*args, timeout=3600):
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    return subprocess.run([sys.executable, *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=timeout, env=env)


def _predict_cmd():
    """`dpiu-predict` as installed, or the same entry point through the interpreter."""
    exe = Path(sys.executable).with_name("dpiu-predict")
    if exe.is_file():
        return [str(exe)]
    return [sys.executable, "-c", "import sys; from dpiu_jax.cli import predict_main; "
            "sys.argv[0] = 'dpiu-predict'; predict_main()"]


@pytest.mark.slow
def test_dpiu_predict_end_to_end_with_a_plot(tmp_path):
    a = crowd()
    scene = write(tmp_path / "scene.csv", "frame,id,x,y,kind\n" + "".join(
        f"{f:g},{i:g},{x:.5f},{y:.5f},ped\n" for f, i, x, y in a))
    out, png = tmp_path / "out" / "forecasts.csv", tmp_path / "scene.png"
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    r = subprocess.run(_predict_cmd() + ["--checkpoint", "eth", "--tracks", str(scene), "--fps",
                                         "12", "--out", str(out), "--at", "150", "--k", "5",
                                         "--plot", str(png)],
                       cwd=ROOT, capture_output=True, text=True, timeout=3600, env=env)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "8 agents forecast at frame 150" in r.stdout and "not forecast: 1 ids" in r.stdout
    rows = np.genfromtxt(out, delimiter=",", names=True)
    assert rows.dtype.names == ("id", "k", "step", "frame", "time", "x", "y", "prob")
    assert len(rows) == 8 * 5 * 12 and set(rows["id"]) == {1, 10, 11, 12, 13, 14, 15, 16}
    np.testing.assert_allclose(rows["frame"], 150 + 4.8 * rows["step"], atol=1e-6)
    np.testing.assert_allclose(rows["time"], rows["frame"] / 12, rtol=1e-9)
    for i in set(rows["id"]):
        p = rows["prob"][(rows["id"] == i) & (rows["step"] == 1)]
        assert p.sum() == pytest.approx(1, abs=1e-4) and (np.diff(p) <= 1e-7).all()
    assert not list(out.parent.glob(".*tmp"))
    import matplotlib.image as mpimg
    img = mpimg.imread(png)
    assert img.shape[0] > 100 and img.shape[1] > 100
    ink = (img[..., :3] < 0.9).any(-1)                   # anything not (near) white
    assert 0.01 < ink.mean() < 0.9 and img[..., :3].std() > 0.05
    # a bad file: one line with the file and line, exit 2, nothing written
    bad = write(tmp_path / "bad.csv", "frame,id,x,y\n0,1,0,0\n0,1,1,1\n")
    r = subprocess.run(_predict_cmd() + ["--checkpoint", "eth", "--tracks", str(bad), "--fps",
                                         "25", "--out", str(tmp_path / "none.csv")],
                       cwd=ROOT, capture_output=True, text=True, timeout=600, env=env)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert r.stderr.strip().splitlines()[-1] == (f"error: {bad}:3: duplicate of line 2: frame 0 "
                                                 "of id 1 appears twice (one row per frame and id)")
    assert not (tmp_path / "none.csv").exists()


@pytest.mark.slow
def test_train_fine_tune_and_evaluate_on_a_folder(tmp_path):
    """train.py --data (the tiny config), evaluate.py --data on that run, and a fine-tune with
    --init-from it; a bad file stops training before any workdir exists."""
    data = folder(tmp_path / "mydata", 10, np.random.default_rng(1))
    wd = tmp_path / "run"
    small = ["--set", "train.batch_size=16"]
    r = _run("train.py", "--data", str(data), "--fps", "10", "--config", "test", "--workdir",
             str(wd), "--no-progress", *small)
    assert r.returncode == 0, r.stderr[-3000:]
    assert f"[tracks] {data} train: " in r.stdout and "shorter than 20 steps dropped" in r.stdout
    saved = json.loads((wd / "config.json").read_text())
    assert saved["name"] == "mydata" and saved["data"]["tracks_fps"] == 10.0
    cfg, _, _, meta = models.load_checkpoint(wd)
    assert cfg.data.tracks_fps == 10 and meta["data"]["tracks"]["step_s"] == 0.4
    # evaluate on the folder's test split: the run knows its fps
    out = tmp_path / "eval.json"
    r = _run("evaluate.py", "--checkpoint", str(wd), "--data", str(data), "--k", "3",
             "--no-calibration", "--json", str(out))
    assert r.returncode == 0, r.stderr[-3000:]
    rec = json.loads(out.read_text())
    test = load_split("synthetic", "test", data, cfg.data)
    assert rec["n"] == len(test) > 0 and rec["tracks"]["fps"] == 10 and rec["minFDE_3"] > 0
    assert f"[tracks] {data} test: {len(test)} samples" in r.stdout
    # fine-tune from the run: only the stages after the model's own run, on the folder
    r = _run("train.py", "--data", str(data), "--fps", "10", "--init-from", str(wd),
             "--workdir", str(tmp_path / "tuned"), "--no-progress", *small)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "[chain] epoch" in r.stdout and "[ae] epoch" not in r.stdout
    tuned, tparams, _, _ = models.load_checkpoint(tmp_path / "tuned")
    _, params, _, _ = models.load_checkpoint(wd)
    assert tuned.data.tracks_fps == 10 and tuned.name == "mydata"
    import jax
    for x, y in zip(jax.tree.leaves(params["ae"]), jax.tree.leaves(tparams["ae"])):
        np.testing.assert_array_equal(x, y)               # the encoders come from the run
    # a bad row in train/: one line, exit 2, no workdir made
    shutil.copytree(data, tmp_path / "broken")
    write(tmp_path / "broken" / "train" / "zz.csv", "frame,id,x,y\n0,1,0,0\n10,1,nan,0\n")
    r = _run("train.py", "--data", str(tmp_path / "broken"), "--fps", "10", "--config", "test",
             "--workdir", str(tmp_path / "never"), "--no-progress")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert r.stderr.strip().splitlines()[-1] == (
        f"error: {tmp_path / 'broken' / 'train' / 'zz.csv'}:3: column 'x': not a finite number "
        "('nan')")
    assert not (tmp_path / "never").exists()
