"""Train DPIU: `python train.py --dataset sdd --data-root ../shared/data`.

With no arguments it trains the built-in synthetic default into runs/synthetic.
Re-running the same command resumes from the last checkpoint.
"""
import argparse

from dpiu_jax.cli import clear_errors


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dataset", default="synthetic",
                    help="eth, hotel, univ, zara1, zara2, sdd, apolloscape, synthetic")
    ap.add_argument("--config", help="config file (default configs/<dataset>.py)")
    ap.add_argument("--workdir", help="default runs/<dataset>")
    ap.add_argument("--data-root", help="folder with eth_ucy/, sdd/, apolloscape/ (default $DPIU_DATA or ./data)")
    ap.add_argument("--stage", choices=["ae", "bank", "addr_warm", "addr", "gan"],
                    help="run only this stage (the earlier ones must be done)")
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
    args = ap.parse_args()
    with clear_errors():
        from dpiu_jax.train import parallel
        # before any other JAX operation
        parallel.initialize_distributed(args.coordinator, args.num_processes, args.process_id)
        import ast

        import configs
        from dpiu_jax import config as config_lib
        from dpiu_jax.train.loop import train_and_evaluate

        cfg = configs.load(args.config or args.dataset)
        if cfg.data.dataset != args.dataset and args.config is None:
            raise ValueError(f"config for {args.dataset} names dataset {cfg.data.dataset}")
        overrides = {}
        for kv in args.set:
            k, _, v = kv.partition("=")
            try:
                overrides[k] = ast.literal_eval(v)
            except (ValueError, SyntaxError):
                overrides[k] = v
        if args.seed is not None:
            overrides["train.seed"] = args.seed
        if overrides:
            cfg = config_lib.replace(cfg, **overrides)
        workdir = args.workdir or f"runs/{cfg.name}"
        import jax
        n_dev = jax.device_count() if jax.process_count() > 1 else args.devices
        mesh = parallel.make_mesh(n_dev) if n_dev > 1 or jax.process_count() > 1 else None
        train_and_evaluate(cfg, workdir, args.data_root, stage=args.stage,
                           progress=not args.no_progress, mesh=mesh, tensorboard=args.tensorboard)


if __name__ == "__main__":
    main()
