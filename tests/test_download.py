"""`python -m dpiu_jax.data.download`: the real code path against a local HTTP server.

The server (127.0.0.1, random port, honours `Range: bytes=N-`) serves small fake files at the
real sources' URL paths (`--mirror` swaps only scheme and host), with the real archive
structure; the manifest is monkeypatched to the fake files' sha256. No internet is used.
"""
from __future__ import annotations

import errno
import hashlib
import importlib.util
import io
import os
import pickle
import re
import socket
import sys
import zipfile
from pathlib import Path
from urllib.parse import urlsplit

import pytest

import helpers
from dpiu_jax.data import download, sources

DATASETS = ("eth_ucy", "sdd", "apolloscape")
HAS_PANDAS = importlib.util.find_spec("pandas") is not None
_READ_PICKLE = download._read_pickle
# Fake SDD test pickle rows (frame, trackId, x, y); each scene gets the same two rows.
_ROWS = [(0, 28.0, 1539.5, 578.0), (12, 28.0, 0.1 + 0.2, 1e-05)]
_TEXT = b"0 28 1539.5 578.0\n12 28 0.30000000000000004 1e-05\n"


@pytest.fixture
def server():
    with helpers.local_server() as srv:
        yield srv


def _fake_sources() -> tuple[dict[str, bytes], dict[str, dict[str, bytes]]]:
    """Fake content at the real URL paths: ({url path: bytes}, {dataset: {rel: bytes}})."""
    files, content = {}, {}
    for ds, srcs in sources.SOURCES.items():
        out = content[ds] = {}
        for src in srcs:
            path = urlsplit(src.url).path
            if src.zip_root is None and src.dest.endswith(".pkl"):
                scenes = sorted(Path(r).stem for r in sources.SHA256[ds] if "/test/" in r)
                rows = [(s, *row) for s in scenes for row in _ROWS]
                table = {c: [r[k] for r in rows]
                         for k, c in enumerate(("sceneId", "frame", "trackId", "x", "y"))}
                out[src.dest] = files[path] = pickle.dumps(table)
                out.update({f"trajnet_pixels/test/{s}.txt": _TEXT for s in scenes})
            elif src.zip_root is None:
                out[src.dest] = files[path] = f"{ds} {src.dest}\r\n1 2 3.5 4.0".encode()
            else:  # a zip with the source's member names, plus members to be skipped
                buf = io.BytesIO()
                with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
                    for rel in sorted(r for r in sources.SHA256[ds] if r.startswith(src.dest)):
                        out[rel] = f"{ds} {rel}\n".encode()
                        below = rel[len(src.dest):]
                        zf.writestr((src.zip_root + below) if src.zip_root
                                    else src.dest + below.rsplit("/", 1)[-1], out[rel])
                    zf.writestr(src.zip_root + "README.md", b"not in the manifest")
                    zf.writestr("__MACOSX/._x.txt", b"junk")
                    zf.writestr("other/model.py", b"junk")
                files[path] = buf.getvalue()
    return files, content


@pytest.fixture
def world(server, monkeypatch):
    """The server filled with fake sources; the manifest patched to their sums."""
    files, content = _fake_sources()
    server.files.update(files)
    monkeypatch.setattr(sources, "SHA256", {
        ds: {rel: hashlib.sha256(b).hexdigest() for rel, b in c.items()}
        for ds, c in content.items()})
    if not HAS_PANDAS:  # the fake pickle is a plain dict, which pandas reads the same way
        monkeypatch.setattr(download, "_read_pickle", lambda p: pickle.loads(p.read_bytes()))
    return content


def _run(capsys, *argv) -> tuple[int, str]:
    try:
        download.main([str(a) for a in argv])
        code = 0
    except SystemExit as e:
        code = e.code
    return code, capsys.readouterr().err


def _files(root: Path) -> set[str]:
    return {p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file()}


def _one_line_error(err: str) -> str:
    assert err.startswith("error: ") and err.count("\n") == 1 and "Traceback" not in err, err
    return err


