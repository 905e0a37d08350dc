"""`python -m dpiu_jax.data.download DATASET... [--to DIR]`: fetch the benchmarks, checked.

Datasets: eth_ucy, sdd, apolloscape. Each is fetched from the pinned public source in
`sources.SOURCES`, every file is checked against `sources.SHA256`, and the dataset folder is
moved into place only once all of it is verified, giving the layout `--data-root` expects:

    DIR/eth_ucy/{eth,hotel,univ,zara1,zara2}/{train,val,test}/*.txt   (+ raw/, as in the source)
    DIR/sdd/trajnet_pixels/{train,test}/*.txt                          (+ test_trajnet.pkl)
    DIR/apolloscape/prediction_train/result_<rec>_<part>_frame.txt     (+ prediction_test/)

Work happens in `DIR/.dpiu-download/<dataset>/`: each URL is downloaded to a `<name>.part`
file, which the next run resumes with an HTTP Range request (a server answering 200 instead of
206 restarts it). The dataset folder is built beside the `.part` files and renamed to
`DIR/<dataset>` (atomic on one disk). On any failure the half-built folder is removed and only
the `.part` files stay (a `.part` whose content failed a check is deleted too); the staging
folder is removed once the dataset is in place. An existing `DIR/<dataset>` is kept if it
matches the manifest and refused otherwise.

SDD's test split ships as Y-Net's pandas pickle; `trajnet_texts` writes it as one text file per
scene (this needs pandas, imported only then). `--mirror URL` or `$DPIU_DOWNLOAD_MIRROR`
replaces the scheme and host of every URL (the tests point it at a local server).
Expected failures raise `DownloadError` (a `DataError`); the CLI prints one line and exits 2.
"""
from __future__ import annotations

import argparse
import contextlib
import errno
import hashlib
import http.client
import os
import shutil
import sys
import urllib.error
import urllib.request
import zipfile
import zlib
from pathlib import Path
from urllib.parse import urlsplit

import numpy as np
from tqdm import tqdm

from dpiu_jax.data import default_data_root, sources
from dpiu_jax.data.errors import DataError

STAGING = ".dpiu-download"
MIRROR_ENV = "DPIU_DOWNLOAD_MIRROR"
_CHUNK = 1 << 16


class DownloadError(DataError):
    """A download that cannot complete: HTTP or network error, bad checksum, full disk."""


def mirrored(url: str, mirror: str | None) -> str:
    """`url` with its scheme and host replaced by `mirror` (e.g. 'http://127.0.0.1:8000')."""
    return mirror.rstrip("/") + urlsplit(url).path if mirror else url


def fetch(url: str, part: Path, desc: str = "") -> Path:
    """Download `url` into `part`, continuing after the bytes already there; returns `part`."""
    have = part.stat().st_size if part.exists() else 0
    headers = {"User-Agent": "dpiu-jax-download"}
    if have:
        headers["Range"] = f"bytes={have}-"
    try:
        resp = urllib.request.urlopen(urllib.request.Request(url, headers=headers), timeout=60)
    except urllib.error.HTTPError as e:
        if e.code == 416 and have:  # range past the end: the .part is already complete
            return part
        raise DownloadError(f"HTTP error {e.code} ({e.reason}) for {url}") from None
    except (urllib.error.URLError, http.client.HTTPException, OSError) as e:
        raise DownloadError(f"network error for {url}: {getattr(e, 'reason', e)}") from None
    with resp:
        if resp.status != 206:
            have = 0  # the whole file came back: start the .part over
        size = resp.headers.get("Content-Length")
        total = have + int(size) if size else None
        done = have
        with open(part, "ab" if have else "wb") as f, \
                tqdm(total=total, initial=have, unit="B", unit_scale=True, unit_divisor=1024,
                     desc=desc or part.name, leave=False, disable=None) as bar:
            while True:
                try:
                    chunk = resp.read(_CHUNK)
                except (http.client.HTTPException, OSError) as e:
                    raise DownloadError(f"network error while reading {url}: {e} "
                                        "(run again to resume)") from None
                if not chunk:
                    break
                f.write(chunk)
                done += len(chunk)
                bar.update(len(chunk))
    if total is not None and done < total:  # http.client does not raise on a short body
        raise DownloadError(f"network error while reading {url}: the connection closed after "
                            f"{done} of {total} bytes (run again to resume)")
    return part


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _write(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)


