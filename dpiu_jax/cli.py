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
                         "stages after its own: the chain runs and \"joint\" (set "
                         "train.chain, train.joint_epochs), or from an earlier stage "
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
    add_tracks_arguments(ap)                                # own tracks (docs/own-data.md)
    args = ap.parse_args(argv)
    with clear_errors():
        compile_cache.enable()
        from dpiu_jax.train import parallel
        # before any other JAX operation
        parallel.initialize_distributed(args.coordinator, args.num_processes, args.process_id)

        from dpiu_jax import config as config_lib
        from dpiu_jax.train.loop import train_and_evaluate

        if args.data and not (args.config or args.init_from):   # own tracks: a named base
            from dpiu_jax.data.tracks import BASE_CONFIG
            args.config = args.dataset or BASE_CONFIG[args.units or "m"]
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
        if args.data:                 # own tracks: the config reads them; check them first
            cfg, args.data_root = own_tracks_config(cfg, args, rename=True, check=True), args.data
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
    ap.add_argument("--seeds", type=int, nargs="+", metavar="N",
                    help="evaluate under each of these keys (two or more, distinct; not with "
                         "--seed or --baseline), e.g. --seeds 0 1 2 3 4. Per K and metric M "
                         "(minADE_K, minFDE_K, ADE_at_minFDE_K, oracle_intentions_K) the JSON "
                         "holds M = the mean over the keys, M_std = the sample standard "
                         "deviation (ddof=1, std_ddof), M_per_key = the value under each key "
                         "in the order of eval_seeds (the list replaces eval_seed); seconds is "
                         "summed over the keys, seconds_per_key per key; the calibration "
                         "(nll_*, oracle_candidates, candidates) uses no key and is computed "
                         "once; --plot shows the first key's predictions. Without --seeds: one "
                         "key, M and eval_seed as always")
    ap.add_argument("--no-calibration", action="store_true",
                    help="skip the inclination's calibration (nll_inclination / nll_uniform, "
                         "fitted on the val split)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override an inference setting, e.g. --set intent.use_prior=False")
    add_tracks_arguments(ap)                                # own tracks (docs/own-data.md)
    args = ap.parse_args(argv)
    if args.data and args.baseline:
        ap.error("--data evaluates a model on your own tracks (--checkpoint), not a --baseline")
    with clear_errors():
        compile_cache.enable()

        from dpiu_jax import config as config_lib
        from dpiu_jax import evaluation
        from dpiu_jax.config import DataConfig
        from dpiu_jax.data import UNITS, load_split
        from dpiu_jax.predictor import load_prepared

        record = {}
        if args.seeds and (args.seed is not None or args.baseline):
            raise ValueError("--seeds evaluates a model under several keys: not with --seed "
                             "or --baseline")
        if args.seeds and (len(args.seeds) < 2 or len(set(args.seeds)) != len(args.seeds)):
            raise ValueError(f"--seeds {' '.join(map(str, args.seeds))}: give two or more "
                             "distinct keys (one key: --seed N)")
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
            if args.data:             # own tracks, with the model's time step and units
                cfg, args.data_root = own_tracks_config(cfg, args), args.data
            dataset = cfg.data.dataset
            if args.dataset and args.dataset != dataset:
                raise ValueError(f"{ckpt} was trained on {dataset}, not {args.dataset}")
            samples = load_split(dataset, args.split, args.data_root, cfg.data)
            if args.seeds:
                result, preds = evaluation.evaluate_keys(cfg, params, banks, samples, args.k,
                                                         args.seeds)
                keys = dict(eval_seeds=args.seeds, std_ddof=evaluation.STD_DDOF)
            else:
                result, preds = evaluation.evaluate_model(cfg, params, banks, samples, args.k,
                                                          args.seed)
                keys = dict(eval_seed=cfg.train.eval_seed if args.seed is None else args.seed)
            if not args.no_calibration:
                val = samples if args.split == "val" else load_split(dataset, "val", args.data_root, cfg.data)
                result.update(evaluation.calibration_record(cfg, params, banks, samples, val))
            record.update(model="dpiu", checkpoint=str(ckpt), overrides=args.set, **keys,
                          trained_seconds=meta.get("seconds"))
            if args.plot:
                from dpiu_jax import viz
                paths = viz.save_scenes(args.plot_dir, samples, preds[max(args.k)], args.plot,
                                        f"{dataset}_{args.split}")
                record["plots"] = paths
        if args.data:                                       # own tracks: what was read
            from dpiu_jax.data.tracks import folder_summary
            print(f"[tracks] {args.data} {folder_summary(samples)}")
            record["tracks"] = dict(folder=str(args.data), **samples.identity["tracks"])
        units = UNITS[dataset]
        record = dict(dataset=dataset, split=args.split, n=len(samples), units=units, ks=args.k,
                      **record, **result)
        print(evaluation.format_line(dataset, args.split, len(samples), units, args.k, result,
                                     record.get("eval_seeds")))
        if args.json:
            evaluation.write_json(args.json, record)


# ----------------------------------------------------------------------------- own tracks
# (docs/own-data.md) `--data/--fps/--units/--px-per-m` of train and evaluate, and dpiu-predict.

