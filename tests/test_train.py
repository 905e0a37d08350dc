"""End to end on the synthetic data with the tiny config: train, export, evaluate, resume."""
import json
import subprocess
import sys

import jax
import numpy as np
import pytest

from helpers import ROOT, tiny_config
from dpiu_jax import checkpoint, evaluation, model
from dpiu_jax import models
from dpiu_jax import config as config_lib
from dpiu_jax.data import load_split
from dpiu_jax.train import loop, stages


def _leaves(tree):
    return [np.asarray(x) for x in jax.tree.leaves(tree)]


@pytest.mark.slow     # the tiny training (`trained`) takes minutes
def test_train_then_evaluate_end_to_end(trained):
    cfg, params, banks, meta = models.load_checkpoint(trained)
    assert cfg == tiny_config()
    assert meta["versions"]["jax"] == jax.__version__ and meta["data"]["dataset"] == "synthetic"
    assert set(meta["seconds"]) == {"ae", "bank", "addr_warm", "addr", "gan", "chain", "joint"}
    assert set(params) == {"ae", "addr", "gen"}        # the exported model: no discriminator
    _, p_old, _, _ = models.load_checkpoint(trained, cfg_override=cfg)   # the config's shapes
    assert set(p_old) == set(params)
    samples = load_split("synthetic", "test", None, cfg.data)
    res, preds = evaluation.evaluate_model(cfg, params, banks, samples, [2, 6])
    for k in (2, 6):
        assert np.isfinite(res[f"minADE_{k}"]) and res[f"minADE_{k}"] > 0
    lines = (trained / "metrics.jsonl").read_text().splitlines()
    assert any(json.loads(l).get("stage") == "gan" for l in lines)


@pytest.mark.slow     # the tiny training (`trained`) takes minutes
def test_evaluation_is_deterministic(trained):
    cfg, params, banks, _ = models.load_checkpoint(trained)
    samples = load_split("synthetic", "test", None, cfg.data)
    a, _ = evaluation.evaluate_model(cfg, params, banks, samples, [6])
    b, _ = evaluation.evaluate_model(cfg, params, banks, samples, [6])
    assert {k: v for k, v in a.items() if k != "seconds"} == {k: v for k, v in b.items() if k != "seconds"}


@pytest.mark.slow     # the tiny training (`trained`) takes minutes
def test_checkpoint_round_trip(trained, tmp_path):
    cfg, params, banks, meta = models.load_checkpoint(trained)
    checkpoint.save_model(tmp_path, params, banks, meta, cfg.memory.store_dtype)
    _, p2, b2, m2 = models.load_checkpoint(tmp_path)
    for x, y in zip(_leaves((params, banks)), _leaves((p2, b2))):
        np.testing.assert_array_equal(x, y)
    assert m2 == meta


