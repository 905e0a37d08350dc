"""Training throughput of two code versions, back to back.

    python benchmarks/train_speed.py --old /tmp/old --new . --json results/train_speed/sdd.json

`--old` / `--new` are checkouts (e.g. `git worktree add /tmp/old <rev>`). Each is measured in
its own fresh process with its own `bench.bench_train` (benchmarks/bench.py; older code: dpiu_jax/bench.py) (the stage steps as its trainer
calls them, real SDD training batches, the shipped SDD autoencoders and training-size banks built
from them), alternating old / new `--repeats` times; the record keeps every run and the median.
The new code runs with the dataset config's training settings (encoder flags, batch sizes), the
old one with the settings its shipped checkpoint was trained with. Run it with nothing else on
the machine.
"""
from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
from pathlib import Path

WORKER = r'''
import json, sys
sys.path.insert(0, sys.argv[1])
try:
    from dpiu_jax import bench                      # older code: the harness inside the package
except ImportError:
    sys.path.insert(0, sys.argv[1] + "/benchmarks")
    import bench
from dpiu_jax import evaluation
try:                                   # where the loader lives (older checkouts: evaluation)
    from dpiu_jax.models import load_checkpoint
except ImportError:
    from dpiu_jax.evaluation import load_checkpoint
from dpiu_jax.data import load_split
from dpiu_jax.train import loop
cfg, params, _, _ = load_checkpoint(sys.argv[2])
if hasattr(bench, "training_config"):               # newer code: the dataset config's settings
    cfg = bench.training_config(cfg, cfg.data.dataset)
train = load_split(cfg.data.dataset, "train", sys.argv[3], cfg.data)
banks, _ = loop.build_banks(cfg, params["ae"], loop.concatenate([train, train.reversed()]))
res, _ = bench.bench_train(cfg, params, banks, train, int(sys.argv[4]))
print("RESULT " + json.dumps(res))
'''


def run(repo: str, checkpoint: str, data_root: str, steps: int) -> dict:
    out = subprocess.run([sys.executable, "-c", WORKER, str(Path(repo).resolve()),
                          str(Path(checkpoint).resolve()), str(Path(data_root).resolve()), str(steps)],
                         capture_output=True, text=True, cwd=repo)
    line = [x for x in out.stdout.splitlines() if x.startswith("RESULT ")]
    if out.returncode or not line:
        raise SystemExit(f"{repo}: measurement failed\n{out.stderr[-3000:]}")
    return json.loads(line[0][7:])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--old", required=True)
    ap.add_argument("--new", default=".")
    ap.add_argument("--checkpoint", default="checkpoints/sdd")
    ap.add_argument("--data-root", default="../shared/data")
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", required=True)
    args = ap.parse_args(argv)
    runs = {"old": [], "new": []}
    for i in range(args.repeats):
        for name in ("old", "new"):
            r = run(getattr(args, name), args.checkpoint, args.data_root, args.steps)
            runs[name].append(r)
            print(name, i, {k: round(v["samples_per_second"]) for k, v in r.items()}, flush=True)
    med = {n: {k: statistics.median(r[k]["samples_per_second"] for r in rs) for k in rs[0]}
           for n, rs in runs.items()}
    speedup = {k: med["new"][k] / med["old"][k] for k in med["old"] if k in med["new"]}
    rec = {"median_samples_per_second": med, "speedup": speedup, "runs": runs,
           "old": args.old, "new": args.new, "steps": args.steps, "checkpoint": args.checkpoint}
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(rec, indent=2) + "\n")
    print("median samples/s:", json.dumps(med), "speedup:", {k: f"{v:.2f}x" for k, v in speedup.items()})


if __name__ == "__main__":
    main()
