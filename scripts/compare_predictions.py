"""Save or compare every test prediction of a checkpoint, to check that a code change is exact.

    python scripts/compare_predictions.py sdd --save /tmp/ref_sdd.npz      # on the old code
    python scripts/compare_predictions.py sdd --compare /tmp/ref_sdd.npz   # on the new code
    python scripts/compare_predictions.py sdd --compare /tmp/ref_sdd.npz --set intent.use_prior=False

Prints the metrics and, with --compare, whether trajectories, intentions and probabilities are
bit-identical (else the largest difference and how many agents differ).
"""
import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from dpiu_jax import config as config_lib  # noqa: E402
from dpiu_jax.data import load_split  # noqa: E402
from dpiu_jax.evaluation import predict_split, scores  # noqa: E402
from dpiu_jax.models import load_checkpoint  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dataset")
    ap.add_argument("--data-root", default="../shared/data")
    ap.add_argument("--save")
    ap.add_argument("--compare")
    ap.add_argument("--cache", help="turn the compilation and program cache on at this folder "
                    "(compile_cache.enable), to check the exported-program path")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override an inference setting, as evaluate.py --set")
    args = ap.parse_args()
    if args.cache:
        from dpiu_jax import compile_cache
        compile_cache.enable(args.cache)
    cfg, params, banks, _ = load_checkpoint(f"checkpoints/{args.dataset}")
    if args.set:
        cfg = config_lib.replace(cfg, **config_lib.parse_overrides(args.set))
    samples = load_split(args.dataset, "test", args.data_root, cfg.data)
    (traj, ints, probs), sec = predict_split(cfg, params, banks, samples, 20)
    print(args.dataset, f"{sec:.2f} s", scores(traj, samples.fut, 20))
    got = {"traj": traj, "ints": ints, "probs": probs}
    if args.save:
        np.savez(args.save, **got)
    if args.compare:
        ref = np.load(args.compare)
        for k, v in got.items():
            diff = np.abs(ref[k] - v).reshape(len(v), -1).max(1)
            print(f"  {k}: " + ("bit-identical" if np.array_equal(ref[k], v) else
                                f"DIFFERENT, max {diff.max():.3g}, {int((diff > 0).sum())} agents, "
                                f"{int((diff > 1e-3).sum())} by more than 1e-3"))


if __name__ == "__main__":
    main()
