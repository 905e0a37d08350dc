"""Speed benchmark of a trained DPIU model: latency, throughput, per-stage times, training
step throughput, retrieval scaling and FLOP utilisation, written as one JSON record.

    python benchmarks/run.py --dataset sdd --data-root ../shared/data \
        --checkpoint checkpoints/sdd --json results/bench_sdd.json       (`make bench`)

Every timing is taken after compilation (compile times are reported apart, in
`compile_seconds`) and after a warm-up call; every call is synchronised with
`jax.block_until_ready`. `--quick` shrinks everything (a few calls, banks up to 1e4) for tests.
The batch-1 latency goes through `dpiu_jax.Predictor`; `first_call_seconds` times fresh
processes from start to first prediction, with an empty and then a filled compilation cache.
The persistent compilation cache is used only where JAX is told to
(`JAX_COMPILATION_CACHE_DIR`; `compile_cache_dir` in the record). A benchmark harness, not part
of the library: it lives beside the scripts that use it, outside the package.
"""
from __future__ import annotations

import argparse
import functools
import json
import os
import platform
import resource
import subprocess
import sys
import time

import numpy as np
from pathlib import Path


K_DEFAULT = 20
RETRIEVAL_QUERIES = 4096


# ------------------------------------------------------------------------------ helpers
def _block(x):
    import jax
    return jax.block_until_ready(x)


def _compile(fn, *args):
    """(compiled executable, seconds spent lowering + compiling)."""
    import jax
    t0 = time.perf_counter()
    c = jax.jit(fn).lower(*args).compile()
    return c, time.perf_counter() - t0


def _times(fn, args, calls: int, warmup: int = 1) -> list[float]:
    """Wall seconds of `calls` synchronised calls of fn(*args) after `warmup` calls."""
    for _ in range(warmup):
        _block(fn(*args))
    out = []
    for _ in range(calls):
        t0 = time.perf_counter()
        _block(fn(*args))
        out.append(time.perf_counter() - t0)
    return out


def median_ms(fn, *args, calls: int = 20) -> float:
    """Median milliseconds of `calls` synchronised calls of fn(*args) after one warm-up call."""
    return 1e3 * _pct(_times(fn, args, calls), 50)


def _pct(xs, q):
    import numpy as np
    return float(np.percentile(np.asarray(xs), q))


def _flops(compiled) -> float | None:
    ca = compiled.cost_analysis()
    if isinstance(ca, (list, tuple)):
        ca = ca[0] if ca else None
    if not ca:
        return None
    f = ca.get("flops")
    return float(f) if f is not None and f >= 0 else None


def _memory(compiled) -> dict | None:
    try:
        m = compiled.memory_analysis()
    except Exception:       # not every backend implements it
        return None
    if m is None:
        return None
    fields = ("argument_size_in_bytes", "output_size_in_bytes", "temp_size_in_bytes",
              "generated_code_size_in_bytes")
    return {f: int(getattr(m, f)) for f in fields if hasattr(m, f)}


def machine_info() -> dict:
    import jax
    cpu = platform.processor() or ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:
        usable = os.cpu_count()
    return {"cpu": cpu, "cores": os.cpu_count(), "usable_cores": usable,
            "load_average_1m": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
            "python": platform.python_version(), "platform": platform.platform(),
            "jax": jax.__version__, "jaxlib": getattr(jax.lib, "__version__", None) or
            __import__("jaxlib").__version__, "backend": jax.default_backend(),
            "devices": [str(d) for d in jax.devices()], "device_kind": jax.devices()[0].device_kind}


