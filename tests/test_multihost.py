"""Multi-process data parallelism on localhost (`jax.distributed`, CPU collectives over gloo).

Two processes with 2 simulated CPU devices each form one 4-device mesh. Every process builds
the same global batch and feeds the rows of its own devices; the gradient all-reduce crosses
the process boundary. Both must end with the same parameters, equal (to float tolerance) to
a single-process run, and `train.py --coordinator ...` must train a stage with only process 0
writing logs.
"""
import functools
import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
N_PROC, LOCAL_DEV, STEPS, TIMEOUT = 2, 2, 3, 420


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _steps(mesh=None) -> dict:
    """A few autoencoder steps of the tiny config (the gan step is covered by
    test_parallel.py); the parameters as one flat vector."""
    import jax

    from dpiu_jax import configs
    from dpiu_jax.data import iterate_batches, load_split
    from dpiu_jax.train import loop, parallel, stages

    cfg = configs.load("test")
    samples = load_split("synthetic", "train", None, cfg.data)
    batches = [next(iterate_batches(samples, cfg.train.batch_size, shuffle=True, seed=0, epoch=e))
               for e in range(STEPS)]
    ae = jax.jit(functools.partial(stages.ae_step, cfg=cfg))
    st = loop.fresh_run(cfg)
    if mesh is not None:
        ae = parallel.data_parallel(ae, mesh)
        st = parallel.replicate(st, mesh)
    key = jax.random.key(0)
    a, losses = st["ae"], []
    for i, b in enumerate(batches):
        a, loss = ae(a, b, jax.random.fold_in(key, i))
        losses.append(float(loss))
    flat = np.concatenate([np.asarray(parallel.to_host(x)).ravel().astype(np.float64)
                           for x in jax.tree.leaves(a.params)])
    return {"losses": losses, "params": flat.tolist()}


def _worker(coordinator: str, nproc: int, pid: int, out: str) -> None:
    from dpiu_jax.train import parallel
    parallel.initialize_distributed(coordinator, nproc, pid, timeout_s=120)
    import jax
    assert jax.process_count() == nproc and jax.device_count() == nproc * LOCAL_DEV
    res = _steps(parallel.make_mesh())
    flat = np.asarray(res["params"])
    res.update(process=jax.process_index(), devices=jax.device_count(),
               checksum=float(flat.sum()), abs_checksum=float(np.abs(flat).sum()))
    Path(out).write_text(json.dumps(res))
    jax.distributed.shutdown()


def _env():
    env = dict(os.environ, JAX_PLATFORMS="cpu", PYTHONPATH=str(ROOT),
               XLA_FLAGS=f"--xla_force_host_platform_device_count={LOCAL_DEV}")
    env.pop("JAX_NUM_CPU_DEVICES", None)
    return env


def _run_all(cmds, tmp_path, timeout=TIMEOUT):
    """Start every command, wait for all (killing all on timeout or failure); return logs."""
    procs, logs = [], []
    try:
        for i, cmd in enumerate(cmds):
            log = open(tmp_path / f"proc{i}.log", "w")
            logs.append(log)
            procs.append(subprocess.Popen(cmd, cwd=ROOT, env=_env(), stdout=log,
                                          stderr=subprocess.STDOUT))
        deadline = time.monotonic() + timeout
        while any(p.poll() is None for p in procs):
            if time.monotonic() > deadline:
                raise TimeoutError(f"processes still running after {timeout} s")
            if any(p.poll() not in (None, 0) for p in procs):
                break                     # one failed: the others would wait forever
            time.sleep(0.5)
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait(10)
        for log in logs:
            log.close()
    texts = [(tmp_path / f"proc{i}.log").read_text() for i in range(len(cmds))]
    codes = [p.returncode for p in procs]
    return codes, texts


def _skip_if_no_collectives(texts):
    for t in texts:
        if "collectives" in t.lower() and ("not implemented" in t.lower() or "unimplemented" in t.lower()):
            pytest.skip("this jaxlib's CPU backend has no cross-process collectives: " + t[-400:])


def test_two_processes_agree_with_one(tmp_path):
    coord = f"127.0.0.1:{_free_port()}"
    outs = [tmp_path / f"out{i}.json" for i in range(N_PROC)]
    cmds = [[sys.executable, __file__, coord, str(N_PROC), str(i), str(outs[i])]
            for i in range(N_PROC)]
    codes, texts = _run_all(cmds, tmp_path)
    if any(codes):
        _skip_if_no_collectives(texts)
    assert codes == [0] * N_PROC, "\n-----\n".join(t[-2500:] for t in texts)
    res = [json.loads(o.read_text()) for o in outs]
    assert [r["process"] for r in res] == list(range(N_PROC))
    assert all(r["devices"] == N_PROC * LOCAL_DEV for r in res)
    assert res[0]["checksum"] == res[1]["checksum"]
    assert res[0]["abs_checksum"] == res[1]["abs_checksum"]
    assert res[0]["losses"] == res[1]["losses"]
    # the same steps in this (single-process, single-device) interpreter
    ref = _steps(None)
    np.testing.assert_allclose(res[0]["losses"], ref["losses"], rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(res[0]["params"], ref["params"], rtol=1e-4, atol=1e-5)


def test_train_py_multiprocess(tmp_path):
    """train.py wiring: `--stage ae` of the tiny config over 2 processes x 2 devices."""
    coord = f"127.0.0.1:{_free_port()}"
    work = tmp_path / "run"
    base = [sys.executable, str(ROOT / "train.py"), "--dataset", "synthetic",
            "--config", str(ROOT / "configs" / "test.py"), "--workdir", str(work),
            "--stage", "ae", "--no-progress", "--coordinator", coord,
            "--num-processes", str(N_PROC)]
    codes, texts = _run_all([base + ["--process-id", str(i)] for i in range(N_PROC)], tmp_path)
    if any(codes):
        _skip_if_no_collectives(texts)
    assert codes == [0] * N_PROC, "\n-----\n".join(t[-2500:] for t in texts)
    assert "[ae] epoch 1/1" in texts[0]
    assert "[ae]" not in texts[1] and "[data]" not in texts[1]     # only process 0 logs
    recs = [json.loads(x) for x in (work / "metrics.jsonl").read_text().splitlines()]
    assert [r["stage"] for r in recs] == ["ae"]                      # written once, not twice
    assert np.isfinite(recs[0]["train_loss"])
    assert (work / "config.json").is_file()
    assert any((work / "ckpt").iterdir())


if __name__ == "__main__":
    _worker(sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4])