@pytest.mark.slow     # the tiny training (`trained`) takes minutes
def test_exported_mirror_bank_extends_the_plain_bank(trained, tmp_path):
    """memory.export_augment: the plain items come first and are kept as they are (the filter
    is greedy in data order); the mirrored part's destinations are the mirror images of a
    plain bank's, because eq. 9 only compares distances, which a mirror keeps."""
    from dpiu_jax import config as config_lib
    cfg, params, banks, meta = models.load_checkpoint(trained)
    aug = config_lib.replace(cfg, **{"memory.export_augment": ("mirror",),
                                     "memory.export_capacity": 2 * cfg.memory.capacity})
    train, _ = loop.load_training_data(cfg, None)
    plain, _ = loop.build_banks(cfg, params["ae"], train)
    mirror_only, _ = loop.build_banks(cfg, params["ae"], train.mirrored())
    ext, msgs = loop.export_banks(aug, params["ae"], train, banks)
    assert len(msgs) == len(cfg.model.windows)
    assert loop.export_banks(cfg, params["ae"], train, banks)[0] is banks
    for p, m, e in zip(plain, mirror_only, ext):
        n_p, n_m = int(np.asarray(p.valid).sum()), int(np.asarray(m.valid).sum())
        assert e.keys.shape[0] == 2 * cfg.memory.capacity and n_p == n_m
        np.testing.assert_allclose(np.asarray(e.keys)[:n_p], np.asarray(p.keys)[:n_p], rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(np.asarray(m.dests)[:n_m] * [1, -1], np.asarray(p.dests)[:n_p],
                                   rtol=1e-5, atol=1e-6)
        assert n_p < int(np.asarray(e.valid).sum()) <= n_p + n_m
    checkpoint.save_model(tmp_path, params, ext, dict(meta, config=config_lib.to_dict(aug)),
                          cfg.memory.store_dtype)
    cfg2, _, b2, _ = models.load_checkpoint(tmp_path)
    assert cfg2 == aug and b2[0].keys.shape[0] == 2 * cfg.memory.capacity


def test_a_resumed_stage_reports_the_time_of_both_runs(monkeypatch):
    """meta["seconds"] gains the time up to each checkpoint, so what a killed run spent in a
    stage before its last save still counts after the resume (hand-computed clock)."""
    from types import SimpleNamespace
    now = {"t": 100.0}
    monkeypatch.setattr(loop.time, "time", lambda: now["t"])
    table = tuple(SimpleNamespace(name=n) for n in stages.STAGES)
    first = SimpleNamespace(meta={"stage": 0, "seconds": {}}, _clock=100.0, table=table)   # ae started at 100
    now["t"] = 130.0
    loop.Trainer._account_time(first)                     # a save at 130, then killed at 140
    assert first.meta["seconds"] == {"ae": 30.0}
    resumed = SimpleNamespace(meta={"stage": 0, "seconds": dict(first.meta["seconds"])},
                              _clock=500.0, table=table)  # restored; the stage restarts at 500
    now["t"] = 520.0
    loop.Trainer._account_time(resumed)                   # the stage ends at 520
    assert resumed.meta["seconds"] == {"ae": 50.0}
    done = SimpleNamespace(meta={"stage": len(stages.STAGES), "seconds": {}}, _clock=0.0, table=table)
    loop.Trainer._account_time(done)                      # after the last stage: nothing to add
    assert done.meta["seconds"] == {}


class _Stop(Exception):
    pass


@pytest.mark.slow     # the tiny training (`trained`) takes minutes
def test_unreadable_checkpoint_gives_clear_error(trained, tmp_path):
    import shutil
    bad = tmp_path / "bad"
    shutil.copytree(trained / "model", bad)
    for f in bad.rglob("*"):
        if f.is_file() and "state" in str(f) and f.stat().st_size > 0:
            f.write_bytes(b"garbage")
    with pytest.raises(checkpoint.CheckpointError, match="cannot be read"):
        models.load_checkpoint(bad)
    with pytest.raises(checkpoint.CheckpointError, match="no model checkpoint"):
        models.load_checkpoint(tmp_path / "nothing")


def _run(*args):
    return subprocess.run([sys.executable, *args], cwd=ROOT, capture_output=True, text=True, timeout=300)


@pytest.mark.slow
def test_cli_errors_are_one_clear_line(tmp_path):
    r = _run("evaluate.py", "--dataset", "eth", "--data-root", str(tmp_path), "--baseline", "constant-velocity")
    assert r.returncode == 2 and "error:" in r.stderr and "Traceback" not in r.stderr
    r = _run("evaluate.py", "--checkpoint", str(tmp_path / "none"))
    assert r.returncode == 2 and "python train.py" in r.stderr
    r = _run("train.py", "--dataset", "nope")
    assert r.returncode == 2 and "no config" in r.stderr


@pytest.mark.slow
def test_cli_baseline_json(tmp_path):
    out = tmp_path / "cv.json"
    r = _run("evaluate.py", "--dataset", "synthetic", "--baseline", "constant-velocity", "--k", "1", "20",
             "--json", str(out))
    assert r.returncode == 0, r.stderr
    rec = json.loads(out.read_text())
    for key in ("dataset", "split", "n", "units", "minADE_1", "minFDE_1", "ADE_at_minFDE_1", "minADE_20"):
        assert key in rec
    assert rec["n"] == 720 and rec["minADE_1"] == rec["minADE_20"]


@pytest.mark.slow
def test_reexport_with_intent_settings_copies_networks_and_banks(trained, tmp_path):
    """scripts/export_banks.py with only inference overrides (intent.*, model.kinematic_weight):
    every array is copied bit for bit, only the recorded inference settings change; a training
    setting is refused clearly."""
    out = tmp_path / "re"
    r = _run("scripts/export_banks.py", "--checkpoint", str(trained), "--out", str(out),
             "--set", "intent.omega=(8.0, 7.0, 6.0)", "--set", "intent.kmeans_iters=3",
             "--set", "model.kinematic_weight=0.5")
    assert r.returncode == 0, r.stderr
    assert "banks unchanged" in r.stdout and "kmeans_iters, omega" in r.stdout
    cfg, params, banks, _ = models.load_checkpoint(trained)
    cfg2, p2, b2, _ = models.load_checkpoint(out)
    for x, y in zip(_leaves((params, banks)), _leaves((p2, b2))):
        np.testing.assert_array_equal(x, y)
    assert cfg2.intent.omega == (8.0, 7.0, 6.0) and cfg2.intent.kmeans_iters == 3
    assert cfg2.model.kinematic_weight == 0.5
    assert ((config_lib.replace(cfg2.model, kinematic_weight=cfg.model.kinematic_weight), cfg2.memory,
             cfg2.train, cfg2.data) == (cfg.model, cfg.memory, cfg.train, cfg.data))
    r = _run("scripts/export_banks.py", "--checkpoint", str(trained), "--out", str(tmp_path / "x"),
             "--set", "train.seed=3")
    assert r.returncode == 2 and "without retraining" in r.stderr and "Traceback" not in r.stderr


def test_checkpoint_data_files_stay_small(tmp_path):
    """Three 6 MiB arrays are written into several OCDBT data files of about
    checkpoint.DATA_FILE_BYTES, not one 18 MiB file, and restore exactly."""
    import jax.numpy as jnp
    rng = np.random.default_rng(0)           # random values: they do not compress
    state = {f"a{i}": jnp.asarray(rng.standard_normal((768, 1024, 2), np.float32)) for i in range(3)}
    m = checkpoint.Manager(tmp_path / "c")
    m.save(1, state, {"k": 1})
    files = [f for f in (tmp_path / "c").rglob("*") if f.is_file()]
    big = [f.stat().st_size for f in files if f.stat().st_size > 1 << 20]
    assert len(big) >= 2 and max(big) <= checkpoint.DATA_FILE_BYTES + (6 << 20)
    got, meta = m.restore(state)
    m.close()
    assert meta == {"k": 1}
    for k in state:
        np.testing.assert_array_equal(np.asarray(got[k]), np.asarray(state[k]))


@pytest.mark.slow
def test_patience_stops_a_stage_and_keeps_its_best(tmp_path):
    """With train.stopping.patience = 2, a stage whose validation scores run 5, 4, 4.5, 4.6, ... stops
    after epoch 4 (two epochs past the best, epoch 2) and keeps epoch 2's state."""
    from dpiu_jax import config as config_lib
    cfg = config_lib.replace(tiny_config(), **{"train.stopping.patience": 2})
    tr = loop.Trainer(cfg, tmp_path, progress=False, log=lambda *_: None)
    scores = iter([5.0, 4.0, 4.5, 4.6, 4.7, 4.8])
    seen = []

    def validate():
        seen.append(tr.meta["epoch"])
        tr.run["ae"] = tr.run["ae"].replace(step=tr.run["ae"].step + 1)   # a distinct state
        return {"val_score": next(scores)}

    tr._epochs("ae", 10, lambda batch, rows, key: 0.0, validate, "ae_best")
    assert seen == [0, 1, 2, 3] and tr.meta["epoch"] == 4
    assert tr.meta["best"]["ae"] == 4.0 and tr.meta["best_epoch"]["ae"] == 2


@pytest.mark.slow
def test_precomputed_frozen_features_give_the_same_addresser_and_gan_steps(trained):
    """The trainer's per-split `Frozen` rows (queries + candidates computed once) give the
    same addresser and cGAN updates as steps that encode and retrieve themselves."""
    import functools

    from dpiu_jax.data import batch_from_samples
    from dpiu_jax.train import stages
    cfg, params, banks, _ = models.load_checkpoint(trained)
    samples = load_split("synthetic", "train", None, cfg.data)
    batch = batch_from_samples(samples, np.arange(3, 3 + cfg.train.batch_size) % len(samples),
                               cfg.train.batch_size)
    key = jax.random.key(4)
    run = loop.fresh_run(cfg)
    frozen = jax.jit(functools.partial(stages.frozen_features, cfg=cfg))(params["ae"], banks, batch)
    for warm in (True, False):
        step = jax.jit(functools.partial(stages.addr_step, cfg=cfg, warm=warm))
        (s1, l1), (s2, l2) = (step(run["addr"], params["ae"], banks, batch, key, fr)
                              for fr in (None, frozen))
        np.testing.assert_allclose(l1, l2, rtol=1e-5)
        for a, b in zip(_leaves(s1.params), _leaves(s2.params)):
            np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-6)
    gan = jax.jit(functools.partial(stages.gan_step, cfg=cfg))
    out = [gan(run["gen"], run["disc"], params["ae"], batch, key, fr)
           for fr in (None, stages.Frozen((frozen.query[0],), ()))]
    for a, b in zip(_leaves(out[0]), _leaves(out[1])):
        np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-6)


