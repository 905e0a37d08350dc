"""`evaluate.py --seeds`: the numbers over several evaluation keys are the mean and the sample
standard deviation of the single-key runs (`--seed k`), compiled once; without --seeds a run
is the one fixed key's, with the record it always had."""
import json
import subprocess
import sys

import numpy as np
import pytest

from helpers import ROOT, random_model, tiny_config
from dpiu_jax import checkpoint, evaluation
from dpiu_jax import models
from dpiu_jax import config as config_lib
from dpiu_jax.cli import evaluate_main
from dpiu_jax.data import load_split

KS = (6,)     # one K: each K compiles the predict program (~30 s on 2 cores)
METRICS = [f"{m}_{k}" for k in KS for m in ("minADE", "minFDE", "ADE_at_minFDE", "accel_err_at_minFDE",
                                     "oracle_intentions")]
# the record of a single-key run without calibration, as older readers of results/*.json know it
SINGLE_KEY_FIELDS = {"dataset", "split", "n", "units", "ks", "model", "checkpoint", "overrides",
                     "eval_seed", "trained_seconds", "seconds", *METRICS}
CALIBRATION = ("nll_inclination", "nll_uniform", "nll_bandwidth", "oracle_candidates", "candidates")


@pytest.fixture(scope="module")
def tiny_model(tmp_path_factory):
    """The tiny test config with random parameters and random banks, saved as a model
    directory (no training)."""
    cfg, params, banks = random_model()
    path = tmp_path_factory.mktemp("tiny_model")
    checkpoint.save_model(path, params, banks, {"config": config_lib.to_dict(cfg), "seconds": {}},
                          cfg.memory.store_dtype)
    return path


def _run(tiny_model, tmp_path, name, *args, capsys=None):
    out = tmp_path / f"{name}.json"
    evaluate_main(["--checkpoint", str(tiny_model), "--k", *map(str, KS), "--json", str(out),
                   *args])
    line = capsys.readouterr().out if capsys is not None else None
    return json.loads(out.read_text()), line


def test_keys_give_mean_and_sample_std_of_single_key_runs(tiny_model, tmp_path, capsys):
    seeds = [0, 1, 2]
    singles = [_run(tiny_model, tmp_path, f"seed{s}", "--seed", str(s), "--no-calibration")[0]
               for s in seeds]
    compiled = len(evaluation._programs)
    multi, line = _run(tiny_model, tmp_path, "keys", "--seeds", *map(str, seeds), capsys=capsys)
    assert len(evaluation._programs) == compiled        # the same programs for every key

    assert multi["eval_seeds"] == seeds and multi["std_ddof"] == 1 and "eval_seed" not in multi
    for m in METRICS:
        vals = [r[m] for r in singles]
        assert multi[f"{m}_per_key"] == vals             # the same floats as the single runs
        assert multi[m] == pytest.approx(np.mean(vals), rel=1e-12)
        assert multi[f"{m}_std"] == pytest.approx(np.std(vals, ddof=1), rel=1e-12)
    assert multi["minFDE_6_std"] > 0 and multi["minADE_6_std"] > 0    # the keys do differ
    assert multi["seconds_per_key"] and multi["seconds"] == pytest.approx(sum(multi["seconds_per_key"]))
    # the calibration uses no key: once, as plain numbers
    for m in CALIBRATION:
        assert isinstance(multi[m], float) and f"{m}_std" not in multi
    # the printed line: mean ± std and the per-key values of each metric
    r = multi
    assert "eval keys 0 1 2: mean ± sample std (ddof=1)" in line
    assert (f"minFDE {r['minFDE_6']:.4f} ± {r['minFDE_6_std']:.4f} "
            f"[{' '.join(f'{v:.4f}' for v in r['minFDE_6_per_key'])}]") in line


def test_single_key_default_is_unchanged(tiny_model, tmp_path, capsys):
    cfg = tiny_config()
    default, line = _run(tiny_model, tmp_path, "default", "--no-calibration", capsys=capsys)
    again, _ = _run(tiny_model, tmp_path, "again", "--no-calibration")
    fixed, _ = _run(tiny_model, tmp_path, "fixed", "--seed", str(cfg.train.eval_seed),
                    "--no-calibration")
    assert set(default) == SINGLE_KEY_FIELDS and default["eval_seed"] == cfg.train.eval_seed
    c, params, banks, _ = models.load_checkpoint(tiny_model)
    direct, _ = evaluation.evaluate_model(c, params, banks, load_split("synthetic", "test", None, c.data),
                                          list(KS))
    for m in METRICS:
        assert default[m] == again[m] == fixed[m] == direct[m]
    assert "±" not in line and f"minFDE {default['minFDE_6']:.4f} ADE@minFDE" in line


def test_keys_must_be_two_or_more_distinct():
    cfg = tiny_config()
    with pytest.raises(ValueError, match="two or more distinct"):
        evaluation.evaluate_keys(cfg, None, None, None, [6], [5, 5])
    with pytest.raises(ValueError, match="two or more distinct"):
        evaluation.evaluate_keys(cfg, None, None, None, [6], [5])


@pytest.mark.slow
def test_cli_refuses_seeds_with_seed(tiny_model):
    p = subprocess.run([sys.executable, "evaluate.py", "--checkpoint", str(tiny_model), "--k", "2",
                        "--seeds", "1", "--seed", "2"], cwd=ROOT, capture_output=True, text=True)
    assert p.returncode == 2 and "not with --seed" in p.stderr
