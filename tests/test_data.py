"""Tests of dpiu_jax.data: readers, the sample rule, Samples, batching."""
from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np
import pytest

from dpiu_jax.config import DataConfig
from dpiu_jax.data import (DATASETS, DataError, Samples, batch_from_samples, concatenate,
                           iterate_batches, load_split, num_batches, sdd, synthetic, windows)
from dpiu_jax.data.batching import epoch_order

CFG = DataConfig()
APOLLO = dataclasses.replace(CFG, dataset="apolloscape", t_obs=6, t_pred=6)


# ----------------------------------------------------------------------------- helpers
def write(root: Path, rel: str, text: str | bytes) -> Path:
    p = root / rel
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_bytes(text.encode() if isinstance(text, str) else text)
    return p


def track_lines(agent, frames, x0=0.0, y0=0.0, dx=0.5, step=10):
    return [f"{f}\t{agent}\t{x0 + dx * (f - frames[0]) / step:.3f}\t{y0:.3f}" for f in frames]


def eth_file(root: Path, lines: list[str], name="a.txt", eol="\n") -> Path:
    return write(root, f"eth_ucy/eth/test/{name}", eol.join(lines) + eol)


def load_eth(root: Path, cfg: DataConfig = CFG) -> Samples:
    return load_split("eth", "test", root, cfg)


# ----------------------------------------------------------------------------- real data
@pytest.fixture(scope="module")
def eth_test(data_root):
    return load_split("eth", "test", data_root, CFG)


@pytest.fixture(scope="module")
def sdd_test(data_root):
    return load_split("sdd", "test", data_root, CFG)


def test_eth_test_count(eth_test):
    assert len(eth_test) == 364
    assert eth_test.units == "m" and eth_test.scene_names == ("biwi_eth",)
    assert eth_test.identity["files"][0][0] == "eth_ucy/eth/test/biwi_eth.txt"


def test_sdd_test_count(sdd_test):
    assert len(sdd_test) == 2829
    assert sdd_test.units == "px" and len(sdd_test.scene_names) == 17


def test_sdd_val_is_named_train_files(data_root):
    val = load_split("sdd", "val", data_root, CFG)
    assert tuple(val.scene_names) == tuple(sorted(sdd.VAL_FILES))
    files = sdd.split_files("train", data_root)
    assert not {p.stem for p in files} & set(sdd.VAL_FILES)
    assert len(files) + len(sdd.VAL_FILES) == 30


def test_apolloscape_types(data_root):
    s = load_split("apolloscape", "val", data_root, APOLLO)
    assert len(s) > 0 and s.obs.shape[1:] == (6, 2) and s.fut.shape[1:] == (6, 2)
    assert set(np.unique(s.agent_type)) <= {1, 2, 3, 4, 5}
    assert [f[0] for f in s.identity["files"]] == [
        f"apolloscape/prediction_train/result_9061_{k}_frame.txt" for k in (1, 7, 8)]


def test_real_neighbours_nearest_first(eth_test):
    s = eth_test
    assert s.nbr.shape == (len(s), CFG.max_neighbors, CFG.t_obs, 2)
    assert s.nbr_fut.shape == (len(s), CFG.max_neighbors, CFG.t_pred, 2)
    np.testing.assert_array_equal(s.nbr_mask.sum(1), np.minimum(s.nbr_count, CFG.max_neighbors))
    assert not s.nbr[~s.nbr_mask].any() and not s.nbr_fut[~s.nbr_mask].any()
    d = np.linalg.norm(s.nbr[:, :, -1] - s.obs[:, None, -1], axis=-1)
    d = np.where(s.nbr_mask, d, 1e9)
    assert (np.diff(d, axis=1)[s.nbr_mask[:, 1:]] >= 0).all()
    # masks are left-aligned: valid neighbours first
    assert (s.nbr_mask[:, :-1] >= s.nbr_mask[:, 1:]).all()


def test_reversal_is_involution(eth_test):
    r = eth_test.reversed()
    assert r != eth_test and r.identity["reversed"]
    assert r.reversed() == eth_test
    np.testing.assert_array_equal(r.obs[:, 0], eth_test.fut[:, -1])
    np.testing.assert_array_equal(r.fut[:, -1], eth_test.obs[:, 0])
    np.testing.assert_array_equal(r.nbr[:, :, 0], eth_test.nbr_fut[:, :, -1])
    both = concatenate([eth_test, r])
    assert len(both) == 2 * len(eth_test) and both.identity["parts"] == [False, True]