@pytest.mark.slow     # the tiny training (`trained`) takes minutes
def test_int8_banks_round_trip_within_half_a_step(trained, tmp_path):
    """memory.store_dtype='int8': every key and value comes back within half a quantisation
    step of its row (max |x| / 127 / 2, plus float16 rounding of the scale), the valid mask and
    the networks exactly (the size is measured on the real checkpoints, not here)."""
    cfg, params, banks, meta = models.load_checkpoint(trained)
    full = model.empty_banks(cfg, exported=True)
    from dpiu_jax import memory
    banks = tuple(memory.pad(b, f.valid.shape[0]) for b, f in zip(banks, full))
    checkpoint.save_model(tmp_path / "q", params, banks, meta, "int8")
    p2, b2, _ = checkpoint.load_model(tmp_path / "q", params, full, "int8")
    for x, y in zip(_leaves(params), _leaves(p2)):
        np.testing.assert_array_equal(x, y)
    for b, q in zip(banks, b2):
        np.testing.assert_array_equal(np.asarray(b.valid), np.asarray(q.valid))
        for a, c in ((b.keys, q.keys), (b.values, q.values)):
            a, c = np.asarray(a, np.float32), np.asarray(c)
            step = np.abs(a).max(1, keepdims=True) / 127
            assert (np.abs(a - c) <= 0.5 * step * 1.01 + 1e-6).all()