def test_download_gives_exact_layout(server, world, tmp_path, capsys):
    root = tmp_path / "data"
    code, err = _run(capsys, *DATASETS, "--to", root, "--mirror", server.url + "/")
    assert code == 0, err
    assert _files(root) == {f"{ds}/{rel}" for ds in DATASETS for rel in world[ds]}
    assert len(_files(root / "sdd")) == 48 and len(_files(root / "apolloscape")) == 54
    assert len(_files(root / "eth_ucy")) == 98
    for ds in DATASETS:
        for rel, data in world[ds].items():
            assert (root / ds / rel).read_bytes() == data, rel
    paths = {p for p, *_ in server.log}
    assert len(paths) == 1 + 31 + 2 and {
        "/abduallahmohamed/Social-STGCNN/zip/333d3a57b4d2705e129b21aefefa09c79b2b9ae1",
        "/xupei0610/SocialVAE/e4cdddb7471839a8fe2a4e43caad9259c16db5f1/data/sdd/train/nexus_9.txt",
        "/Gutianpei/MID/3b61674bd4beb13dbd662ec3b95542911176189d/raw_data/stanford/"
        "test_trajnet.pkl",
        "/huang-xx/TrafficPredict/6be93625015ddd64f3e62a1f3d359b44cff6e9db/data/"
        "prediction_train.zip",
        "/huang-xx/TrafficPredict/6be93625015ddd64f3e62a1f3d359b44cff6e9db/data/"
        "prediction_test.zip",
    } <= paths
    # A second run finds the verified folder and fetches nothing; a changed file is refused.
    server.log.clear()
    assert _run(capsys, "eth_ucy", "--to", root, "--mirror", server.url)[0] == 0
    assert server.log == []
    (root / "eth_ucy/eth/test/biwi_eth.txt").write_bytes(b"changed")
    code, err = _run(capsys, "eth_ucy", "--to", root, "--mirror", server.url)
    assert code == 2 and "already exists but checksum mismatch for eth_ucy/eth/test/biwi_eth.txt" \
        in _one_line_error(err)


@pytest.mark.parametrize("honour_range", [True, False])
def test_resume_partial_download(server, world, tmp_path, capsys, monkeypatch, honour_range):
    root, path = tmp_path / "data", "/huang-xx/TrafficPredict/" + sources.APOLLOSCAPE[1] \
        + "/data/prediction_train.zip"
    data = server.files[path]
    half = len(data) // 2
    part = root / download.STAGING / "apolloscape" / "prediction_train.zip.part"
    part.parent.mkdir(parents=True)
    # A server that ignores Range restarts the file, so any first half must then be dropped.
    part.write_bytes(data[:half] if honour_range else b"x" * half)
    server.honour_range = honour_range
    monkeypatch.setenv(download.MIRROR_ENV, server.url)  # the mirror from the environment
    code, err = _run(capsys, "apolloscape", "--to", root)
    assert code == 0, err
    first = next(entry for entry in server.log if entry[0] == path)
    assert first == ((path, f"bytes={half}-", 206, len(data) - half) if honour_range
                     else (path, f"bytes={half}-", 200, len(data)))
    assert _files(root) == {f"apolloscape/{rel}" for rel in world["apolloscape"]}
    for rel, data in world["apolloscape"].items():
        assert (root / "apolloscape" / rel).read_bytes() == data, rel


def test_dropped_connection_then_resume(server, world, tmp_path, capsys):
    root = tmp_path / "data"
    path = urlsplit(sources.SOURCES["apolloscape"][0].url).path
    size = len(server.files[path])
    server.cut[path] = half = size // 2
    code, err = _run(capsys, "apolloscape", "--to", root, "--mirror", server.url)
    assert code == 2 and f"the connection closed after {half} of {size} bytes (run again to " \
        "resume)" in _one_line_error(err)
    assert _files(root) == {".dpiu-download/apolloscape/prediction_train.zip.part"}
    code, err = _run(capsys, "apolloscape", "--to", root, "--mirror", server.url)
    assert code == 0, err
    assert server.log[:2] == [(path, None, 200, half), (path, f"bytes={half}-", 206, size - half)]
    assert _files(root) == {f"apolloscape/{rel}" for rel in world["apolloscape"]}


