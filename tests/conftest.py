import os
from pathlib import Path

import pytest

# The command lines enable JAX's persistent compilation cache under ~/.cache; the tests' own
# subprocesses must not write there (tests that need the cache pass a tmp folder).
os.environ.setdefault("DPIU_JAX_CACHE", "0")

_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


@pytest.fixture(scope="session")
def data_root() -> str:
    """The benchmark data at ../shared/data (relative to the repo root), or skip."""
    if not _DATA.is_dir():
        pytest.skip(f"benchmark data not found at ../shared/data: {_DATA} does not exist")
    return str(_DATA)


@pytest.fixture(scope="session")
def trained(tmp_path_factory):
    """One tiny training (configs/test.py on the synthetic data, every stage, exported), shared
    by every test that needs a trained model."""
    import helpers
    from dpiu_jax.train import loop
    wd = tmp_path_factory.mktemp("trained")
    loop.train_and_evaluate(helpers.tiny_config(), wd, progress=False, log=lambda *_: None)
    return wd