@pytest.mark.slow     # the tiny training (`trained`) takes minutes
@pytest.mark.parametrize("store", ["float16", "int8"])
def test_as_stored_banks_are_what_a_saved_model_loads(trained, tmp_path, store):
    """`checkpoint.as_stored`, which the chain and joint stages train and validate on, gives
    the very floats that saving and loading a model checkpoint does, and they differ from the
    float32 banks (so validating on the float32 ones would measure another model)."""
    cfg, params, banks, meta = models.load_checkpoint(trained)
    rng = np.random.default_rng(0)
    banks = tuple(b._replace(keys=np.asarray(b.keys) + rng.normal(0, 1e-3, b.keys.shape).astype(np.float32))
                  for b in banks)
    checkpoint.save_model(tmp_path / "m", params, banks, meta, store)
    _, loaded, _ = checkpoint.load_model(tmp_path / "m", params, banks, store)
    mine = checkpoint.as_stored(banks, store)
    for b, x, y in zip(banks, loaded, mine):
        for f in ("keys", "values", "starts", "dests", "valid"):
            np.testing.assert_array_equal(np.asarray(getattr(x, f)), np.asarray(getattr(y, f)))
        assert not np.array_equal(np.asarray(b.keys), np.asarray(y.keys))


HOLD_LOCK = """
import sys, time
from dpiu_jax.train import lock
lock.acquire(sys.argv[1])
print("held", flush=True)
time.sleep(120)
"""