def test_http_404_leaves_nothing(server, world, tmp_path, capsys):
    root = tmp_path / "data"
    eth = urlsplit(sources.SOURCES["eth_ucy"][0].url).path
    del server.files[eth]
    code, err = _run(capsys, "eth_ucy", "--to", root, "--mirror", server.url)
    assert code == 2 and f"HTTP error 404 (Not Found) for {server.url}{eth}" in _one_line_error(err)
    assert list(root.iterdir()) == []
    # Failing after 30 good files: only their .part files stay, and the next run reuses them.
    pkl = urlsplit(sources.SOURCES["sdd"][-1].url).path
    saved = server.files.pop(pkl)
    code, err = _run(capsys, "sdd", "--to", root, "--mirror", server.url)
    assert code == 2 and "404" in _one_line_error(err)
    left = _files(root)
    assert len(left) == 30 and all(f.startswith(".dpiu-download/sdd/") and f.endswith(".txt.part")
                                   for f in left)
    server.files[pkl], server.log[:] = saved, []
    assert _run(capsys, "sdd", "--to", root, "--mirror", server.url)[0] == 0
    assert sorted(status for *_, status, _ in server.log) == [200] + [416] * 30
    assert _files(root) == {f"sdd/{rel}" for rel in world["sdd"]}


def test_checksum_mismatch_names_file_and_leaves_nothing(server, world, tmp_path, capsys,
                                                         monkeypatch):
    root = tmp_path / "data"
    src = sources.SOURCES["sdd"][0]
    server.files[urlsplit(src.url).path] = b"corrupted"
    code, err = _run(capsys, "sdd", "--to", root, "--mirror", server.url)
    want = sources.SHA256["sdd"][src.dest]
    got = hashlib.sha256(b"corrupted").hexdigest()
    assert code == 2 and src.dest == "trajnet_pixels/train/bookstore_0.txt"
    assert f"checksum mismatch for sdd/{src.dest}" in _one_line_error(err)
    assert f"expected sha256 {want}, got {got}" in err
    assert list(root.iterdir()) == []
    # A zip member with other content, and an archive that is no zip at all.
    eth = urlsplit(sources.SOURCES["eth_ucy"][0].url).path
    rel = "zara2/test/crowds_zara02.txt"
    monkeypatch.setitem(sources.SHA256["eth_ucy"], rel, "0" * 64)
    code, err = _run(capsys, "eth_ucy", "--to", root, "--mirror", server.url)
    assert code == 2 and f"checksum mismatch for eth_ucy/{rel}" in _one_line_error(err)
    assert f"expected sha256 {'0' * 64}, got" in err and list(root.iterdir()) == []
    server.files[eth] = b"PK\x03\x04 not really a zip"
    code, err = _run(capsys, "eth_ucy", "--to", root, "--mirror", server.url)
    assert code == 2 and "is not a valid zip archive" in _one_line_error(err)
    assert list(root.iterdir()) == []


def test_unknown_dataset_lists_known_ones(server, tmp_path, capsys):
    code, err = _run(capsys, "eth_ucy", "kitti", "--to", tmp_path, "--mirror", server.url)
    assert code == 2
    assert "unknown dataset 'kitti'; known datasets: eth_ucy, sdd, apolloscape" \
        in _one_line_error(err)
    assert server.log == [] and list(tmp_path.iterdir()) == []


def test_full_disk_is_one_clear_message(server, world, tmp_path, capsys, monkeypatch):
    def full(path, data):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    monkeypatch.setattr(download, "_write", full)
    root = tmp_path / "data"
    code, err = _run(capsys, "apolloscape", "--to", root, "--mirror", server.url)
    assert code == 2 and f"the disk is full at {root}" in _one_line_error(err)
    assert all(f.endswith(".part") for f in _files(root)) and not (root / "apolloscape").exists()


def test_network_error(world, tmp_path, capsys):
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    mirror = f"http://127.0.0.1:{port}"
    code, err = _run(capsys, "apolloscape", "--to", tmp_path, "--mirror", mirror)
    assert code == 2 and f"network error for {mirror}/huang-xx/" in _one_line_error(err)
    assert list(tmp_path.iterdir()) == []