def _put(tree: Path, rel: str, data: bytes, manifest: dict[str, str], origin: Path | None,
         url: str) -> None:
    """Check `data` against the manifest entry of `rel`, then write it to `tree/rel`.

    On a mismatch `origin` (the `.part` the data came from, if any) is deleted, so the next run
    downloads it anew.
    """
    label = f"{tree.name}/{rel}"
    if rel not in manifest:
        raise DownloadError(f"{url} yields {label}, which is not in the manifest")
    got = _sha256(data)
    if got != manifest[rel]:
        if origin is not None:
            origin.unlink(missing_ok=True)
        raise DownloadError(f"checksum mismatch for {label} (from {url}): "
                            f"expected sha256 {manifest[rel]}, got {got}")
    _write(tree / rel, data)


def _unpack(part: Path, src: sources.Source, tree: Path, manifest: dict[str, str],
            url: str) -> None:
    """Extract the members of zip `part` that map to a manifest file (see `sources.Source`)."""
    try:
        with zipfile.ZipFile(part) as zf:
            for info in zf.infolist():
                name = info.filename
                if info.is_dir() or "__MACOSX" in name:
                    continue
                if src.zip_root:
                    if not name.startswith(src.zip_root):
                        continue
                    rel = src.dest + name[len(src.zip_root):]
                else:
                    rel = src.dest + name.rsplit("/", 1)[-1]
                if rel in manifest:
                    _put(tree, rel, zf.read(info), manifest, part, url)
    except (zipfile.BadZipFile, zlib.error, EOFError) as e:
        part.unlink(missing_ok=True)
        raise DownloadError(f"{url} is not a valid zip archive ({e}); "
                            "deleted, run again to fetch it anew") from None


def _read_pickle(path: Path):
    try:
        import pandas
    except ImportError:
        raise DownloadError("converting SDD's test_trajnet.pkl to text needs pandas: "
                            "pip install pandas") from None
    return pandas.read_pickle(path)


def trajnet_texts(pkl: str | os.PathLike) -> dict[str, bytes]:
    """Y-Net's `test_trajnet.pkl` as text, {`trajnet_pixels/test/<sceneId>.txt`: bytes}.

    The pickle is a pandas DataFrame, one row per point, columns frame (int), trackId (float),
    x, y (pixels), sceneId (str), metaId. Each row becomes the line `frame id x y` with
    id = int(trackId) and x, y written as Python's `repr` of the float, space-separated, LF
    after every line, rows in the pickle's order. Unpickling runs code: only call this on a
    pickle whose sha256 has been checked.
    """
    table = _read_pickle(Path(pkl))
    columns = [np.asarray(table[c]).tolist() for c in ("frame", "trackId", "x", "y", "sceneId")]
    lines: dict[str, list[str]] = {}
    for frame, track, x, y, scene in zip(*columns):
        lines.setdefault(f"trajnet_pixels/test/{scene}.txt", []).append(
            f"{frame} {int(track)} {x!r} {y!r}\n")
    return {rel: "".join(rows).encode() for rel, rows in lines.items()}


def verify(folder: Path, manifest: dict[str, str]) -> str | None:
    """None if `folder` holds exactly the manifest's files with their sha256, else what is wrong."""
    found = {p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file()}
    missing, extra = sorted(set(manifest) - found), sorted(found - set(manifest))
    if missing:
        return f"lacks {len(missing)} expected file(s), e.g. {folder.name}/{missing[0]}"
    if extra:
        return f"holds {len(extra)} unexpected file(s), e.g. {folder.name}/{extra[0]}"
    for rel, digest in sorted(manifest.items()):
        got = _sha256((folder / rel).read_bytes())
        if got != digest:
            return f"checksum mismatch for {folder.name}/{rel}: expected sha256 {digest}, got {got}"
    return None


