"""Inference speed of two checkouts, back to back in one process tree: `make bench OLD=DIR`.

    git worktree add /tmp/old <rev>
    python benchmarks/compare.py --old /tmp/old --new . --dataset sdd --data-root ../shared/data \
        --checkpoint checkpoints/sdd --json results/bench_compare.json

Each round runs the test split through `evaluation.predict_split` (K = 20, batches of 512, the
fixed evaluation key) and 50 batch-1 calls, in a fresh process of the old checkout and then
of the new one (their own `dpiu_jax`, their own jit), alternating `--rounds` times so that
both see the same machine drift; the record keeps every run, the medians and the ratios. Both
load `--checkpoint` (the code's speed at equal settings), or with `--own-checkpoints` each its
own `checkpoints/<dataset>` (what each version shipped, its inference settings included).
Run it with nothing else on the machine.
"""
from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
from pathlib import Path

WORKER = r'''
import json, sys, time
sys.path.insert(0, sys.argv[1])
import jax, numpy as np
from dpiu_jax import evaluation
try:                                   # where the loader lives (older checkouts: evaluation)
    from dpiu_jax.models import load_checkpoint
except ImportError:
    from dpiu_jax.evaluation import load_checkpoint
from dpiu_jax.data import load_split
cfg, params, banks, _ = load_checkpoint(sys.argv[2])
samples = load_split(cfg.data.dataset, "test", sys.argv[3], cfg.data)
k = min(20, cfg.intent.num_intentions)
_, seconds = evaluation.predict_split(cfg, params, banks, samples, k)
from dpiu_jax.predictor import Predictor
p = Predictor(cfg, params, banks)
one = (samples.obs[:1], samples.nbr[:1], samples.nbr_mask[:1])
key = jax.random.key(0)
p.predict(*one, k=k, key=key)
ts = []
for _ in range(50):
    t0 = time.perf_counter()
    p.predict(*one, k=k, key=key)
    ts.append(time.perf_counter() - t0)
print("RESULT " + json.dumps({"testset_seconds": seconds, "batch1_ms": 1e3 * float(np.median(ts)),
                              "agents": len(samples)}))
'''


def run(repo: str, checkpoint: str, data_root: str) -> dict:
    out = subprocess.run([sys.executable, "-c", WORKER, str(Path(repo).resolve()),
                          str(Path(checkpoint).resolve()), str(Path(data_root).resolve())],
                         cwd=repo, capture_output=True, text=True, timeout=3600)
    if out.returncode != 0:
        raise SystemExit(f"{repo}: the worker failed:\n{out.stderr[-3000:]}")
    line = next(l for l in out.stdout.splitlines() if l.startswith("RESULT "))
    return json.loads(line[len("RESULT "):])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--old", required=True, help="checkout of the older code")
    ap.add_argument("--new", default=".", help="checkout of the newer code (default .)")
    ap.add_argument("--checkpoint", default="checkpoints/sdd", help="the model both load")
    ap.add_argument("--own-checkpoints", action="store_true",
                    help="each checkout loads its own shipped model, checkpoints/<dataset> (its "
                         "inference settings included), instead of the same --checkpoint")
    ap.add_argument("--dataset", default="sdd")
    ap.add_argument("--data-root", default="../shared/data")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--json", required=True)
    args = ap.parse_args()
    runs = {"old": [], "new": []}
    for r in range(args.rounds):
        for name in ("old", "new"):
            repo = getattr(args, name)
            ckpt = (Path(repo) / "checkpoints" / args.dataset) if args.own_checkpoints else args.checkpoint
            res = run(repo, ckpt, args.data_root)
            runs[name].append(res)
            print(f"round {r + 1} {name}: test split {res['testset_seconds']:.2f} s, "
                  f"batch-1 {res['batch1_ms']:.1f} ms", flush=True)
    med = {n: {m: statistics.median(x[m] for x in rs) for m in ("testset_seconds", "batch1_ms")}
           for n, rs in runs.items()}
    rev = lambda repo: subprocess.run(["git", "-C", repo, "rev-parse", "--short", "HEAD"],
                                      capture_output=True, text=True).stdout.strip()
    record = {"old": str(Path(args.old).resolve()), "new": str(Path(args.new).resolve()),
              "old_rev": rev(args.old), "new_rev": rev(args.new),
              "dataset": args.dataset, "rounds": args.rounds,
              "checkpoint": "each checkout's own" if args.own_checkpoints else args.checkpoint,
              "runs": runs, "median": med,
              "speedup_testset": med["old"]["testset_seconds"] / med["new"]["testset_seconds"],
              "speedup_batch1": med["old"]["batch1_ms"] / med["new"]["batch1_ms"]}
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(record, indent=2) + "\n")
    print(f"test split {record['speedup_testset']:.2f}x, batch-1 {record['speedup_batch1']:.2f}x "
          f"-> {args.json}")


if __name__ == "__main__":
    main()