# ---------------------------------------------------------------------- the measurements
def bench_batch1(predictor, samples, k, calls, key):
    """Latency of `Predictor.predict` on one agent (host-side padding, the jitted
    model.predict, numpy outputs), of the jitted call alone, and the executable's FLOPs."""
    from dpiu_jax.data import batch_from_samples
    p = predictor
    one = (samples.obs[:1], samples.nbr[:1], samples.nbr_mask[:1])
    fn = lambda *a: p.predict(*a, k=k, key=key)
    t0 = time.perf_counter()
    fn(*one)                                            # trace + compile + first call
    comp_s = time.perf_counter() - t0
    b1 = batch_from_samples(samples, [0])
    compiled = p._programs[(1, k)].lower(p.params, p.banks, b1, key).compile()   # cached
    ts = _times(fn, one, calls, warmup=3)
    jit_ts = _times(compiled, (p.params, p.banks, b1, key), calls, warmup=1)
    return {"median_ms": 1e3 * _pct(ts, 50), "p90_ms": 1e3 * _pct(ts, 90),
            "min_ms": 1e3 * min(ts), "calls": len(ts), "compile_s": comp_s,
            "jit_median_ms": 1e3 * _pct(jit_ts, 50), "traces": sum(p.traces.values()),
            "flops": _flops(compiled), "memory": _memory(compiled)}


SCENE_SIZES = (1, 8, 20, 50, 64, 80, 150, 300, 512)


def bench_scene_sizes(predictor, samples, k, key, calls, sizes=SCENE_SIZES):
    """`Predictor.predict` latency for a scene of N agents (the first N of the split, repeated
    if it has fewer), median of `calls` after one warm-up call per N (which compiles the
    buckets it needs). -> {N: {"median_ms", "min_ms"}}."""
    out = {}
    for n in sizes:
        rows = np.arange(n) % len(samples)
        args = (samples.obs[rows], samples.nbr[rows], samples.nbr_mask[rows])
        fn = lambda *a: predictor.predict(*a, k=k, key=key)
        ts = _times(fn, args, calls, warmup=1)
        out[n] = {"median_ms": 1e3 * _pct(ts, 50), "min_ms": 1e3 * min(ts)}
    return out


def plot_scene_sizes(curve: dict, path: str, title: str) -> None:
    """The latency curve of `bench_scene_sizes` as a PNG."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    ns = sorted(int(n) for n in curve)
    fig, ax = plt.subplots(figsize=(5.5, 3.6), dpi=120)
    ax.plot(ns, [curve[n]["median_ms"] for n in ns], "o-", label="median")
    ax.set_xlabel("agents in the scene (N)")
    ax.set_ylabel("Predictor.predict (ms)")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


FIRST_CALL = """
import json, sys, time
t0 = time.time()
import numpy as np
from dpiu_jax import Predictor
t1 = time.time()
p = Predictor.load(sys.argv[1])
t2 = time.time()
a = np.load(sys.argv[2])
out = p.predict(a["past"], a["nbr"], a["mask"], k=int(sys.argv[3]))
np.asarray(out[0])
t3 = time.time()
import jax
print(json.dumps({"started": t0, "imported": t1, "loaded": t2, "predicted": t3,
                  "cache_dir": jax.config.jax_compilation_cache_dir}))
