"""Where an exported model's files are and what they weigh (no orbax, no JAX: the warm
`Predictor.load` path and the size checks import only this)."""
from __future__ import annotations

from pathlib import Path


def model_dir(path: str | Path) -> Path:
    """Accept a workdir (holding model/) or a model directory itself."""
    p = Path(path)
    return p / "model" if (p / "model").is_dir() else p


def files(path: str | Path) -> list[Path]:
    """Every file of the model at `path`, sorted."""
    return sorted(f for f in model_dir(path).rglob("*") if f.is_file())


def size_mb(path: str | Path) -> float:
    """The model's size on disk in MiB (what issue 13's 10 MB limit counts)."""
    return sum(f.stat().st_size for f in files(path)) / 2**20
