"""The command lines: `dpiu-train` / `python train.py`, `dpiu-evaluate` / `python evaluate.py`,
and the error reporting they share."""
from __future__ import annotations

import argparse
import os
import sys
from contextlib import contextmanager

from dpiu_jax import compile_cache
from dpiu_jax.data import DataError
from dpiu_jax.checkpoint import CheckpointError


@contextmanager
def clear_errors():
    """Turn expected failures (bad data, bad checkpoint, bad config) into one message and exit 2.
    Also quiets orbax's absl progress warnings, which a user cannot act on."""
    import logging
    logging.getLogger("absl").setLevel(logging.ERROR)
    try:
        yield
    except (DataError, CheckpointError, FileNotFoundError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        # os._exit: the error is said; orbax's and tensorstore's threads, torn down by a normal
        # exit, would print tracebacks under it ("Event loop is closed")
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(2)
    except KeyboardInterrupt:
        print("interrupted; run the same command again to resume from the last checkpoint",
              file=sys.stderr)
        sys.exit(130)


def load_config(name_or_path: str):
    """A dataset config by name (`configs/<name>.py`, the package `dpiu_jax.configs`) or path."""
    from dpiu_jax import configs
    return configs.load(name_or_path)


TRAIN_DOC = """Train DPIU: `python train.py --dataset sdd --data-root ../shared/data`.

With no arguments it trains the built-in synthetic default into runs/synthetic.
Re-running the same command resumes from the last checkpoint.
"""

EVALUATE_DOC = """Evaluate a trained DPIU model or a baseline on a dataset split.

  python evaluate.py --k 20                                   # the latest run in runs/synthetic
  python evaluate.py --dataset sdd --data-root ../shared/data --checkpoint checkpoints/sdd --k 20
  python evaluate.py --dataset eth --data-root ../shared/data --baseline constant-velocity --k 1
"""


def train_main(argv=None):
    ap = argparse.ArgumentParser(prog="dpiu-train", description=TRAIN_DOC, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dataset",
                    help="eth, hotel, univ, zara1, zara2, sdd, apolloscape, synthetic (default "
                         "synthetic, or the --init-from model's)")
    ap.add_argument("--config", help="config file (default configs/<dataset>.py)")
    ap.add_argument("--workdir", help="default runs/<dataset>")
    ap.add_argument("--data-root", help="folder with eth_ucy/, sdd/, apolloscape/ (default $DPIU_DATA or ./data)")
    ap.add_argument("--stage", choices=["ae", "bank", "addr_warm", "addr", "gan", "chain", "joint"],
                    help="run only this stage (the earlier ones must be done)")
    ap.add_argument("--init-from", metavar="MODEL",
                    help="start from a trained model (a name such as zara1, a model dir or a "
                         "workdir), with its config unless --config is given, and run the "
                         "stages after its own: \"chain\" and \"joint\" (set "
                         "train.chain_epochs, train.joint_epochs), or from an earlier stage "
                         "on (train.init_stage)")
    ap.add_argument("--seed", type=int, help="override train.seed")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a config field, e.g. --set train.ae_epochs=5 (repeatable)")
    ap.add_argument("--no-progress", action="store_true", help="no progress bars")
    ap.add_argument("--tensorboard", action="store_true",
                    help="also write TensorBoard scalars to <workdir>/tensorboard (extra 'tensorboard')")
    ap.add_argument("--devices", type=int, default=1,
                    help="data-parallel over this many devices (default 1; with several "
                         "processes: all global devices)")
    ap.add_argument("--coordinator", metavar="HOST:PORT",
                    help="multi-process training: address of process 0 (jax.distributed)")
    ap.add_argument("--num-processes", type=int, help="multi-process training: process count")
    ap.add_argument("--process-id", type=int, help="multi-process training: this process's id")
    args = ap.parse_args(argv)
    with clear_errors():
        compile_cache.enable()
        from dpiu_jax.train import parallel
        # before any other JAX operation
        parallel.initialize_distributed(args.coordinator, args.num_processes, args.process_id)

        from dpiu_jax import config as config_lib
        from dpiu_jax.train.loop import train_and_evaluate

        if args.init_from and not args.config:
            from dpiu_jax import checkpoint, models
            cfg = config_lib.from_dict(checkpoint.read_model_meta(models.resolve(args.init_from))["config"])
            # where the model's own run started says nothing about where this one starts
            cfg = config_lib.replace(cfg, **{"train.init_stage": "chain"})
            if args.dataset and args.dataset != cfg.data.dataset:
                raise ValueError(f"--init-from {args.init_from} is a {cfg.data.dataset} model, "
                                 f"not {args.dataset}")
        else:
            args.dataset = args.dataset or "synthetic"
            cfg = load_config(args.config or args.dataset)
            if cfg.data.dataset != args.dataset and args.config is None:
                raise ValueError(f"config for {args.dataset} names dataset {cfg.data.dataset}")
        overrides = config_lib.parse_overrides(args.set)
        if args.seed is not None:
            overrides["train.seed"] = args.seed
        if overrides:
            cfg = config_lib.replace(cfg, **overrides)
        workdir = args.workdir or f"runs/{cfg.name}"
        import jax
        n_dev = jax.device_count() if jax.process_count() > 1 else args.devices
        mesh = parallel.make_mesh(n_dev) if n_dev > 1 or jax.process_count() > 1 else None
        train_and_evaluate(cfg, workdir, args.data_root, stage=args.stage,
                           progress=not args.no_progress, mesh=mesh, tensorboard=args.tensorboard,
                           init_from=args.init_from)



def evaluate_main(argv=None):
    ap = argparse.ArgumentParser(prog="dpiu-evaluate", description=EVALUATE_DOC, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dataset", choices=["eth", "hotel", "univ", "zara1", "zara2", "sdd", "apolloscape", "synthetic"])
    ap.add_argument("--data-root", help="folder with eth_ucy/, sdd/, apolloscape/ (default $DPIU_DATA or ./data)")
    ap.add_argument("--split", default="test", choices=["train", "val", "test"])
    ap.add_argument("--k", type=int, nargs="+", default=[20], help="one or more K")
    ap.add_argument("--checkpoint", help="a shipped model's name (eth, hotel, univ, zara1, zara2, sdd, "
                    "apolloscape), a model dir or a training workdir (default runs/<dataset>)")
    ap.add_argument("--baseline", choices=["constant-velocity"])
    ap.add_argument("--json", help="write the results here")
    ap.add_argument("--plot", type=int, default=0, metavar="N", help="write PNGs of N scenes")
    ap.add_argument("--plot-dir", default="results/plots")
    ap.add_argument("--seed", type=int, help="evaluation key (default: the config's eval_seed)")
    ap.add_argument("--no-calibration", action="store_true",
                    help="skip the inclination's calibration (nll_inclination / nll_uniform, "
                         "fitted on the val split)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override an inference setting, e.g. --set intent.use_prior=False")
    args = ap.parse_args(argv)
    with clear_errors():
        compile_cache.enable()

        from dpiu_jax import config as config_lib
        from dpiu_jax import evaluation
        from dpiu_jax.config import DataConfig
        from dpiu_jax.data import UNITS, load_split
        from dpiu_jax.predictor import load_prepared

        record = {}
        if args.baseline:
            dataset = args.dataset or "synthetic"
            t = (6, 6) if dataset == "apolloscape" else (8, 12)
            samples = load_split(dataset, args.split, args.data_root,
                                 DataConfig(dataset=dataset, t_obs=t[0], t_pred=t[1]))
            result = evaluation.evaluate_baseline(args.baseline, samples, args.k, t[1])
            record["model"] = args.baseline
        else:
            from dpiu_jax import models
            ckpt = args.checkpoint or f"runs/{args.dataset or 'synthetic'}"
            path = models.resolve(ckpt)            # a shipped name: fetched and verified once
            if not path.exists():
                raise FileNotFoundError(
                    f"no trained model at {ckpt}. Train one with `python train.py"
                    f"{' --dataset ' + args.dataset if args.dataset else ''}` or pass "
                    f"--checkpoint NAME, a shipped model: {', '.join(models.NAMES)}")
            cfg, params, banks, meta = load_prepared(path)
            cfg = config_lib.replace(cfg, **config_lib.parse_overrides(args.set))
            dataset = cfg.data.dataset
            if args.dataset and args.dataset != dataset:
                raise ValueError(f"{ckpt} was trained on {dataset}, not {args.dataset}")
            samples = load_split(dataset, args.split, args.data_root, cfg.data)
            result, preds = evaluation.evaluate_model(cfg, params, banks, samples, args.k, args.seed)
            if not args.no_calibration:
                val = samples if args.split == "val" else load_split(dataset, "val", args.data_root, cfg.data)
                result.update(evaluation.calibration_record(cfg, params, banks, samples, val))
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