"""


def bench_first_call(checkpoint, samples, k, timeout):
    """Seconds from starting a fresh `python -c` (`from dpiu_jax import Predictor`,
    `Predictor.load`, `predict` of one agent) to its first prediction: with an empty
    compilation cache folder (cold), then again with the same, now filled folder (warm).
    The folder is a temporary one (`DPIU_JAX_CACHE`), deleted afterwards."""
    import tempfile

    import numpy as np
    pkg_parent = str(Path(__file__).resolve().parents[1])
    drop = ("JAX_COMPILATION_CACHE_DIR", "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS",
            "JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES")
    env = {n: v for n, v in os.environ.items() if n not in drop}
    env["PYTHONPATH"] = os.pathsep.join(p for p in (pkg_parent, env.get("PYTHONPATH")) if p)
    out = {}
    with tempfile.TemporaryDirectory(prefix="dpiu-first-call-") as tmp:
        cache = Path(tmp) / "jax-cache"
        agent = Path(tmp) / "agent.npz"
        np.savez(agent, past=samples.obs[:1], nbr=samples.nbr[:1], mask=samples.nbr_mask[:1])
        env["DPIU_JAX_CACHE"] = str(cache)
        for run in ("cold", "warm"):
            t0 = time.time()
            r = subprocess.run([sys.executable, "-c", FIRST_CALL, str(checkpoint), str(agent),
                                str(k)], capture_output=True, text=True, timeout=timeout, env=env)
            if r.returncode != 0:
                raise RuntimeError(f"first-call subprocess failed: {(r.stderr or r.stdout)[-1000:]}")
            t = json.loads(r.stdout.strip().splitlines()[-1])
            files = [f for f in cache.rglob("*") if f.is_file()]
            out[run] = {"seconds": t["predicted"] - t0, "start_and_import_s": t["imported"] - t0,
                        "load_s": t["loaded"] - t["imported"],
                        "predict_s": t["predicted"] - t["loaded"], "cache_entries": len(files),
                        "cache_mb": sum(f.stat().st_size for f in files) / 2 ** 20}
        out["cache_dir"] = t["cache_dir"]
    return out


def bench_testset(cfg, params, banks, samples, k):
    """The whole split through `evaluation.predict_split` (batch EVAL_BATCH)."""
    from dpiu_jax import evaluation
    t0 = time.perf_counter()
    _, seconds = evaluation.predict_split(cfg, params, banks, samples, k)
    wall = time.perf_counter() - t0
    return {"seconds": seconds, "agents": len(samples), "agents_per_second": len(samples) / seconds,
            "batch_size": evaluation.EVAL_BATCH,
            "first_batch_and_host_seconds": wall - seconds}


def bench_stages(cfg, params, banks, samples, k, calls, key):
    """Per-stage times at the eval batch size, each stage jitted on its own."""
    import jax

    from dpiu_jax import evaluation, intent, memory, model
    from dpiu_jax.data import batch_from_samples
    from dpiu_jax.transforms import normalize

    bs = evaluation.EVAL_BATCH
    idx = list(range(min(bs, len(samples))))
    batch = batch_from_samples(samples, idx, bs)
    ic = cfg.intent
    k_int, k_gen = jax.random.split(key)

    def normalize_fn(b):
        return normalize(b, cfg.data)[0]

    def encode_fn(p, inputs):
        return model.encode(p, inputs, cfg)

    def retrieve_fn(feats, bk):
        return tuple(memory.retrieve(q, b.keys, b.valid, ic.prefilter[r])
                     for r, (q, b) in enumerate(zip(feats, bk)))

    def coarse_fn(p, bk, inputs):
        return model.coarse_intentions(p, bk, inputs, cfg)

    def intent_fn(coarse, scores, kk):
        return intent.predict_intentions(coarse, scores, kk, model.chain_config(cfg), k)

    def generate_fn(p, f, ints, kk):
        return model.generate(p, f, ints, kk, cfg)

    out, comp = {}, {}

    def run(name, fn, *args):
        c, s = _compile(fn, *args)
        comp[name] = s
        ts = _times(c, args, calls, warmup=1)
        out[name] = {"ms_per_batch": 1e3 * _pct(ts, 50), "ms_per_batch_min": 1e3 * min(ts),
                     "batch_size": bs, "calls": len(ts)}
        return c(*args)

    inputs = run("normalize", normalize_fn, batch)
    feats = run("encoders", encode_fn, params, inputs)
    run("retrieval", retrieve_fn, feats, banks)
    coarse, scores, _ = run("retrieval_addressing_decoding_with_encoders", coarse_fn, params,
                            banks, inputs)
    out["retrieval_addressing_decoding"] = {
        "ms_per_batch": max(0.0, out["retrieval_addressing_decoding_with_encoders"]["ms_per_batch"]
                            - out["encoders"]["ms_per_batch"]),
        "batch_size": bs, "derived": "coarse_intentions minus encoders"}
    ints, _ = run("intent_chain", intent_fn, coarse, scores, k_int)
    run("generator", generate_fn, params, feats[0], ints, k_gen)
    ts = _times(evaluation._predict_fn(cfg, k, params, banks, batch, key), (params, banks, batch, key),
                calls, warmup=1)
    out["pipeline"] = {"ms_per_batch": 1e3 * _pct(ts, 50), "ms_per_batch_min": 1e3 * min(ts),
                       "batch_size": bs, "calls": len(ts),
                       "note": "model.predict, the jitted function predict_split uses"}
    return out, comp


def training_config(cfg, dataset: str):
    """A checkpoint's config with the training settings a new training of `dataset` uses (the
    dataset config's encoder flags and `train` section): the networks stay the checkpoint's."""
    from dpiu_jax import config as config_lib
    from dpiu_jax.cli import load_config
    ds = load_config(dataset)
    return config_lib.replace(cfg, **{"model.nbr_fraction": ds.model.nbr_fraction},
                              train=ds.train)


def bench_train(cfg, params, banks, train_samples, steps):
    """Samples/s of each stage's jitted step on real training batches, fresh states, called
    as `train.loop.Trainer` calls it: the addresser and cGAN steps get their batch's
    precomputed `stages.Frozen` rows (its one-off cost per stage is reported separately as
    `frozen_features`, samples/s over the bench batches), at each stage's configured batch
    size (`train.addr_batch_size` for the addresser)."""
    import jax

    from dpiu_jax.data import iterate_batches
    from dpiu_jax.train import loop, stages

    def batches_of(bs):
        out = []
        for e in range(steps + 1):               # enough batches even for a tiny split
            for b in iterate_batches(train_samples, bs, shuffle=True, seed=cfg.train.seed, epoch=e):
                out.append(b)
                if len(out) > steps:
                    return out
        return out

    bs = cfg.train.batch_size
    bs_addr = cfg.train.addr_batch_size or bs
    batches = {b: batches_of(b) for b in {bs, bs_addr}}
    run = loop.fresh_run(cfg)
    ae_params = params["ae"]
    key = jax.random.key(cfg.train.seed)
    res, comp = {}, {}

    ff = jax.jit(functools.partial(stages.frozen_features, cfg=cfg))
    _block(ff(ae_params, banks, batches[bs][0]))
    t0 = time.perf_counter()
    frozen = {b: [jax.tree.map(np.asarray, ff(ae_params, banks, x)) for x in batches[b]]
              for b in batches}
    dt = time.perf_counter() - t0
    n_rows = sum(len(v) * b for b, v in batches.items())
    res["frozen_features"] = {"samples_per_second": n_rows / dt, "note": "once per stage, not per step"}

    def measure(step, state, extra, n_state, frozen_of, bs):
        fn = jax.jit(step)
        bl = batches[bs]
        t0 = time.perf_counter()
        c = fn.lower(*state, *extra, bl[0], key, *frozen_of(0)).compile()
        comp = time.perf_counter() - t0
        st = c(*state, *extra, bl[0], key, *frozen_of(0))[:n_state]        # warm-up step
        _block(st)
        t0 = time.perf_counter()
        for i, b in enumerate(bl[1:steps + 1]):
            st = c(*st, *extra, b, jax.random.fold_in(key, i), *frozen_of(i + 1))[:n_state]
        _block(st)
        dt = time.perf_counter() - t0
        return {"samples_per_second": steps * bs / dt, "ms_per_step": 1e3 * dt / steps,
                "batch_size": bs, "steps": steps}, comp

    res["ae"], comp["train_ae"] = measure(
        functools.partial(stages.ae_step, cfg=cfg), (run["ae"],), (), 1, lambda i: (), bs)
    for warm, name in ((True, "addr_warm"), (False, "addr")):
        res[name], comp[f"train_{name}"] = measure(
            functools.partial(stages.addr_step, cfg=cfg, warm=warm), (run["addr"],),
            (ae_params, banks), 1, lambda i: (frozen[bs_addr][i],), bs_addr)
    res["gan"], comp["train_gan"] = measure(
        functools.partial(stages.gan_step, cfg=cfg), (run["gen"], run["disc"]),
        (ae_params,), 2, lambda i: (stages.Frozen((frozen[bs][i].query[0],), ()),), bs)
    return res, comp


def bench_peak_flops(n: int, calls: int) -> dict:
    """The machine's float32 matmul rate (FLOP/s) on an n x n x n product."""
    import jax
    import jax.numpy as jnp
    a = jax.random.normal(jax.random.key(0), (n, n), jnp.float32)
    b = jax.random.normal(jax.random.key(1), (n, n), jnp.float32)
    c, _ = _compile(jnp.matmul, a, b)
    ts = _times(c, (a, b), calls, warmup=2)
    return {"peak_flops": 2.0 * n ** 3 / min(ts), "median_flops": 2.0 * n ** 3 / _pct(ts, 50),
            "matmul_n": n, "calls": calls}