def _holder(workdir):
    p = subprocess.Popen([sys.executable, "-c", HOLD_LOCK, str(workdir)], cwd=ROOT,
                         stdout=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "held"
    return p


def test_a_second_trainer_on_a_workdir_is_refused_and_a_dead_owners_lock_taken_over(tmp_path):
    from dpiu_jax.train import lock
    holder = _holder(tmp_path)
    try:
        with pytest.raises(lock.WorkdirBusy, match=f"in use by another training process \\(pid {holder.pid}"):
            loop.Trainer(tiny_config(), tmp_path, progress=False, log=lambda *_: None)
    finally:
        holder.kill()                       # SIGKILL: the kernel drops its lock
        holder.wait()
    lock.acquire(tmp_path)                  # taken over
    assert f"pid {__import__('os').getpid()}" in (tmp_path / lock.LOCK_NAME).read_text()
    lock.release(tmp_path)


@pytest.mark.slow
def test_cli_refuses_a_busy_workdir_in_one_line(tmp_path):
    holder = _holder(tmp_path)
    try:
        r = _run("train.py", "--workdir", str(tmp_path), "--config", "test", "--no-progress")
    finally:
        holder.kill()
        holder.wait()
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "Traceback" not in r.stderr, r.stderr
    assert f"pid {holder.pid}" in r.stderr and str(tmp_path) in r.stderr


def _fill_disk_at(monkeypatch, nth: int):
    """Make the nth checkpoint save of this process fail as a full disk does in orbax:
    a half-written temporary folder, then tensorstore's RESOURCE_EXHAUSTED."""
    import errno
    original = checkpoint.Manager.save
    calls = {"n": 0}

    def save(self, step, state, meta):
        calls["n"] += 1
        if calls["n"] != nth:
            return original(self, step, state, meta)
        real = self._mngr.save

        def full(step, *a, **k):
            (self.directory / f"{step}.orbax-checkpoint-tmp-1").mkdir()
            raise ValueError("RESOURCE_EXHAUSTED: ... No space left on device") from \
                OSError(errno.ENOSPC, "No space left on device")
        self._mngr.save = full
        try:
            return original(self, step, state, meta)
        finally:
            self._mngr.save = real
    monkeypatch.setattr(checkpoint.Manager, "save", save)


@pytest.mark.slow
def test_a_kill_then_a_full_disk_and_the_resume_stays_exact(trained, tmp_path, monkeypatch):
    """Killed right after the 2nd save, then the disk fills at the next run's 3rd save (a
    half-written folder left behind), then a clean resume: the final model equals the
    uninterrupted one."""
    original = loop.Trainer.save
    calls = {"n": 0}

    def killed_save(self):
        original(self)
        calls["n"] += 1
        if calls["n"] == 2:
            raise _Stop

    monkeypatch.setattr(loop.Trainer, "save", killed_save)
    with pytest.raises(_Stop):
        loop.train_and_evaluate(tiny_config(), tmp_path, progress=False, log=lambda *_: None)
    monkeypatch.undo()
    _fill_disk_at(monkeypatch, 3)
    with pytest.raises(checkpoint.CheckpointError) as e:
        loop.train_and_evaluate(tiny_config(), tmp_path, progress=False, log=lambda *_: None)
    msg = str(e.value)
    assert msg.startswith(f"the disk holding {tmp_path / 'ckpt'} is full: checkpoint ") and \
        "MiB are free; the last good checkpoint" in msg, msg
    assert not list((tmp_path / "ckpt").glob("*tmp*"))
    monkeypatch.undo()
    loop.train_and_evaluate(tiny_config(), tmp_path, progress=False, log=lambda *_: None)
    _, p_ref, b_ref, _ = models.load_checkpoint(trained)
    _, p_res, b_res, _ = models.load_checkpoint(tmp_path)
    for x, y in zip(_leaves((p_ref, b_ref)), _leaves((p_res, b_res))):
        np.testing.assert_allclose(x, y, rtol=1e-5, atol=1e-6)


@pytest.mark.slow     # the tiny training (`trained`) takes minutes
def test_k_above_the_models_intentions_is_said_in_the_users_terms(trained):
    cfg, params, banks, _ = models.load_checkpoint(trained)
    samples = load_split("synthetic", "test", None, cfg.data)
    n = cfg.intent.num_intentions
    with pytest.raises(ValueError, match=f"k = {n + 1} futures asked for, but this model gives 1 to {n} per agent"):
        evaluation.evaluate_model(cfg, params, banks, samples, [n + 1])


FULL_DISK_CLI = """
import errno, sys
from dpiu_jax import checkpoint
original, calls = checkpoint.Manager.save, {"n": 0}
def save(self, step, state, meta):
    calls["n"] += 1
    if calls["n"] == 3:
        def full(*a, **k):
            raise OSError(errno.ENOSPC, "No space left on device")
        self._mngr.save = full
    return original(self, step, state, meta)
checkpoint.Manager.save = save
from dpiu_jax.cli import train_main
train_main(sys.argv[1:])
"""


@pytest.mark.slow
def test_cli_full_disk_ends_with_one_line_and_no_traceback(tmp_path):
    r = _run("-c", FULL_DISK_CLI, "--workdir", str(tmp_path), "--config", "test", "--no-progress")
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr[-2000:]
    last = r.stderr.strip().splitlines()[-1]
    assert last.startswith(f"error: the disk holding {tmp_path / 'ckpt'} is full"), r.stderr[-2000:]


@pytest.mark.slow
def test_init_from_a_trained_model_runs_only_the_chain_stage(trained, tmp_path):
    """`--init-from`: the networks come from the model, the training banks are rebuilt from its
    autoencoders (the same banks), only the chain stage trains, and an addresser whose memory
    side changes shape (cosine/scaled -> attention) starts fresh there and nowhere else (with
    the scene-and-time hold-out of the chain's retrieval)."""
    cfg = config_lib.replace(tiny_config(), **{"model.addresser": "attention",
                                               "train.chain_holdout": "scene_time"})
    meta = loop.train_and_evaluate(cfg, tmp_path, init_from=str(trained), progress=False,
                                   log=lambda *_: None)
    _, p0, b0, m0 = models.load_checkpoint(trained)
    assert meta["init_from"] == str(trained)
    # the inherited stages keep their recorded times; this run's own add to theirs
    assert set(meta["seconds"]) == set(m0["seconds"]) | {"chain", "joint"}
    for stage, t in m0["seconds"].items():
        assert (meta["seconds"][stage] >= t) if stage in ("chain", "joint") else \
            (meta["seconds"][stage] == t), stage
    c1, p1, b1, _ = models.load_checkpoint(tmp_path)
    assert c1.model.addresser == "attention"
    for part in ("ae", "gen"):
        for x, y in zip(_leaves(p0[part]), _leaves(p1[part])):
            np.testing.assert_array_equal(x, y)
    for x, y in zip(_leaves(b0), _leaves(b1)):
        np.testing.assert_array_equal(x, y)
    q0, q1 = p0["addr"][0]["params"]["query_w"], p1["addr"][0]["params"]["query_w"]
    assert jax.tree.structure(q0) == jax.tree.structure(q1)
    wrong = config_lib.replace(tiny_config(), **{"model.feat_dim": 6})
    with pytest.raises(ValueError, match="does not fit this config"):
        loop.Trainer(wrong, tmp_path / "wrong", init_from=str(trained), progress=False,
                     log=lambda *_: None)


@pytest.mark.slow
def test_init_stage_retrains_that_stage_and_the_later_ones_from_fresh_networks(trained, tmp_path):
    """`train.init_stage="addr_warm"`: the autoencoders (and so the banks) are the model's,
    the addressers and the cGAN train again from the fresh networks a new run starts with
    (the same as a run from scratch has after its "bank" stage), and only the autoencoder's
    and bank's recorded times are carried over; a stage before "addr_warm" is refused."""
    cfg = config_lib.replace(tiny_config(), **{"train.init_stage": "addr_warm"})
    log = []
    tr = loop.Trainer(cfg, tmp_path, init_from=str(trained), progress=False, log=log.append)
    _, p0, b0, m0 = models.load_checkpoint(trained)
    start = loop.fresh_run(cfg)
    for part, key in (("ae", "ae_best"), ("addr", "addr_best"), ("gen", "gen_best")):
        want = p0[part] if part == "ae" else start[key]
        for x, y in zip(_leaves(want), _leaves(tr.run[key])):
            np.testing.assert_array_equal(x, y)
    meta = tr.run_all()
    _, p1, b1, _ = models.load_checkpoint(tmp_path)
    for x, y in zip(_leaves(p0["ae"]), _leaves(p1["ae"])):
        np.testing.assert_array_equal(x, y)
    for x, y in zip(_leaves(b0), _leaves(b1)):
        np.testing.assert_array_equal(x, y)
    assert any(line.startswith("[addr_warm] epoch") for line in log)
    assert any(line.startswith("[gan] epoch") for line in log)
    for part in ("addr", "gen"):
        assert any(not np.array_equal(x, y) for x, y in zip(_leaves(p0[part]), _leaves(p1[part])))
    for stage in ("ae", "bank"):
        assert meta["seconds"][stage] == m0["seconds"][stage]
    assert meta["seconds"]["addr"] != m0["seconds"]["addr"]
    # a later `train.py --init-from` that model starts at "chain", not where the model's run did
    r = _run("train.py", "--init-from", str(tmp_path), "--workdir", str(tmp_path / "next"),
             "--no-progress")
    assert r.returncode == 0, r.stderr[-2000:]
    assert "[chain] epoch" in r.stdout and "[addr_warm]" not in r.stdout and "[gan]" not in r.stdout
    assert models.load_checkpoint(tmp_path / "next")[0].train.init_stage == "chain"
    bad = config_lib.replace(tiny_config(), **{"train.init_stage": "ae"})
    with pytest.raises(ValueError, match="train.init_stage must be one of"):
        loop.Trainer(bad, tmp_path / "bad", init_from=str(trained), progress=False,
                     log=lambda *_: None)


@pytest.mark.slow
def test_cli_init_from_takes_the_models_config(trained, tmp_path):
    """`train.py --init-from MODEL` trains with the model's own config (here with one field
    overridden), and refuses a --dataset the model was not trained on, in one line."""
    wd = tmp_path / "run"
    r = _run("train.py", "--init-from", str(trained), "--workdir", str(wd), "--no-progress",
             "--set", "train.chain=({'epochs': 1, 'lr': 0.0005, 'weights': (1.0, 0.5, 0.5)},)")
    assert r.returncode == 0, r.stderr[-2000:]
    cfg, _, _, meta = models.load_checkpoint(wd)
    run = config_lib.ChainRun(epochs=1, lr=0.0005, weights=(1.0, 0.5, 0.5))
    assert cfg == config_lib.replace(tiny_config(), **{"train.chain": (run,)})
    assert {"ae", "addr", "gan", "chain", "joint"} <= set(meta["seconds"])
    r = _run("train.py", "--init-from", str(trained), "--dataset", "eth", "--workdir", str(tmp_path / "x"))
    assert r.returncode == 2 and "is a synthetic model, not eth" in r.stderr


def test_validation_subset_is_evenly_spaced_and_val_max_0_is_the_whole_split():
    cfg = tiny_config()
    whole = load_split("synthetic", "val", None, cfg.data)
    _, sub = loop.load_training_data(cfg, None, val_max=20)
    _, full = loop.load_training_data(cfg, None, val_max=0)
    assert len(whole) > 20 and len(sub) == 20 and len(full) == len(whole)
    np.testing.assert_array_equal(sub.obs[0], whole.obs[0])
    np.testing.assert_array_equal(sub.obs[-1], whole.obs[-1])
    np.testing.assert_array_equal(full.obs, whole.obs)


@pytest.mark.slow
def test_chain_select_nll_keeps_the_epoch_of_the_lowest_validation_likelihood(trained, tmp_path):
    """A chain run with select = "nll": every chain epoch logs the validation NLL beside minFDE, the
    width is fitted once at the stage's start (to uniform weights, as evaluate.py fits it), and
    the exported addresser is the epoch with the lowest NLL: `evaluation.calibration` of the
    exported model at that width gives the kept score."""
    cfg = config_lib.replace(tiny_config(), **{"train.chain": (
        config_lib.ChainRun(epochs=3, lr=0.05, select="nll",
                            stopping=config_lib.Stopping(patience=0, val_max=1024)),)})
    meta = loop.train_and_evaluate(cfg, tmp_path, init_from=str(trained), progress=False,
                                   log=lambda *_: None)
    recs = [json.loads(x) for x in (tmp_path / "metrics.jsonl").read_text().splitlines()]
    chain = [r for r in recs if r.get("stage") == "chain" and "val_nll" in r]
    assert [r["epoch"] for r in chain] == [0, 1, 2, 3]
    assert all(r["val_score"] == r["val_nll"] and "val_intent_minFDE" in r for r in chain)
    assert meta["best"]["chain"] == min(r["val_nll"] for r in chain)
    c0, p0, b0, _ = models.load_checkpoint(trained)         # the stage's start
    _, val = loop.load_training_data(c0, None, val_max=1024)
    grid = evaluation.calibration(c0, p0, b0, val, evaluation.bandwidth_grid(val))
    assert chain[0]["val_nll_uniform"] == pytest.approx(float(np.min(grid["nll_uniform"])), rel=1e-5)
    h = float(grid["bandwidths"][int(np.argmin(grid["nll_uniform"]))])
    c1, p1, b1, _ = models.load_checkpoint(tmp_path)
    kept = evaluation.calibration(c1, p1, b1, val, [h])
    assert float(kept["nll_inclination"][0]) == pytest.approx(meta["best"]["chain"], rel=1e-5)
    bad = config_lib.ChainRun(select="fde")
    with pytest.raises(ValueError, match=r"train.chain\[\].select"):
        loop.Trainer(cfg, tmp_path / "bad", progress=False, log=lambda *_: None).stage_chain("chain", bad)