def _tidy(stage: Path, tree: Path) -> None:
    """After a failure: drop the half-built folder, keep only the `.part` files."""
    shutil.rmtree(tree, ignore_errors=True)
    for path in (stage.iterdir() if stage.is_dir() else ()):
        if path.is_dir():
            shutil.rmtree(path, ignore_errors=True)
        elif not path.name.endswith(".part"):
            path.unlink()
    for folder in (stage, stage.parent):
        if folder.is_dir() and not any(folder.iterdir()):
            folder.rmdir()


def _check_known(dataset: str) -> None:
    if dataset not in sources.SOURCES:
        raise DownloadError(f"unknown dataset {dataset!r}; known datasets: "
                            f"{', '.join(sources.SOURCES)}")


def download(dataset: str, to: str | os.PathLike, mirror: str | None = None) -> Path:
    """Fetch, verify and install `dataset` as `<to>/<dataset>`; returns that folder.

    Raises DownloadError (nothing but `.part` files left under `to`) on an unknown dataset, an
    HTTP or network error, a checksum mismatch, a full disk, or an existing `<to>/<dataset>`
    that does not match the manifest.
    """
    _check_known(dataset)
    manifest = sources.SHA256[dataset]
    to = Path(to)
    final = to / dataset
    if final.exists():
        problem = verify(final, manifest)
        if problem:
            raise DownloadError(f"{final} already exists but {problem}; move it away first")
        return final
    stage = to / STAGING / dataset
    tree = stage / dataset
    try:
        shutil.rmtree(tree, ignore_errors=True)
        tree.mkdir(parents=True)
        for src in sources.SOURCES[dataset]:
            url = mirrored(src.url, mirror)
            name = Path(urlsplit(src.url).path).name
            part = fetch(url, stage / f"{name}.part", desc=f"{dataset}: {name[:24]}")
            if src.zip_root is None:
                _put(tree, src.dest, part.read_bytes(), manifest, part, url)
            else:
                _unpack(part, src, tree, manifest, url)
        if dataset == "sdd":  # the pickle's sha256 is checked above, before it is unpickled
            for rel, data in trajnet_texts(tree / "trajnet_pixels/test_trajnet.pkl").items():
                _put(tree, rel, data, manifest, None, "test_trajnet.pkl")
        problem = verify(tree, manifest)
        if problem:
            raise DownloadError(f"the {dataset} download {problem}")
        os.replace(tree, final)
        shutil.rmtree(stage)
    except OSError as e:
        if e.errno == errno.ENOSPC:
            raise DownloadError(f"the disk is full at {to} ({e.strerror})") from None
        raise DownloadError(f"cannot write under {to}: {e}") from None
    finally:
        _tidy(stage, tree)
    return final


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m dpiu_jax.data.download",
        description="Download benchmark datasets, check every file's sha256 and unpack them "
                    "into the layout --data-root expects.")
    parser.add_argument("datasets", nargs="+", metavar="DATASET",
                        help=f"one or more of: {', '.join(sources.SOURCES)}")
    parser.add_argument("--to", default=None, metavar="DIR",
                        help="data root to unpack into (default: $DPIU_DATA or ./data)")
    parser.add_argument("--mirror", default=os.environ.get(MIRROR_ENV) or None, metavar="URL",
                        help=f"replace the scheme and host of every URL (default: ${MIRROR_ENV})")
    args = parser.parse_args(argv)
    with one_line_errors():
        for name in args.datasets:  # all names are checked before anything is fetched
            _check_known(name)
        for name in args.datasets:
            folder = download(name, args.to or default_data_root(), args.mirror)
            print(f"{name}: {len(sources.SHA256[name])} files verified in {folder}")


@contextlib.contextmanager
def one_line_errors():
    """For the download command lines: a `DataError` is one line on stderr and exit code 2, an
    interrupt says how to resume (exit 130)."""
    try:
        yield
    except DataError as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
    except KeyboardInterrupt:
        print("interrupted; run the same command again to resume", file=sys.stderr)
        sys.exit(130)


if __name__ == "__main__":
    main()