def _peak_rss_kb() -> tuple[int, str]:
    """Peak resident set size of this process in KiB and how it was read. VmHWM belongs to
    the process image (reset by exec); ru_maxrss is the fallback, but on Linux a child
    inherits its parent's value at fork, so it is wrong for a small child of a big parent."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]), "VmHWM"
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, "ru_maxrss"


def retrieval_worker(m: int, d: int, k: int, q: int, repeats: int) -> dict:
    """Run in a fresh process: time memory.retrieve for a random bank of m items and report
    the growth of peak RSS over the process's baseline after JAX start-up."""
    import jax
    import jax.numpy as jnp

    from dpiu_jax import memory
    _block(jnp.zeros(()) + 1)                                    # backend up
    base_kb, how = _peak_rss_kb()
    kq, kk = jax.random.split(jax.random.key(0))
    queries = jax.random.normal(kq, (q, d), jnp.float32)
    keys = jax.random.normal(kk, (m, d), jnp.float32)
    valid = jnp.ones((m,), bool)
    _block((queries, keys))
    fn = functools.partial(memory.retrieve, k=k)
    t0 = time.perf_counter()
    c = jax.jit(fn).lower(queries, keys, valid).compile()
    comp = time.perf_counter() - t0
    ts = _times(c, (queries, keys, valid), repeats, warmup=0)
    peak_kb, _ = _peak_rss_kb()
    return {"bank": m, "seconds": _pct(ts, 50), "seconds_min": min(ts), "repeats": repeats,
            "compile_seconds": comp, "peak_mb": (peak_kb - base_kb) / 1024.0,
            "peak_source": how, "baseline_mb": base_kb / 1024.0,
            "bank_mb": m * d * 4 / 2 ** 20, "queries": q, "dim": d, "k": k,
            "compiled_memory": _memory(c)}


