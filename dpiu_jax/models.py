"""The shipped models by name: `Predictor.load("sdd")`, `evaluate.py --checkpoint sdd`.

    python -m dpiu_jax.models list            # the zoo: dataset, protocol, test ADE / FDE, size, cached
    python -m dpiu_jax.models fetch sdd       # or `fetch all`: download ahead of time

A name (`NAMES`) resolves to the checkout's `checkpoints/<name>` when the package runs from a
checkout, otherwise to `<cache>/models/<name>` (`<cache>` = `$XDG_CACHE_HOME/dpiu-jax`, default
`~/.cache/dpiu-jax`), fetched on first use from `$DPIU_MODELS_URL` (default `MODELS_URL`),
under which the files lie as in the checkout's `checkpoints/`: `<name>/<relative path>`.

Every file is checked against the sha256 in the manifest shipped inside the package
(`models.json`, written by `scripts/model_manifest.py` from the committed checkpoints). The
download reuses the data download's machinery (`data.download.fetch`: resumable `.part` files,
a progress bar): files go to `<cache>/models/.staging/<name>/`, and the model folder is renamed
into place only once every file is verified, so nothing half-written is ever loaded. A cached
copy is verified at every resolution (hashing ~10 MB, no network); a damaged one is removed
and fetched again. Failures raise `ModelError` with one line: the HTTP error, a network error
(offline), a checksum mismatch, a full disk.
"""
from __future__ import annotations

import argparse
import errno
import hashlib
import json
import os
import shutil
from pathlib import Path

from dpiu_jax.data.errors import DataError

MODELS_URL = "https://github.com/dpiu-jax/dpiu-jax/raw/main/checkpoints"
URL_ENV = "DPIU_MODELS_URL"
_MANIFEST = Path(__file__).with_name("models.json")
_CHECKOUT = Path(__file__).resolve().parents[1]


class ModelError(DataError):
    """A shipped model that cannot be had: unknown name, download or checksum failure."""


def manifest() -> dict:
    """{name: {"dataset", "units", "protocol", "ade", "fde", "bytes", "files": {rel: sha256}}},
    plus "ade_std", "fde_std" and "eval_seeds" where the test numbers are over several
    evaluation keys ("ade" / "fde" are then the means, the stds the sample ones, ddof=1)."""
    return json.loads(_MANIFEST.read_text())


NAMES = tuple(manifest())


def cache_dir() -> Path:
    """`$XDG_CACHE_HOME/dpiu-jax/models` (default `~/.cache/dpiu-jax/models`)."""
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "dpiu-jax" / "models"


def checkout_dir(name: str) -> Path | None:
    """`checkpoints/<name>` of the checkout the package runs from, if it does."""
    p = _CHECKOUT / "checkpoints" / name
    return p if (_CHECKOUT / "pyproject.toml").is_file() and p.is_dir() else None


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def problem(folder: Path, files: dict[str, str]) -> str | None:
    """None if `folder` holds every manifest file with its sha256, else what is wrong."""
    for rel, digest in sorted(files.items()):
        f = folder / rel
        if not f.is_file():
            return f"{f} is missing"
        if _sha256(f) != digest:
            return f"{f} is damaged (sha256 differs from the manifest)"
    return None


def is_cached(name: str) -> bool:
    return problem(cache_dir() / name, manifest()[name]["files"]) is None


def fetch(name: str, base_url: str | None = None) -> Path:
    """Download model `name` into the cache (unless a verified copy is there); its folder."""
    from dpiu_jax.data.download import DownloadError
    from dpiu_jax.data.download import fetch as fetch_url
    entry = _entry(name)
    final = cache_dir() / name
    if final.exists():
        if problem(final, entry["files"]) is None:
            return final
        shutil.rmtree(final)                                   # damaged: fetch it again
    base = (base_url or os.environ.get(URL_ENV) or MODELS_URL).rstrip("/")
    stage = cache_dir() / ".staging" / name
    tree = stage / name
    files = sorted(entry["files"].items())
    try:
        for i, (rel, digest) in enumerate(files):      # verified .part files survive a failure
            part = stage / "parts" / f"{rel}.part"
            part.parent.mkdir(parents=True, exist_ok=True)
            url = f"{base}/{name}/{rel}"
            fetch_url(url, part, desc=f"{name} {i + 1}/{len(files)}")
            if _sha256(part) != digest:
                part.unlink()
                raise ModelError(f"checksum mismatch for model {name}: {url} does not have the "
                                 f"manifest's sha256 {digest[:12]}... (deleted; run again)")
        shutil.rmtree(tree, ignore_errors=True)
        for rel, _ in files:
            (tree / rel).parent.mkdir(parents=True, exist_ok=True)
            os.replace(stage / "parts" / f"{rel}.part", tree / rel)
        final.parent.mkdir(parents=True, exist_ok=True)
        os.replace(tree, final)                        # the model appears whole or not at all
        shutil.rmtree(stage, ignore_errors=True)
        if not any(stage.parent.iterdir()):
            stage.parent.rmdir()
    except DownloadError as e:
        raise ModelError(f"cannot fetch model {name}: {e}") from None
    except OSError as e:
        shutil.rmtree(tree, ignore_errors=True)
        if e.errno == errno.ENOSPC:
            raise ModelError(f"cannot fetch model {name}: the disk is full at {cache_dir()} "
                             f"(it needs {entry['bytes'] / 2**20:.1f} MiB)") from None
        raise ModelError(f"cannot fetch model {name}: cannot write under {cache_dir()}: "
                         f"{e}") from None
    return final