def test_mirror_negates_y_and_bank_samples_doubles(eth_test):
    from dpiu_jax.train.loop import bank_samples
    m = eth_test.mirrored()
    assert m != eth_test and m.identity["mirrored"] and m.mirrored() == eth_test
    np.testing.assert_array_equal(m.obs[..., 0], eth_test.obs[..., 0])
    np.testing.assert_array_equal(m.fut[..., 1], -eth_test.fut[..., 1])
    np.testing.assert_array_equal(m.nbr_fut[..., 1], -eth_test.nbr_fut[..., 1])
    assert not m.nbr[~m.nbr_mask].any()
    # distances, hence every metric target, are unchanged by a mirror
    np.testing.assert_allclose(np.linalg.norm(m.fut - m.obs[:, -1:], axis=-1),
                               np.linalg.norm(eth_test.fut - eth_test.obs[:, -1:], axis=-1))
    both = bank_samples(eth_test, ("reverse", "mirror"))
    assert len(both) == 4 * len(eth_test)
    np.testing.assert_array_equal(both.obs[3 * len(eth_test):], eth_test.reversed().mirrored().obs)
    with pytest.raises(ValueError, match="unknown bank augmentation 'flip'"):
        bank_samples(eth_test, ("flip",))


# ----------------------------------------------------------------------------- bad inputs
BAD_FILES = {
    "columns": ("0\t1\t1.0\t2.0\n10\t1\t1.5\n", 2, "expected 4 columns, got 3"),
    "too_many": ("0 1 1.0 2.0 5\n", 1, "expected 4 columns, got 5"),
    "non_numeric": ("0\t1\t1.0\t2.0\n\n10\t1\tabc\t2.0\n", 3, "non-numeric value 'abc'"),
    "nan": ("0\t1\tnan\t2.0\n", 1, "non-finite"),
    "inf": ("0\t1\t1.0\t2.0\n10\t1\t1.0\t-inf\n", 2, "non-finite"),
    "conflict": ("0\t1\t1.0\t2.0\n10\t1\t1.0\t2.0\n0\t1\t1.5\t2.0\n", 3, "line 1"),
}


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_bad_line_names_file_and_line(tmp_path, case):
    text, line, msg = BAD_FILES[case]
    path = write(tmp_path, "eth_ucy/eth/test/bad.txt", text)
    with pytest.raises(DataError) as e:
        load_eth(tmp_path)
    assert f"{path}:{line}: " in str(e.value) and msg in str(e.value)
    assert e.value.line == line and e.value.path == str(path)


@pytest.mark.parametrize("text", ["", "\n\n  \r\n"])
def test_empty_file(tmp_path, text):
    path = write(tmp_path, "eth_ucy/eth/test/empty.txt", text)
    with pytest.raises(DataError, match="empty") as e:
        load_eth(tmp_path)
    assert str(e.value).startswith(f"{path}: ")


def test_missing_split_folder_and_no_files(tmp_path):
    (tmp_path / "eth_ucy" / "eth").mkdir(parents=True)
    with pytest.raises(DataError, match="split folder not found") as e:
        load_eth(tmp_path)
    assert str(tmp_path / "eth_ucy" / "eth" / "test") in str(e.value)
    (tmp_path / "eth_ucy" / "eth" / "test").mkdir()
    write(tmp_path, "eth_ucy/eth/test/notes.md", "x")
    with pytest.raises(DataError, match="no .txt files"):
        load_eth(tmp_path)
    with pytest.raises(DataError, match="data root not found"):
        load_split("eth", "test", tmp_path / "nope", CFG)


def test_unknown_dataset_and_split(tmp_path):
    with pytest.raises(DataError) as e:
        load_split("eht", "test", tmp_path, CFG)
    assert "'eht'" in str(e.value) and all(d in str(e.value) for d in DATASETS)
    with pytest.raises(DataError, match="unknown split 'dev'.*train, val, test"):
        load_split("eth", "dev", tmp_path, CFG)


def test_apolloscape_bad_columns_and_missing_split(tmp_path):
    rows = "0 1 2 1.0 2.0 0 1 1 1 0\r\n1 1 2 1.0 2.0 0 1 1\r\n"
    path = write(tmp_path, "apolloscape/prediction_train/result_9061_1_frame.txt", rows)
    with pytest.raises(DataError) as e:
        load_split("apolloscape", "val", tmp_path, APOLLO)
    assert f"{path}:2: expected 10 columns, got 8" in str(e.value)
    with pytest.raises(DataError, match="no files of recordings"):
        load_split("apolloscape", "test", tmp_path, APOLLO)