def add_tracks_arguments(ap: argparse.ArgumentParser) -> None:
    """The own-tracks options of train.py and evaluate.py."""
    g = ap.add_argument_group("your own tracks (docs/own-data.md)")
    g.add_argument("--data", metavar="DIR",
                   help="a folder of your own track files, DIR/{train,val,test}/*.csv|*.txt "
                        "(columns frame, id, x, y), instead of a benchmark; the config "
                        "derives from --config (default: eth for --units m, sdd for px) or "
                        "the --init-from / --checkpoint model")
    g.add_argument("--fps", type=float, help="the files' frames per second (time = frame / fps)")
    g.add_argument("--units", choices=["m", "px"],
                   help="what the files' x, y are in (default m, or the model's own tracks')")
    g.add_argument("--px-per-m", type=float, metavar="S",
                   help="pixels per meter, for pixel files and a meter model (or the reverse)")


def own_tracks_config(cfg, args, rename: bool = False, check: bool = False):
    """cfg reading the tracks of `args.data` (`data.tracks.with_tracks`); check: read the
    train and val splits now and say what they hold (bad files fail before any output)."""
    from dpiu_jax.data import load_split, tracks
    cfg = tracks.with_tracks(cfg, args.data, args.fps, args.units, args.px_per_m, rename=rename)
    if check:
        for split in ("train", "val"):
            s = load_split(cfg.data.dataset, split, args.data, cfg.data)
            print(f"[tracks] {args.data} {tracks.folder_summary(s)}", flush=True)
    return cfg


PREDICT_DOC = """Forecast every agent of your own scene (docs/own-data.md).

  dpiu-predict --checkpoint eth --tracks scene.csv --fps 25 --out forecasts.csv --plot scene.png

The tracks (columns frame, id, x, y; a header in any order, or that order without one) are
resampled to the model's time step; every agent with a full observed window ending at --at
(default: the file's last frame) is forecast, its neighbours chosen as in training. The CSV
holds one row per (id, k, step): id, k (0 = most probable), step, frame, time (s), x, y (the
file's units), prob.
"""


def _write_atomic(path, data: bytes) -> None:
    """Write `data` to a temporary file beside `path`, then rename it over `path`."""
    from pathlib import Path
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        tmp.write_bytes(data)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def predict_main(argv=None):
    ap = argparse.ArgumentParser(prog="dpiu-predict", description=PREDICT_DOC,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", required=True,
                    help="a shipped model's name (eth, hotel, univ, zara1, zara2, sdd, "
                         "apolloscape), a model dir or a training workdir")
    ap.add_argument("--tracks", required=True, metavar="FILE",
                    help="the scene: CSV or whitespace text with columns frame, id, x, y")
    ap.add_argument("--fps", type=float, required=True, help="the file's frames per second")
    ap.add_argument("--units", choices=["m", "px"], default="m",
                    help="what the file's x, y are in (default m)")
    ap.add_argument("--px-per-m", type=float, metavar="S",
                    help="pixels per meter, for a pixel file and a meter model (or the reverse)")
    ap.add_argument("--out", required=True, metavar="CSV", help="where the forecasts go")
    ap.add_argument("--at", type=float, metavar="FRAME",
                    help="the frame the observed windows end at (default: the file's last)")
    ap.add_argument("--k", type=int, default=20, help="futures per agent (default 20)")
    ap.add_argument("--seed", type=int, help="the random key (default: the model's eval_seed)")
    ap.add_argument("--plot", metavar="PNG", help="also draw the tracks and the forecasts here")
    args = ap.parse_args(argv)
    with clear_errors():
        from dpiu_jax.data import STEP_SECONDS, tracks
        scene = tracks.read_tracks(args.tracks, args.fps, args.units, args.px_per_m)
        import jax

        from dpiu_jax.predictor import Predictor
        p = Predictor.load(args.checkpoint)
        key = None if args.seed is None else jax.random.key(args.seed)
        forecast = p.predict_tracks(scene, args.at, k=args.k, key=key)
        table = forecast.to_csv().encode()
        png = None
        if args.plot:                    # drawn before anything is written
            import io

            from dpiu_jax import viz
            fig = viz.plot_forecast(scene, forecast)
            buf = io.BytesIO()
            fig.savefig(buf, format="png")
            viz.plt.close(fig)
            png = buf.getvalue()
        _write_atomic(args.out, table)
        if png is not None:
            _write_atomic(args.plot, png)
        d = p.cfg.data
        print(f"{len(forecast)} agents forecast at frame {forecast.at:g} of {args.tracks}: "
              f"{args.k} futures of {d.t_pred} steps of {STEP_SECONDS[d.dataset]:g} s "
              f"(to frame {forecast.frames[-1]:g}) -> {args.out}"
              + (f", {args.plot}" if args.plot else ""))
        if forecast.waiting:
            print(f"not forecast: {len(forecast.waiting)} ids at frame {forecast.at:g} without "
                  f"a full {d.t_obs}-step past")
        if forecast.too_short:
            print(f"{forecast.too_short} track pieces shorter than {d.t_obs} steps "
                  f"({d.t_obs * STEP_SECONDS[d.dataset]:g} s) were left out")
