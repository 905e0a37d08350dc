"""Re-export a trained model with other settings that need no retraining: the memory banks of
other `memory.export_*` settings (`MemoryConfig.export_augment`, `export_capacity`) and the
inference settings `intent.*` (eq. 12-21), and the storage format of the banks
(`memory.store_dtype`, e.g. 'int8'), and the trajectories' kinematic weight
(`model.kinematic_weight`). The networks are copied unchanged; where the
memory settings change, the banks are rebuilt from the training samples by
`train.loop.export_banks`, the function `Trainer.export` uses, otherwise they are copied too.

  python scripts/export_banks.py --checkpoint checkpoints/zara1 --data-root ../shared/data \\
      --set "memory.export_augment=('reverse',)" --set memory.export_capacity=65536 \\
      --out runs/zara1_export          # writes runs/zara1_export/model
  python scripts/export_banks.py --checkpoint runs/sdd --dataset sdd --out runs/sdd_export
                                       # the memory.export_* and intent settings of configs/sdd.py
  python scripts/export_banks.py --checkpoint checkpoints/zara1 --in-place \\
      --set "intent.selection='facility'" --set intent.temperature=2.0   # metadata only
"""
# settings of inference alone, which --in-place writes into the metadata
INFERENCE = ("intent.", "model.kinematic_weight")
import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--data-root")
    ap.add_argument("--set", action="append", default=[],
                    metavar="memory.export_*|memory.store_dtype|intent.*|model.kinematic_weight=VALUE")
    ap.add_argument("--dataset", help="take the memory.export_* and intent settings from "
                                      "configs/<dataset>.py")
    ap.add_argument("--out", help="workdir to write <out>/model into (must not hold one)")
    ap.add_argument("--in-place", action="store_true",
                    help="only intent.* and model.kinematic_weight: rewrite the checkpoint's "
                         "metadata, arrays untouched")
    args = ap.parse_args()
    from dpiu_jax.cli import clear_errors
    from dpiu_jax import models
    with clear_errors():
        import numpy as np

        from dpiu_jax import checkpoint, model
        from dpiu_jax import config as config_lib
        from dpiu_jax.train import loop

        overrides = config_lib.parse_overrides(args.set)
        for k in overrides:
            if not k.startswith(("memory.export_", "memory.store_dtype") + INFERENCE):
                raise ValueError(f"--set {k}: only memory.export_*, memory.store_dtype, intent.* "
                                 "and model.kinematic_weight can change without retraining")
        if args.dataset:
            from dpiu_jax import configs
            ref = configs.load(args.dataset)
            overrides.update({"memory.export_augment": ref.memory.export_augment,
                              "memory.export_capacity": ref.memory.export_capacity,
                              "memory.store_dtype": ref.memory.store_dtype,
                              "intent": ref.intent,
                              "model.kinematic_weight": ref.model.kinematic_weight})
        if args.in_place:
            if any(not k.startswith(INFERENCE) for k in overrides) or args.dataset:
                raise ValueError("--in-place changes intent.* and model.kinematic_weight only "
                                 "(given with --set)")
            meta = checkpoint.read_model_meta(args.checkpoint)
            cfg = config_lib.replace(config_lib.from_dict(meta["config"]), **overrides)
            meta = dict(meta, config=config_lib.to_dict(cfg))
            meta.pop(checkpoint.CHECKSUMS, None)
            checkpoint.rewrite_model_meta(args.checkpoint, meta)
            print(f"[export] {args.checkpoint}: inference settings rewritten in place: "
                  + ", ".join(sorted(overrides)))
            return 0
        if not args.out:
            raise ValueError("--out is required (or --in-place for inference settings)")
        if checkpoint.model_dir_for_write(args.out).exists():
            raise FileExistsError(f"{checkpoint.model_dir_for_write(args.out)} exists; "
                                  "choose a new --out")
        old, params, banks, meta = models.load_checkpoint(args.checkpoint)
        cfg = config_lib.replace(old, **overrides)
        export = lambda m: (m.export_augment, m.export_capacity)
        if export(cfg.memory) == export(old.memory):
            new_banks, msgs = banks, []
        else:   # rebuilt from the training samples (an augmented bank cannot be un-augmented)
            train, _ = loop.load_training_data(cfg, args.data_root)
            new_banks, msgs = loop.export_banks(cfg, params["ae"], train,
                                                None if old.memory.export_augment else banks)
        for r, bank in enumerate(new_banks):
            if int(np.asarray(bank.valid).sum()) < cfg.intent.prefilter[r]:
                raise ValueError(f"scale {r}: the bank holds fewer items than the prefilter")
        # load_checkpoint trimmed the padding; a model checkpoint holds banks of the full size
        from dpiu_jax import memory
        full = model.empty_banks(cfg, exported=True)
        new_banks = tuple(memory.pad(b, f.valid.shape[0]) for b, f in zip(new_banks, full))
        meta = dict(meta, config=config_lib.to_dict(cfg),
                    exported_from=str(args.checkpoint), export_banks=msgs)
        checkpoint.save_model(args.out, params, new_banks, meta, cfg.memory.store_dtype)
        before = config_lib.to_dict(old.intent)
        changed = sorted(k for k, v in config_lib.to_dict(cfg.intent).items() if before[k] != v)
        print(f"[export] {checkpoint.model_dir_for_write(args.out)}: "
              + (", ".join(msgs) or "banks unchanged") + "; intent settings changed: "
              + (", ".join(changed) or "none"))


if __name__ == "__main__":
    sys.exit(main())
