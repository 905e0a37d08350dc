"""benchmarks/run.py --quick on a model trained here from configs/test.py: every JSON key is
present with a sane value (no timing thresholds).

Training and the benchmark run in subprocesses that share a persistent XLA compilation
cache (in tmp_path), so the benchmark's training-step compilations are cache hits.
"""
import json
import math
import os
import subprocess
import sys

import pytest
from pathlib import Path

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]

TRAIN = """
import sys
from dpiu_jax import configs
from dpiu_jax import config as config_lib
from dpiu_jax.train.loop import train_and_evaluate
cfg = config_lib.replace(configs.load("test"), **{"train.ckpt_every_steps": 10_000})
train_and_evaluate(cfg, sys.argv[1], progress=False)
"""

KEYS = ("predictor_latency_ms", "latency_ms_batch1_median", "latency_ms_batch1_p90", "testset_seconds",
        "agents_per_second", "compile_seconds", "stages", "retrieval",
        "train_samples_per_second", "flops_per_agent", "peak_flops", "machine", "command",
        "first_call_seconds", "latency_ms_batch1_jit_median")
STAGES = ("encoders", "retrieval", "retrieval_addressing_decoding", "intent_chain", "generator",
          "pipeline")
TRAIN_STAGES = ("ae", "addr_warm", "addr", "gan")


def _pos(x) -> bool:
    return isinstance(x, (int, float)) and math.isfinite(x) and x > 0


def test_bench_quick(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT), JAX_PLATFORMS="cpu",
               JAX_COMPILATION_CACHE_DIR=str(tmp_path / "xla_cache"),
               JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0",
               JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES="0")
    env.pop("XLA_FLAGS", None)
    env.pop("JAX_NUM_CPU_DEVICES", None)
    work = tmp_path / "run"
    r = subprocess.run([sys.executable, "-c", TRAIN, str(work)], cwd=ROOT, env=env,
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    out = tmp_path / "bench.json"
    r = subprocess.run([sys.executable, "benchmarks/run.py", "--dataset", "synthetic",
                        "--checkpoint", str(work), "--json", str(out), "--quick"],
                       cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    rec = json.loads(out.read_text())

    for k in KEYS:
        assert k in rec, k
    for k in ("latency_ms_batch1_median", "latency_ms_batch1_p90", "testset_seconds",
              "agents_per_second", "flops_per_agent", "peak_flops"):
        assert _pos(rec[k]), (k, rec[k])
    assert rec["latency_ms_batch1_p90"] >= rec["latency_ms_batch1_median"]
    assert rec["latency_calls"] >= 5
    assert _pos(rec["first_call_seconds"]["cold"]) and _pos(rec["first_call_seconds"]["warm"])
    assert rec["first_call"]["cache_dir"] and rec["first_call"]["cold"]["cache_entries"] > 0
    assert 0 < rec["flops_fraction"] < 1
    assert rec["agents"] > 0 and rec["k"] == 6          # test config: K capped at num_intentions
    assert rec["compile_seconds"] and all(_pos(v) for v in rec["compile_seconds"].values())
    for s in STAGES:
        assert s in rec["stages"], s
        assert rec["stages"][s]["batch_size"] == 512
        assert rec["stages"][s]["ms_per_batch"] >= 0
    for s in TRAIN_STAGES:
        assert _pos(rec["train_samples_per_second"][s]), s
    assert [row["bank"] for row in rec["retrieval"]] == [1_000, 10_000]
    for row in rec["retrieval"]:
        assert "error" not in row, row
        assert _pos(row["seconds"]) and row["peak_mb"] >= 0
        assert row["k"] == max(20, 18, 16) and row["dim"] == 16 and row["queries"] == 4096
    assert rec["retrieval"][1]["peak_mb"] > 0
    m = rec["machine"]
    assert m["backend"] == "cpu" and m["cores"] >= 1 and m["jax"]
    assert "--quick" in rec["command"]
    assert list(rec["predictor_latency_ms"]) == ["1", "8", "20", "50", "64"]
    assert all(_pos(v) for v in rec["predictor_latency_ms"].values())
    assert Path(rec["predictor_latency_png"]).read_bytes()[:4] == b"\x89PNG"