# ----------------------------------------------------------------------------- rules
def test_duplicate_identical_rows_dropped(tmp_path):
    lines = track_lines(1, list(range(0, 200, 10)))
    eth_file(tmp_path, lines, "a.txt")
    ref = load_eth(tmp_path)
    eth_file(tmp_path, lines[:5] + [lines[3]] + lines[5:], "a.txt")
    dup = load_eth(tmp_path)
    assert len(ref) == len(dup) == 1
    np.testing.assert_array_equal(ref.obs, dup.obs)
    np.testing.assert_array_equal(ref.fut, dup.fut)


def test_gap_splits_track(tmp_path):
    frames = [f for f in range(0, 410, 10) if f != 100]    # gap at 100: segments 0..90, 110..400
    eth_file(tmp_path, track_lines(1, frames))
    s = load_eth(tmp_path)
    np.testing.assert_array_equal(s.start_frame, np.arange(110, 220, 10))
    assert len(s) == 11
    # an off-grid frame also breaks the track
    frames = list(range(0, 200, 10)) + [195] + list(range(200, 300, 10))
    eth_file(tmp_path, track_lines(1, sorted(frames)))
    s = load_eth(tmp_path)
    assert s.start_frame.tolist() == [0.0]


def test_crlf_tabs_blank_lines_and_float_ids(tmp_path):
    lines = track_lines(1, list(range(0, 250, 10))) + track_lines(2, list(range(50, 300, 10)), y0=3)
    eth_file(tmp_path, lines)
    ref = load_eth(tmp_path)
    messy = [ln.replace("\t", "  ") for ln in lines]
    messy = [f"{float(a.split()[0])} {float(a.split()[1])} {a.split(None, 2)[2]}" for a in messy]
    messy.insert(7, "")
    eth_file(tmp_path, messy, eol="\r\n")
    got = load_eth(tmp_path)
    assert len(ref) == 6 + 6 and got.identity["files"][0][2] == len(lines)
    for k in ("obs", "fut", "nbr", "nbr_mask", "agent_id", "start_frame"):
        np.testing.assert_array_equal(getattr(ref, k), getattr(got, k))


def test_frame_step_is_mode():
    assert windows.frame_step(np.array([0, 10, 20, 30, 35, 40, 60.0])) == 10.0
    assert windows.frame_step(np.array([5.0, 5.0])) is None


def test_neighbour_padding_small(tmp_path):
    fr = list(range(0, 200, 10))
    lines = (track_lines(1, fr, y0=0.0) + track_lines(2, fr, y0=5.0) + track_lines(3, fr, y0=1.0)
             + track_lines(4, fr[:10]))                          # 4 is incomplete: never a neighbour
    eth_file(tmp_path, lines)
    s = load_eth(tmp_path, dataclasses.replace(CFG, max_neighbors=4))
    assert len(s) == 3 and s.nbr.shape == (3, 4, 8, 2) and s.nbr_mask.shape == (3, 4)
    np.testing.assert_array_equal(s.nbr_mask, [[1, 1, 0, 0]] * 3)
    np.testing.assert_array_equal(s.nbr_count, [2, 2, 2])
    i1 = int(np.flatnonzero(s.agent_id == 1)[0])
    np.testing.assert_allclose(s.nbr[i1, 0, :, 1], 1.0)           # agent 3 (1 m) before agent 2 (5 m)
    np.testing.assert_allclose(s.nbr[i1, 1, :, 1], 5.0)
    assert not s.nbr[:, 2:].any() and not s.nbr_fut[:, 2:].any()
    capped = load_eth(tmp_path, dataclasses.replace(CFG, max_neighbors=1))
    np.testing.assert_array_equal(capped.nbr_mask.sum(1), [1, 1, 1])
    np.testing.assert_array_equal(capped.nbr_count, [2, 2, 2])


# ----------------------------------------------------------------------------- SDD grouping
def brute_force_groups(tracklets, t_obs, dist, time_thresh=0):
    """PECNet's greedy grouping, written with plain loops. tracklets: list of (frames, xy)."""
    remaining = list(range(len(tracklets)))
    groups = []
    while remaining:
        seed = remaining.pop(0)
        fs, ps = tracklets[seed]
        group = [seed]
        for j in list(remaining):
            fj, pj = tracklets[j]
            mt = min(min(abs(fs[0] - t) for t in fj[:t_obs]), min(abs(fj[0] - t) for t in fs[:t_obs]))
            md = min(np.hypot(*(ps[a] - pj[b])) for a in range(t_obs) for b in range(t_obs))
            if mt <= time_thresh and md <= dist:
                group.append(j)
                remaining.remove(j)
        groups.append(group)
    return groups


