"""Which model to ship, on validation only: candidates (a checkpoint, optionally with inference
overrides) evaluated at K = 20 under several evaluation keys, mean and spread per candidate.

    python experiments/choose_model.py --dataset univ --data-root ../shared/data \
        --candidate short=checkpoints/univ --candidate long=runs/univ_long \
        --candidate long_int8=runs/univ_long_int8 --out results/schedule/univ_choice.json
    # overrides: --candidate "short_r8=checkpoints/sdd@intent.selection_restarts=8"

The rule used for the shipped checkpoints (issue 15): among the candidates whose model directory
fits --max-mb (issue 13: 10 MB), the one with the lowest mean validation minFDE_20 replaces the
shipped one if it is lower by more than 1 %, or whatever its score if the shipped one is over
the size limit; the test split is never read here. `--reuse` takes the evaluations of
candidates already in --out (same checkpoint, overrides, keys and model size) instead of
repeating them, e.g. to add a candidate.
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from dpiu_jax import config as config_lib  # noqa: E402
from dpiu_jax.data import load_split  # noqa: E402
from dpiu_jax.evaluation import evaluate_model  # noqa: E402
from dpiu_jax.models import load_checkpoint  # noqa: E402
from dpiu_jax.model_files import size_mb  # noqa: E402

METRICS = ("minADE_20", "minFDE_20", "ADE_at_minFDE_20")


def parse_candidate(text: str):
    """'name=path[@key=value,key=value]' -> (name, path, overrides)."""
    name, _, rest = text.partition("=")
    path, _, sets = rest.partition("@")
    overrides = config_lib.parse_overrides(filter(None, sets.split(",")))
    if not name or not path:
        raise SystemExit(f"--candidate {text!r}: expected name=path[@key=value,...]")
    return name, path, overrides


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dataset", required=True)
    ap.add_argument("--data-root", default="../shared/data")
    ap.add_argument("--candidate", action="append", required=True)
    ap.add_argument("--seeds", default="1234,1,2,3", help="evaluation keys (1234 = the shipped eval_seed)")
    ap.add_argument("--shipped", default="short", help="the candidate that is shipped now")
    ap.add_argument("--max-mb", type=float, default=10.0, help="size limit of a shipped model directory")
    ap.add_argument("--out", required=True)
    ap.add_argument("--reuse", action="store_true", help="reuse matching evaluations in --out")
    args = ap.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    old = (json.loads(Path(args.out).read_text())
           if args.reuse and Path(args.out).exists() else {"candidates": {}})
    rec = {"dataset": args.dataset, "split": "val", "seeds": seeds, "shipped": args.shipped,
           "rule": f"among candidates of at most {args.max_mb} MB, the lowest mean minFDE_20 replaces "
                   "the shipped candidate if lower by more than 1 %, or whatever its score if the "
                   f"shipped one is over {args.max_mb} MB",
           "candidates": {}}
    samples = None
    for text in args.candidate:
        name, path, overrides = parse_candidate(text)
        mb = size_mb(path)
        prev = old["candidates"].get(name)
        if (prev and old.get("seeds") == seeds and old.get("dataset") == args.dataset and
                (prev["checkpoint"], prev["overrides"], prev["mb"]) == (path, overrides, mb)):
            rec["candidates"][name] = prev
            print(name, f"{mb:.1f} MB (reused from {args.out})", flush=True)
            rec["agents"] = old.get("agents")
            continue
        cfg, params, banks, _ = load_checkpoint(path)
        if overrides:
            cfg = config_lib.replace(cfg, **overrides)
        if cfg.data.dataset != args.dataset:
            raise SystemExit(f"{path} was trained on {cfg.data.dataset}, not {args.dataset}")
        samples = samples or load_split(args.dataset, "val", args.data_root, cfg.data)
        runs = [evaluate_model(cfg, params, banks, samples, [20], s)[0] for s in seeds]
        mean = {m: statistics.mean(r[m] for r in runs) for m in METRICS}
        std = {m: statistics.pstdev(r[m] for r in runs) for m in METRICS}
        rec["candidates"][name] = {"checkpoint": path, "overrides": overrides, "mb": mb, "mean": mean,
                                   "std": std, "runs": [{m: r[m] for m in METRICS} for r in runs]}
        print(name, f"{mb:.1f} MB", {m: f"{mean[m]:.4f} ± {std[m]:.4f}" for m in METRICS}, flush=True)
    if samples is not None:
        rec["agents"] = len(samples)
    c = rec["candidates"]
    fits = [n for n in c if c[n]["mb"] <= args.max_mb] or list(c)
    best = min(fits, key=lambda n: c[n]["mean"]["minFDE_20"])
    ship = c.get(args.shipped)
    gain = 1 - c[best]["mean"]["minFDE_20"] / ship["mean"]["minFDE_20"] if ship else None
    too_big = ship is not None and ship["mb"] > args.max_mb
    rec["choice"] = best if ship is None or gain > 0.01 or too_big else args.shipped
    rec["best_gain_over_shipped"] = gain
    print("choice:", rec["choice"], f"(best {best}, {100 * abs(gain):.2f} % "
          f"{'below' if gain >= 0 else 'above'} {args.shipped}"
          + (f", which is over {args.max_mb} MB)" if too_big else ")") if ship else "")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(rec, indent=2) + "\n")


if __name__ == "__main__":
    main()
