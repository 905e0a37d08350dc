"""Shipped models by name (`dpiu_jax.models`): the manifest against the committed files, and
fetching into the user cache from a local HTTP server on 127.0.0.1 (no internet)."""
from __future__ import annotations

import hashlib
from pathlib import Path

import pytest

import helpers
from dpiu_jax import models

NAME = "apolloscape"          # the smallest shipped model


def test_manifest_matches_the_committed_checkpoints():
    zoo = models.manifest()
    assert set(zoo) == {p.name for p in (helpers.ROOT / "checkpoints").iterdir()}
    for name, entry in zoo.items():
        folder = helpers.ROOT / "checkpoints" / name
        on_disk = {f.relative_to(folder).as_posix(): hashlib.sha256(f.read_bytes()).hexdigest()
                   for f in folder.rglob("*") if f.is_file()}
        assert on_disk == entry["files"], name
        assert entry["bytes"] == sum((folder / r).stat().st_size for r in on_disk)


def test_names_resolve_to_the_checkout_and_paths_stay(tmp_path):
    assert models.resolve("sdd") == helpers.ROOT / "checkpoints" / "sdd"
    assert models.resolve(tmp_path) == tmp_path
    assert models.resolve("runs/none") == Path("runs/none")      # not a name: left to the loader


@pytest.fixture
def zoo(tmp_path, monkeypatch):
    """No checkout, an empty cache, and a server holding a copy of one shipped model."""
    monkeypatch.setattr(models, "_CHECKOUT", tmp_path / "no-checkout")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    folder = helpers.ROOT / "checkpoints" / NAME
    files = {f"/m/{NAME}/{f.relative_to(folder).as_posix()}": f.read_bytes()
             for f in folder.rglob("*") if f.is_file()}
    with helpers.local_server(files) as srv:
        monkeypatch.setenv(models.URL_ENV, srv.url + "/m")
        yield srv


def test_first_use_fetches_then_no_network_and_damage_is_fetched_again(zoo):
    path = models.resolve(NAME)
    assert path == models.cache_dir() / NAME and models.is_cached(NAME)
    assert len(zoo.log) == len(models.manifest()[NAME]["files"])
    assert not (models.cache_dir() / ".staging").exists()
    models.resolve(NAME)
    assert len(zoo.log) == len(models.manifest()[NAME]["files"])      # no request the second time
    helpers.xor_middle(helpers.largest_data_file(path))
    assert not models.is_cached(NAME)
    models.resolve(NAME)                                               # damaged: fetched anew
    assert models.is_cached(NAME) and len(zoo.log) == 2 * len(models.manifest()[NAME]["files"])


def test_a_wrong_file_on_the_server_is_refused_and_nothing_is_left(zoo):
    victim = max(zoo.files, key=lambda k: len(zoo.files[k]))
    zoo.files[victim] = b"x" + zoo.files[victim][1:]
    with pytest.raises(models.ModelError, match="checksum mismatch for model apolloscape"):
        models.resolve(NAME)
    assert not (models.cache_dir() / NAME).exists()


def test_a_stopped_server_is_one_clear_line(zoo, capsys):
    zoo.shutdown()
    zoo.server_close()
    with pytest.raises(SystemExit) as e:
        models.main(["fetch", NAME])
    err = capsys.readouterr().err
    assert e.value.code == 2 and err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith(f"error: cannot fetch model {NAME}: network error for "), err
    assert not (models.cache_dir() / NAME).exists()


def test_unknown_name_and_the_listing(capsys):
    with pytest.raises(SystemExit):
        models.main(["fetch", "sdd2"])
    assert "unknown model 'sdd2'; shipped models: eth, hotel" in capsys.readouterr().err
    models.main(["list"])
    out = capsys.readouterr().out
    assert out.count("\n") == 2 + len(models.NAMES)
    assert "| sdd | sdd | px | ADE_at_minFDE_20 / minFDE_20 |" in out and "| checkout |" in out


@pytest.mark.slow
def test_a_fetched_model_loads_and_predicts_like_the_checkout(zoo):
    import jax
    import numpy as np

    from dpiu_jax.models import load_checkpoint
    from dpiu_jax.predictor import Predictor
    cfg, params, _, _ = load_checkpoint(NAME)
    ref = load_checkpoint(helpers.ROOT / "checkpoints" / NAME)
    for a, b in zip(jax.tree.leaves(params), jax.tree.leaves(ref[1])):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    past = np.cumsum(np.full((2, cfg.data.t_obs, 2), 0.5), axis=1)
    out = Predictor.load(NAME, compile_cache=False).predict(past, k=20, key=jax.random.key(0))
    assert out.traj.shape == (2, 20, cfg.data.t_pred, 2)
