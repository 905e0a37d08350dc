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
"""
from __future__ import annotations

import os
from pathlib import Path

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

    env = os.environ.get("DPIU_JAX_CACHE", "").strip()
    if path is None and env.lower() in _OFF:
        return None
    current = jax.config.jax_compilation_cache_dir
    chosen = str(path or env or current or default_dir())
    if chosen != current:
        jax.config.update("jax_compilation_cache_dir", chosen)
        cc.reset_cache()            # a cache already opened at another folder is reopened
    if "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS" not in os.environ:
        jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_SECONDS)
    if "JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES" not in os.environ:
        jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)   # -1: no size limit
    return chosen