def _entry(name: str) -> dict:
    zoo = manifest()
    if name not in zoo:
        raise ModelError(f"unknown model {name!r}; shipped models: {', '.join(zoo)}")
    return zoo[name]


def resolve(name_or_path: str | os.PathLike) -> Path:
    """A path that exists stays as it is; a shipped model's name becomes the checkout's
    `checkpoints/<name>` or the verified cached copy (fetched on first use)."""
    p = Path(name_or_path)
    if p.exists() or str(name_or_path) not in NAMES:
        return p
    return checkout_dir(str(name_or_path)) or fetch(str(name_or_path))


def load_checkpoint(name_or_path, cfg_override=None):
    """(cfg, params, banks, meta) of a shipped model's name, a model directory or a training
    workdir: the name resolved once (`resolve`), then `load_resolved`."""
    return load_resolved(resolve(name_or_path), cfg_override)


def load_resolved(path: Path, cfg_override=None):
    """(cfg, params, banks, meta) of the model at `path` (a model dir or a workdir, as
    `resolve` returns it). The config is the stored one read through `config.from_dict` (older
    versions upgraded), or `cfg_override`. The banks come without their padding rows
    (`memory.trim`: the same predictions, less work)."""
    import functools

    import jax

    from dpiu_jax import checkpoint, memory, model
    from dpiu_jax import config as config_lib
    meta = checkpoint.read_model_meta(path)
    cfg = cfg_override or config_lib.from_dict(meta["config"])
    like = checkpoint.saved_params_like(path)   # the arrays' own shapes (tests/test_shipped.py)
    if cfg_override is not None:   # the given config's (an incompatible checkpoint fails to restore)
        full = jax.eval_shape(functools.partial(model.init_params, cfg=cfg), jax.random.key(0))
        like = {k: v for k, v in full.items() if k in like}   # older checkpoints hold "disc" too
    empty = jax.eval_shape(functools.partial(model.empty_banks, cfg, exported=True))
    params, banks, meta = checkpoint.load_model(path, like, empty, cfg.memory.store_dtype)
    # host-side decoding and trimming, then one transfer (eager jnp ops would each compile)
    params, banks = jax.device_put((params, tuple(memory.trim(b) for b in banks)))
    return cfg, params, banks, meta


def table() -> str:
    """The zoo as a Markdown table (what `list` prints)."""
    rows = ["| name | dataset | units | protocol (ADE / FDE) | test ADE / FDE | size (MiB) | cached |",
            "|---|---|---|---|---|---:|---|"]
    for name, e in manifest().items():
        cached = "checkout" if checkout_dir(name) else ("yes" if is_cached(name) else "no")
        rows.append(f"| {name} | {e['dataset']} | {e['units']} | {e['protocol']} | "
                    f"{score(e)} | {e['bytes'] / 2**20:.1f} | {cached} |")
    return "\n".join(rows)


def score(e: dict) -> str:
    """A manifest entry's test ADE / FDE: "0.449 ± 0.004 / 0.652 ± 0.008" (mean ± sample std
    over its evaluation keys), or "0.449 / 0.652" for one key."""
    if "ade_std" in e:
        return f"{e['ade']:.3f} ± {e['ade_std']:.3f} / {e['fde']:.3f} ± {e['fde_std']:.3f}"
    return f"{e['ade']:.3f} / {e['fde']:.3f}"


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m dpiu_jax.models",
                                 description="List or fetch the shipped pretrained models.")
    sub = ap.add_subparsers(dest="cmd", required=True)
    sub.add_parser("list", help="the zoo with test numbers, sizes and what is cached")
    f = sub.add_parser("fetch", help="download models into the cache ahead of time")
    f.add_argument("names", nargs="+", metavar="NAME", help=f"'all' or any of: {', '.join(NAMES)}")
    args = ap.parse_args(argv)
    from dpiu_jax.data.download import one_line_errors
    with one_line_errors():
        if args.cmd == "list":
            print(table())
            return
        names = NAMES if args.names == ["all"] else args.names
        for n in names:
            _entry(n)
        for n in names:
            print(f"{n}: {fetch(n)}")


if __name__ == "__main__":
    main()
