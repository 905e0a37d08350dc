"""JAX's persistent compilation cache for the command lines and `Predictor.load`.

    from dpiu_jax import compile_cache
    compile_cache.enable()        # -> the folder in use, or None when switched off

The folder, first match wins: the `path` argument; `$DPIU_JAX_CACHE` (`0`, `off`, `false` or
`no`: do nothing); a folder already configured for JAX (`$JAX_COMPILATION_CACHE_DIR` or
`jax.config.update("jax_compilation_cache_dir", ...)`); `$XDG_CACHE_HOME/dpiu-jax/jax-cache`
(default `~/.cache/dpiu-jax/jax-cache`). JAX creates it on the first write. Only entries that
took at least `MIN_COMPILE_SECONDS` to compile are written (any size), unless
`$JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS` / `..._MIN_ENTRY_SIZE_BYTES` say otherwise.
Importing the library never calls this: only the command lines and `Predictor.load` do.

A compiled executable is only half of a warm start: JAX must still trace the Python function to
find it in the cache (about 2 s for `model.predict`). `program` keeps the traced program too:
the first process exports it (`jax.export`, serialized StableHLO) into `dpiu-programs/` inside
the cache folder, later processes deserialize it instead of tracing. A program is keyed by its
name, its static arguments, the shapes, dtypes and tree of its inputs, the JAX/jaxlib versions,
the backend and a digest of this package's source, so an edited or upgraded package never runs
an old program. With the cache off, `program` is plain `jax.jit`. `prepared_model` does the
same for loading: a checkpoint restored and its banks prepared once are read back from
`dpiu-models/` by later processes (without importing orbax).
"""
from __future__ import annotations

import functools
import hashlib
import os
from pathlib import Path

from dpiu_jax.model_files import files, model_dir

MIN_COMPILE_SECONDS = 0.5
_OFF = {"0", "off", "false", "no"}


def default_dir() -> Path:
    """`$XDG_CACHE_HOME/dpiu-jax/jax-cache`, default `~/.cache/dpiu-jax/jax-cache`."""
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "dpiu-jax" / "jax-cache"


def enable(path: str | os.PathLike | None = None) -> str | None:
    """Turn the persistent compilation cache on (see the module docstring for the folder).

    Returns the folder now in use, or None where `$DPIU_JAX_CACHE` switches it off (JAX's own
    settings are then left as they are). Safe to call more than once and after JAX has run.
    """
    import jax
    from jax.experimental.compilation_cache import compilation_cache as cc

    global _programs
    env = os.environ.get("DPIU_JAX_CACHE", "").strip()
    if path is None and env.lower() in _OFF:
        _programs = None
        return None
    current = jax.config.jax_compilation_cache_dir
    chosen = str(path or env or current or default_dir())
    _programs = Path(chosen) / "dpiu-programs"
    if chosen != current:
        jax.config.update("jax_compilation_cache_dir", chosen)
        cc.reset_cache()            # a cache already opened at another folder is reopened
    if "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS" not in os.environ:
        jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_SECONDS)
    if "JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES" not in os.environ:
        jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)   # -1: no size limit
    return chosen


_programs: Path | None = None      # set by `enable`


def programs_dir() -> Path | None:
    """Where `program` keeps traced programs: `<cache folder>/dpiu-programs`, or None before
    `enable` (or when it switched the cache off)."""
    return _programs


