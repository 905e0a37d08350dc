"""Per-dataset configs: `configs/<name>.py` defines `get_config() -> dpiu_jax.config.Config`.

This folder is the package `dpiu_jax.configs` (pyproject.toml maps it), in an editable
install of a checkout and in the wheel alike: `from dpiu_jax import configs`.
"""
from __future__ import annotations

import importlib
import importlib.util
from pathlib import Path

from dpiu_jax.config import Config

CONFIG_DIR = Path(__file__).resolve().parent


def names() -> list[str]:
    return sorted(q.stem for q in CONFIG_DIR.glob("*.py") if not q.stem.startswith("_"))


def load(name_or_path: str) -> Config:
    """A config by dataset name (`sdd`) or by file path (`configs/sdd.py`, or any file)."""
    p = Path(name_or_path)
    if p.suffix != ".py":
        p = CONFIG_DIR / f"{name_or_path}.py"
    if not p.is_file():
        raise FileNotFoundError(f"no config {name_or_path!r}; available: {', '.join(names())}")
    if p.resolve().parent == CONFIG_DIR:       # one of ours: import it as a submodule
        return importlib.import_module(f"{__name__}.{p.stem}").get_config()
    spec = importlib.util.spec_from_file_location(f"dpiu_config_{p.stem}", p)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.get_config()