def bench_retrieval(sizes, d, k, q, timeout):
    rows = []
    for m in sizes:
        repeats = 3 if m <= 100_000 else 1
        cmd = [sys.executable, str(Path(__file__).resolve()), "--_retrieval-worker",
               f"{m},{d},{k},{q},{repeats}"]
        # the worker imports the package exactly as this process did
        pkg_parent = str(Path(sys.modules["dpiu_jax"].__file__).resolve().parents[1])
        path = os.pathsep.join(p for p in (pkg_parent, os.environ.get("PYTHONPATH")) if p)
        try:
            r = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout,
                               env=dict(os.environ, PYTHONPATH=path))
        except subprocess.TimeoutExpired:
            rows.append({"bank": m, "seconds": None, "peak_mb": None, "error": f"timeout {timeout}s"})
            continue
        if r.returncode != 0:
            rows.append({"bank": m, "seconds": None, "peak_mb": None,
                         "error": (r.stderr or r.stdout)[-500:]})
            continue
        rows.append(json.loads(r.stdout.strip().splitlines()[-1]))
    return rows


# ---------------------------------------------------------------------------------- main
def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dataset", help="dataset of the test split (eth, ..., sdd, synthetic)")
    ap.add_argument("--data-root", help="folder with eth_ucy/, sdd/, ... (default $DPIU_DATA or ./data)")
    ap.add_argument("--checkpoint", help="model directory or training workdir")
    ap.add_argument("--json", help="write the record here")
    ap.add_argument("--split", default="test")
    ap.add_argument("--k", type=int, default=K_DEFAULT,
                    help="samples per agent (capped at the config's intent.num_intentions)")
    ap.add_argument("--calls", type=int, default=50, help="timed batch-1 calls (>= 50 for the record)")
    ap.add_argument("--quick", action="store_true", help="tiny run for tests")
    ap.add_argument("--_retrieval-worker", dest="retrieval_worker", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)

    if args.retrieval_worker:
        m, d, k, q, rep = (int(x) for x in args.retrieval_worker.split(","))
        print(json.dumps(retrieval_worker(m, d, k, q, rep)))
        return
    if not (args.dataset and args.checkpoint and args.json):
        ap.error("--dataset, --checkpoint and --json are required")

    import jax

    from dpiu_jax import evaluation, models
    from dpiu_jax.data import load_split
    from dpiu_jax.predictor import Predictor

    t_start = time.perf_counter()
    quick = args.quick
    calls = min(args.calls, 10) if quick else args.calls
    stage_calls = 3 if quick else 10
    train_steps = 2 if quick else 10
    sizes = [1_000, 10_000] if quick else [1_000, 10_000, 100_000, 1_000_000]

    cfg, params, banks, meta = models.load_checkpoint(args.checkpoint)
    if cfg.data.dataset != args.dataset:
        print(f"warning: the checkpoint was trained on {cfg.data.dataset!r}, benchmarking on "
              f"{args.dataset!r}", file=sys.stderr)
    k = min(args.k, cfg.intent.num_intentions)
    samples = load_split(args.dataset, args.split, args.data_root, cfg.data)
    train_samples = load_split(args.dataset, "train", args.data_root, cfg.data)
    key = jax.random.key(cfg.train.eval_seed)
    log = lambda s: print(f"[bench] {s}", file=sys.stderr, flush=True)
    log(f"{args.dataset}/{args.split}: {len(samples)} agents, K={k}, backend {jax.default_backend()}")

    b1 = bench_batch1(Predictor(cfg, params, banks, meta), samples, k, calls, key)
    log(f"batch 1 (Predictor.predict): median {b1['median_ms']:.2f} ms, p90 {b1['p90_ms']:.2f} ms"
        f" (jitted call alone {b1['jit_median_ms']:.2f} ms)")
    predictor = Predictor(cfg, params, banks, meta)
    scene = bench_scene_sizes(predictor, samples, k, key, 2 if quick else 5,
                              SCENE_SIZES[:5] if quick else SCENE_SIZES)
    log("Predictor latency by scene size (ms): " +
        ", ".join(f"{n}: {v['median_ms']:.0f}" for n, v in scene.items()))
    ts = bench_testset(cfg, params, banks, samples, k)
    log(f"test split: {ts['seconds']:.3f} s, {ts['agents_per_second']:.1f} agents/s")
    st, st_comp = bench_stages(cfg, params, banks, samples, k, stage_calls, key)
    log("stages (ms/batch): " + ", ".join(f"{n} {v['ms_per_batch']:.2f}" for n, v in st.items()))
    tr, tr_comp = bench_train(training_config(cfg, args.dataset), params, banks, train_samples,
                              train_steps)
    log("train samples/s: " + ", ".join(f"{n} {v['samples_per_second']:.0f}" for n, v in tr.items()))
    pk = bench_peak_flops(1024 if quick else 4096, 3 if quick else 5)
    log(f"peak matmul: {pk['peak_flops'] / 1e9:.1f} GFLOP/s")
    d = 2 * cfg.model.feat_dim
    rk = max(cfg.intent.prefilter)
    rt = bench_retrieval(sizes, d, rk, RETRIEVAL_QUERIES, timeout=300 if quick else 1800)
    log("retrieval: " + ", ".join(f"{r['bank']}: {r['seconds']}" for r in rt))
    fc = bench_first_call(args.checkpoint, samples, k, timeout=600 if quick else 1800)
    log(f"first call from a fresh process: cold {fc['cold']['seconds']:.1f} s, "
        f"warm {fc['warm']['seconds']:.1f} s")

    flops = b1["flops"]
    aps = ts["agents_per_second"]
    record = {
        "command": " ".join([Path(sys.executable).name] + sys.argv) if argv is None
        else " ".join(["benchmarks/run.py"] + list(argv)),
        "dataset": args.dataset, "split": args.split, "checkpoint": str(args.checkpoint),
        "config": cfg.name, "k": k, "quick": quick,
        "agents": len(samples),
        "latency_ms_batch1_median": b1["median_ms"],
        "latency_ms_batch1_p90": b1["p90_ms"],
        "latency_ms_batch1_min": b1["min_ms"],
        "latency_calls": b1["calls"],
        "latency_ms_batch1_jit_median": b1["jit_median_ms"],
        "latency_note": "latency_ms_batch1_*: Predictor.predict on one agent (padding, the "
                        "jitted model.predict, numpy outputs); _jit_: the jitted call alone",
        "predictor_latency_ms": {str(n): v["median_ms"] for n, v in scene.items()},
        "predictor_latency": {str(n): v for n, v in scene.items()},
        "first_call_seconds": {"cold": fc["cold"]["seconds"], "warm": fc["warm"]["seconds"]},
        "first_call": fc,
        "compile_cache_dir": jax.config.jax_compilation_cache_dir,
        "testset_seconds": ts["seconds"],
        "agents_per_second": aps,
        "eval_batch_size": ts["batch_size"],
        "compile_seconds": {"predict_batch1": b1["compile_s"],
                            "predict_eval_batch_first_call": ts["first_batch_and_host_seconds"],
                            **st_comp, **tr_comp},
        "stages": st,
        "train_samples_per_second": {n: v["samples_per_second"] for n, v in tr.items()},
        "train": tr,
        "retrieval": rt,
        "retrieval_setup": {"queries": RETRIEVAL_QUERIES, "dim": d, "k": rk,
                            "peak_mb_method": "growth of the peak RSS (/proc/self/status VmHWM, "
                            "else ru_maxrss; see peak_source) over the JAX start-up baseline in a "
                            "fresh subprocess per bank size, covering compilation, the random "
                            "bank and queries (bank_mb) and the calls; compiled_memory is XLA's "
                            "memory_analysis of the same executable (temp = working buffers)"},
        "flops_per_agent": flops,
        "flops_note": "XLA cost_analysis of the compiled batch-1 model.predict; loop bodies "
                      "(lax.scan / fori_loop: retrieval chunks, k-means iterations) are counted "
                      "once by XLA, so this is a lower bound",
        "peak_flops": pk["peak_flops"],
        "peak_flops_setup": pk,
        "flops_fraction": (flops * aps / pk["peak_flops"]) if flops else None,
        "predict_memory_batch1": b1["memory"],
        "machine": machine_info(),
        "checkpoint_meta": {k_: meta.get(k_) for k_ in ("step", "versions", "data") if k_ in meta},
        "total_seconds": None,
    }
    png = str(Path(args.json).with_suffix("")) + "_latency.png"
    plot_scene_sizes(scene, png, f"{args.dataset} {args.split}, K = {k}, {cfg.name}")
    record["predictor_latency_png"] = png
    record["total_seconds"] = time.perf_counter() - t_start
    evaluation.write_json(args.json, record)
    log(f"wrote {args.json} ({record['total_seconds']:.1f} s)")
    return record


if __name__ == "__main__":
    main()