def test_missing_pandas_is_one_clear_message(server, world, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(download, "_read_pickle", _READ_PICKLE)
    monkeypatch.setitem(sys.modules, "pandas", None)  # makes `import pandas` fail
    code, err = _run(capsys, "sdd", "--to", tmp_path, "--mirror", server.url)
    assert code == 2 and "needs pandas: pip install pandas" in _one_line_error(err)
    assert not (tmp_path / "sdd").exists()


@pytest.mark.skipif(not HAS_PANDAS, reason="pandas not installed")
@pytest.mark.slow
def test_real_pickle_gives_the_shared_text_files(data_root):
    base = Path(data_root) / "sdd"
    texts = download.trajnet_texts(base / "trajnet_pixels/test_trajnet.pkl")
    shared = {p.relative_to(base).as_posix(): p.read_bytes()
              for p in (base / "trajnet_pixels/test").glob("*.txt")}
    assert len(texts) == 17 and texts.keys() == shared.keys()
    for rel in shared:
        assert texts[rel] == shared[rel], rel


def manifest_from_shared(root: Path) -> dict[str, dict[str, str]]:
    """The manifest as `sources.SHA256` holds it, built from shared/data: the "Files" tables
    of the READMEs (sdd: `trajnet_pixels/` only), plus the sha256 of the shared
    `sdd/trajnet_pixels/test/*.txt`, which the tables do not list."""
    row = re.compile(r"^\| (\S+) \| \d+ \| \d* \| `([0-9a-f]{64})` \|$", re.M)
    out = {}
    for ds in DATASETS:
        sums = dict(row.findall((root / ds / "README.md").read_text()))
        if ds == "sdd":
            sums = {p: h for p, h in sums.items() if p.startswith("trajnet_pixels/")}
            for f in (root / ds / "trajnet_pixels/test").glob("*.txt"):
                digest = hashlib.sha256(f.read_bytes()).hexdigest()
                sums[f.relative_to(root / ds).as_posix()] = digest
        out[ds] = sums
    return out


def test_manifest_matches_shared_data(data_root):
    root = Path(data_root)
    assert sources.SHA256 == manifest_from_shared(root)
    for ds in DATASETS:
        on_disk = {p for p in _files(root / ds) if Path(p).name not in ("README.md", "SPLIT.md")
                   and not p.startswith("trajnet_meters/")}
        assert set(sources.SHA256[ds]) == on_disk, ds
        for rel, digest in sources.SHA256[ds].items():
            assert hashlib.sha256((root / ds / rel).read_bytes()).hexdigest() == digest, rel


@pytest.mark.slow
@pytest.mark.parametrize("dataset", DATASETS)
def test_reference_copy_through_local_mirror(server, data_root, tmp_path, capsys, monkeypatch,
                                             dataset):
    """The real manifest and source paths, with the sources rebuilt from shared/data."""
    ref = Path(data_root) / dataset
    for src in sources.SOURCES[dataset]:
        if src.zip_root is None:
            server.files[urlsplit(src.url).path] = (ref / src.dest).read_bytes()
            continue
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w") as zf:
            for rel in (r for r in sources.SHA256[dataset] if r.startswith(src.dest)):
                below = rel[len(src.dest):]
                zf.writestr(src.zip_root + below if src.zip_root else rel,
                            (ref / rel).read_bytes())
        server.files[urlsplit(src.url).path] = buf.getvalue()
    if dataset == "sdd" and not HAS_PANDAS:  # see test_real_pickle_gives_the_shared_text_files
        monkeypatch.setattr(download, "trajnet_texts", lambda pkl: {
            p.relative_to(ref).as_posix(): p.read_bytes()
            for p in (ref / "trajnet_pixels/test").glob("*.txt")})
    root = tmp_path / "data"
    code, err = _run(capsys, dataset, "--to", root, "--mirror", server.url)
    assert code == 0, err
    assert _files(root) == {f"{dataset}/{rel}" for rel in sources.SHA256[dataset]}
    assert all((root / dataset / r).read_bytes() == (ref / r).read_bytes()
               for r in sources.SHA256[dataset])
