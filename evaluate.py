"""Evaluate a trained DPIU model or a baseline on a dataset split.

  python evaluate.py --k 20                                   # the latest run in runs/synthetic
  python evaluate.py --dataset sdd --data-root ../shared/data --checkpoint checkpoints/sdd --k 20
  python evaluate.py --dataset eth --data-root ../shared/data --baseline constant-velocity --k 1
"""
import argparse
import sys
from pathlib import Path

from dpiu_jax.cli import clear_errors


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dataset", choices=["eth", "hotel", "univ", "zara1", "zara2", "sdd", "apolloscape", "synthetic"])
    ap.add_argument("--data-root", help="folder with eth_ucy/, sdd/, apolloscape/ (default $DPIU_DATA or ./data)")
    ap.add_argument("--split", default="test", choices=["train", "val", "test"])
    ap.add_argument("--k", type=int, nargs="+", default=[20], help="one or more K")
    ap.add_argument("--checkpoint", help="model dir or training workdir (default runs/<dataset>)")
    ap.add_argument("--baseline", choices=["constant-velocity"])
    ap.add_argument("--json", help="write the results here")
    ap.add_argument("--plot", type=int, default=0, metavar="N", help="write PNGs of N scenes")
    ap.add_argument("--plot-dir", default="results/plots")
    ap.add_argument("--seed", type=int, help="evaluation key (default: the config's eval_seed)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override an inference setting, e.g. --set intent.use_prior=False")
    args = ap.parse_args()
    with clear_errors():
        import ast

        from dpiu_jax import config as config_lib
        from dpiu_jax import evaluation
        from dpiu_jax.config import DataConfig
        from dpiu_jax.data import UNITS, load_split

        record = {}
        if args.baseline:
            dataset = args.dataset or "synthetic"
            t = (6, 6) if dataset == "apolloscape" else (8, 12)
            samples = load_split(dataset, args.split, args.data_root,
                                 DataConfig(dataset=dataset, t_obs=t[0], t_pred=t[1]))
            result = evaluation.evaluate_baseline(args.baseline, samples, args.k, t[1])
            record["model"] = args.baseline
        else:
            ckpt = args.checkpoint or f"runs/{args.dataset or 'synthetic'}"
            if not Path(ckpt).exists():
                raise FileNotFoundError(
                    f"no trained model at {ckpt}. Train one with `python train.py"
                    f"{' --dataset ' + args.dataset if args.dataset else ''}` or pass "
                    "--checkpoint checkpoints/<dataset> (shipped models)")
            cfg, params, banks, meta = evaluation.load_checkpoint(ckpt)
            overrides = {}
            for kv in args.set:
                k, _, v = kv.partition("=")
                overrides[k] = ast.literal_eval(v)
            if overrides:
                cfg = config_lib.replace(cfg, **overrides)
            dataset = cfg.data.dataset
            if args.dataset and args.dataset != dataset:
                raise ValueError(f"{ckpt} was trained on {dataset}, not {args.dataset}")
            samples = load_split(dataset, args.split, args.data_root, cfg.data)
            result, preds = evaluation.evaluate_model(cfg, params, banks, samples, args.k, args.seed)
            record.update(model="dpiu", checkpoint=str(ckpt), overrides=args.set,
                          eval_seed=cfg.train.eval_seed if args.seed is None else args.seed,
                          trained_seconds=meta.get("seconds"))
            if args.plot:
                from dpiu_jax import viz
                paths = viz.save_scenes(args.plot_dir, samples, preds[max(args.k)], args.plot,
                                        f"{dataset}_{args.split}")
                record["plots"] = paths
        units = UNITS[dataset]
        record = dict(dataset=dataset, split=args.split, n=len(samples), units=units, ks=args.k,
                      **record, **result)
        print(evaluation.format_line(dataset, args.split, len(samples), units, args.k, result))
        if args.json:
            evaluation.write_json(args.json, record)


if __name__ == "__main__":
    sys.exit(main())
