"""Each `configs/<name>.py` is the whole recipe of `checkpoints/<name>`: the config stored in the
shipped model, as it is stored (`scripts/upgrade_metadata.py` wrote it in today's form),
equals the config file, field by field. A model whose file and checkpoint differ is named with every differing field.

`AWAITING_RETRAINING` names the shipped models made before the config could hold their whole
recipe (their chain stage ran as a second process with other early stopping, which their
stored config cannot tell apart from the earlier stages'). Each is replaced by a from-scratch
`python train.py --dataset NAME`; the test fails if one of them stops differing, so the list
shrinks with every retrained model and cannot go stale."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from dpiu_jax import checkpoint, configs
from dpiu_jax import config as config_lib

ROOT = Path(__file__).resolve().parents[1]
NAMES = ("eth", "hotel", "univ", "zara1", "zara2", "sdd", "apolloscape")
AWAITING_RETRAINING = {"eth", "hotel", "sdd", "apolloscape"}


def flat(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def differing_fields(name: str) -> list[str]:
    """'field: stored -> file' for every field where checkpoints/NAME and configs/NAME.py differ."""
    a = flat(checkpoint.read_model_meta(ROOT / "checkpoints" / name)["config"])   # as stored
    b = flat(config_lib.to_dict(configs.load(name)))
    return [f"{k}: {a.get(k, '<absent>')!r} -> {b.get(k, '<absent>')!r}"
            for k in sorted(set(a) | set(b)) if a.get(k, "<absent>") != b.get(k, "<absent>")]


@pytest.mark.parametrize("name", NAMES)
def test_config_file_is_the_shipped_models_recipe(name):
    diff = differing_fields(name)
    if name in AWAITING_RETRAINING:
        assert diff, (f"checkpoints/{name} now matches configs/{name}.py: take it off "
                      "AWAITING_RETRAINING")
        pytest.xfail(f"{name} awaits its from-scratch training; differs in {len(diff)} fields")
    assert not diff, f"checkpoints/{name} differs from configs/{name}.py in: " + "; ".join(diff)


def test_every_shipped_model_has_a_config_file_and_is_checked():
    shipped = {p.name for p in (ROOT / "checkpoints").iterdir() if p.is_dir()}
    assert shipped == set(NAMES) and set(NAMES) <= set(configs.names())


def test_no_script_that_makes_a_shipped_model_overrides_its_config():
    """The drivers that train or ship models pass no --set and rewrite no metadata: the config
    file is the recipe."""
    for path in ("scripts/train_all.sh", "scripts/reproduce.sh", "Makefile"):
        text = (ROOT / path).read_text()
        assert "--set" not in text and "--in-place" not in text, path


def test_an_older_stored_config_upgrades_to_stopping_and_chain_runs():
    """A pre-recipe stored config (flat eval_every / patience / val_max and chain_*) reads as
    one Stopping and one ChainRun carrying it; a retired field at the value the code behaves
    as is read, at another value it is refused."""
    new = configs.load("test")
    old = config_lib.to_dict(new)
    t = old["train"]
    del t["stopping"], t["chain"]
    t.update(eval_every=2, patience=4, val_max=0, chain_epochs=3, chain_lr=0.01,
             chain_weights=[1.0, 0.0, 0.0, 1.0], chain_select="nll", chain_bandwidth=0.0)
    got = config_lib.from_dict(json.loads(json.dumps(old)))
    stop = config_lib.Stopping(eval_every=2, patience=4, val_max=0)
    assert got.train.stopping == stop
    assert got.train.chain == (config_lib.ChainRun(epochs=3, lr=0.01, weights=(1.0, 0.0, 0.0, 1.0),
                                                   select="nll", stopping=stop),)
    assert config_lib.replace(got, **{"train.stopping": new.train.stopping,
                                      "train.chain": new.train.chain}) == new
    t.update(chain_epochs=0)
    assert config_lib.from_dict(old).train.chain == ()
    t.update(chain_bandwidth=0.25)
    with pytest.raises(ValueError, match="train.chain_bandwidth = 0.25: this setting was retired"):
        config_lib.from_dict(old)
    t.update(chain_bandwidth=0.0)
    # the retired inference switches: read at the value the code behaves as (any value for a
    # field that no longer mattered), refused at another
    old["intent"].update(merge_eps=0.0, temper=True, literal_bandwidth=0.3)
    old["data"]["scale"].update(memonet_output=False)
    assert config_lib.from_dict(old).intent == new.intent
    old["intent"].update(merge_eps=0.05)
    with pytest.raises(ValueError, match="intent.merge_eps = 0.05: this setting was retired"):
        config_lib.from_dict(old)
    old["intent"].update(merge_eps=0.0)
    old["data"]["scale"].update(memonet_output=True)
    with pytest.raises(ValueError, match="data.scale.memonet_output = True: this setting was retired"):
        config_lib.from_dict(old)
    old["data"]["scale"].update(memonet_output=False)
    t.update(no_such_field=1)
    with pytest.raises(ValueError, match="no field 'no_such_field'"):
        config_lib.from_dict(old)