def test_sdd_grouping_matches_brute_force(tmp_path):
    rng = np.random.default_rng(3)
    tracklets, rows = [], []
    for k in range(24):
        start = 12 * int(rng.integers(0, 14))
        frames = start + 12 * np.arange(20)
        xy = rng.uniform(0, 300, 2) + np.cumsum(rng.normal(0, 8, (20, 2)), axis=0)
        tracklets.append((frames, xy))
        rows += [(f, 100 + 7 * k, x, y) for f, (x, y) in zip(frames, xy)]
    rows.sort(key=lambda r: (r[0], -r[1]))                       # file order = by frame, ids descending
    order = []                                                    # tracklets by first appearance
    for r in rows:
        k = (r[1] - 100) // 7
        if k not in order:
            order.append(k)
    text = "\r\n".join(f"{f} {a} {x:.4f} {y:.4f}" for f, a, x, y in rows)
    write(tmp_path, "sdd/trajnet_pixels/test/toy_0.txt", text)
    cfg = dataclasses.replace(CFG, max_neighbors=32)
    s = load_split("sdd", "test", tmp_path, cfg)
    assert len(s) == 24
    expect = brute_force_groups([tracklets[k] for k in order], 8, cfg.sdd_dist_thresh)
    expect = [sorted(100 + 7 * order[i] for i in g) for g in expect]
    assert any(len(g) > 2 for g in expect) and any(len(g) == 1 for g in expect)
    by_id = {int(a): i for i, a in enumerate(s.agent_id)}
    for g in expect:
        for a in g:
            i = by_id[a]
            assert s.nbr_count[i] == len(g) - 1
            got = {int(s.agent_id[j]) for j in range(len(s))
                   for n in range(cfg.max_neighbors) if s.nbr_mask[i, n]
                   and np.array_equal(s.nbr[i, n], s.obs[j])}
            assert got == set(g) - {a}


# ----------------------------------------------------------------------------- synthetic
def test_synthetic_deterministic_and_fast():
    t = time.perf_counter()
    a = load_split("synthetic", "train", None, CFG)
    assert time.perf_counter() - t < 2.0
    b = load_split("synthetic", "train", "/does/not/matter", CFG)
    assert a == b and len(a) == CFG.synthetic_scenes * CFG.synthetic_agents
    v = load_split("synthetic", "val", None, CFG)
    assert not np.array_equal(a.obs, v.obs) and a.identity["seed"] != v.identity["seed"]
    full = np.concatenate([a.obs, a.fut], axis=1)
    speed = np.linalg.norm(np.diff(full, axis=1), axis=-1).mean()
    assert 0.3 < speed < 0.7
    assert np.isfinite(full).all() and a.nbr_mask.sum(1).min() == CFG.synthetic_agents - 1


def test_synthetic_agents_avoid_each_other():
    traj = synthetic.simulate(40, 6, 20, seed=1)
    d = np.linalg.norm(traj[:, :, :, None] - traj[:, :, None, :], axis=-1)
    d[:, :, np.arange(6), np.arange(6)] = np.inf
    assert d.min() > 0.25


# ----------------------------------------------------------------------------- batching
def test_batches_cover_every_sample_once():
    s = load_split("synthetic", "test", None, dataclasses.replace(CFG, synthetic_scenes=7))
    n, bs = len(s), 16                                            # 42 samples -> 3 batches
    for shuffle in (False, True):
        seen = []
        batches = list(iterate_batches(s, bs, shuffle=shuffle, seed=5, epoch=2))
        assert len(batches) == num_batches(n, bs) == 3
        for b in batches:
            assert b.obs.shape == (bs, 8, 2) and b.nbr.shape == (bs, 8, 8, 2)
            assert b.mask.dtype == bool and b.agent_type.dtype == np.int32
            assert b.obs.dtype == np.float32
            seen += [tuple(o.ravel()) for o in b.obs[b.mask]]
        assert batches[-1].mask.sum() == n - 2 * bs and batches[0].mask.all()
        assert sorted(seen) == sorted(tuple(o.ravel()) for o in s.obs)
    np.testing.assert_array_equal(epoch_order(n, shuffle=True, seed=5, epoch=2),
                                  epoch_order(n, shuffle=True, seed=5, epoch=2))
    assert not np.array_equal(epoch_order(n, shuffle=True, seed=5, epoch=2),
                              epoch_order(n, shuffle=True, seed=5, epoch=3))
    b = batch_from_samples(s, np.array([3, 4]), 4)
    np.testing.assert_array_equal(b.mask, [True, True, False, False])
    np.testing.assert_array_equal(b.obs[2], s.obs[3])
    assert num_batches(0, 4) == 0 and list(iterate_batches(s.subset(np.zeros(0, int)), 4)) == []