@functools.lru_cache(maxsize=1)
def source_digest() -> str:
    """sha256 over the path and bytes of every .py file of the installed package."""
    root = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for f in sorted(root.rglob("*.py")):
        h.update(str(f.relative_to(root)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()


@functools.lru_cache(maxsize=1)
def _jaxlib_version() -> str:
    import importlib.metadata
    return importlib.metadata.version("jaxlib")


def _register_types() -> None:
    """The package's NamedTuples that cross a program boundary, for (de)serialization."""
    from jax import export

    from dpiu_jax import batch, memory
    for cls in (batch.Batch, memory.Bank, memory.ReadyBank, batch.Prediction):
        try:
            export.register_namedtuple_serialization(cls, serialized_name=f"dpiu_jax.{cls.__name__}")
        except ValueError:          # registered already
            pass


def signature(*args) -> str:
    """What a trace of these arguments depends on: their tree, shapes, dtypes, weak types."""
    import jax
    leaves, tree = jax.tree.flatten(args)
    avals = (jax.typeof(x) for x in leaves)
    return f"{tree}|" + ";".join(f"{a.str_short()}{'~' if getattr(a, 'weak_type', False) else ''}"
                                 for a in avals)


def program(name: str, fn, *args, static: tuple = ()):
    """`jax.jit(fn)` for arguments shaped like `args`, traced at most once per machine.

    Args:
      name: what the program is (part of its key); fn: a function of array pytrees (static
        settings bound already, e.g. with functools.partial); args: example arguments (their
        shapes, dtypes and trees; values unused); static: the settings bound into `fn`
        (hashed into the key by repr: frozen configs, ints).
    Returns:
      a jitted callable taking arguments of those shapes. With `programs_dir()` set it runs the
      program exported by an earlier process when one exists, else it exports (traces) `fn`
      now and writes the program for the next process (atomically; a damaged or unreadable
      file is exported again). Either way the compiled code is the same XLA program as
      `jax.jit(fn)`'s: the same results, bit for bit (tests/test_predictor.py).
    """
    import jax
    folder = programs_dir()
    if folder is None:
        return jax.jit(fn)
    from jax import export
    _register_types()
    h = hashlib.sha256(repr((name, static, signature(*args), jax.__version__, _jaxlib_version(),
                             jax.default_backend(), source_digest())).encode())
    path = folder / f"{name}-{h.hexdigest()[:32]}.jaxexport"
    exp = None
    if path.is_file():
        try:
            exp = export.deserialize(bytearray(path.read_bytes()))
        except Exception:   # damaged or from an incompatible build: export it again
            exp = None
    if exp is None:
        exp = export.export(jax.jit(fn))(*args)
        folder.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        tmp.write_bytes(exp.serialize())
        os.replace(tmp, path)
    return jax.jit(exp.call)


_MODELS = "dpiu-models"


def _model_key(path) -> tuple[str, str]:
    """(a digest of the model directory's location, a digest of everything a prepared model
    depends on: the name, size and modification time of each of its files, this package's
    source, the JAX/jaxlib versions and the backend). Any rewrite of a checkpoint file, a
    damaged one included, changes the second."""
    import jax

    d = model_dir(path).resolve()
    h = hashlib.sha256(repr((jax.__version__, _jaxlib_version(), jax.default_backend(),
                             source_digest())).encode())
    for f in files(d):
        st = f.stat()
        h.update(f"{f.relative_to(d)}|{st.st_size}|{st.st_mtime_ns}\n".encode())
    return hashlib.sha256(str(d).encode()).hexdigest()[:16], h.hexdigest()[:32]


def prepared_model(path, build):
    """(cfg, params, banks, meta) of the model at `path`, the banks as `model.ReadyBank`s.

    `build()` returns them (loading the checkpoint, its checksums verified, and
    `model.prepare_banks`). With the cache on (`enable`) the result is also kept in
    `<cache folder>/dpiu-models/` as host arrays behind a sha256 of its bytes, and a later
    process with the same checkpoint files, package source and JAX reads it back instead of
    restoring the checkpoint with orbax and preparing its banks again: the same arrays, bit
    for bit. A changed checkpoint file (size or modification time) misses the cache and goes
    through `build`, so a damaged checkpoint is still refused; a damaged or unreadable cache
    file is rebuilt. One file per model directory: writing it removes the older ones.
    """
    import pickle

    import jax
    folder = programs_dir()
    if folder is None:
        return build()
    folder = folder.parent / _MODELS
    where, key = _model_key(path)
    target = folder / f"{where}-{key}.pkl"
    if target.is_file():
        blob = target.read_bytes()
        digest, payload = blob[:64], blob[65:]
        if hashlib.sha256(payload).hexdigest().encode() == digest:
            try:
                cfg, params, banks, meta = pickle.loads(payload)
                return cfg, *jax.device_put((params, banks)), meta
            except Exception:   # from another build of the package: rebuild it
                pass
    cfg, params, banks, meta = build()
    payload = pickle.dumps((cfg, *jax.device_get((params, banks)), meta), protocol=5)
    folder.mkdir(parents=True, exist_ok=True)
    tmp = target.with_name(f".{target.name}.{os.getpid()}.tmp")
    tmp.write_bytes(hashlib.sha256(payload).hexdigest().encode() + b"\n" + payload)
    os.replace(tmp, target)
    for old in folder.glob(f"{where}-*.pkl"):
        if old != target:
            old.unlink(missing_ok=True)
    return cfg, params, banks, meta
