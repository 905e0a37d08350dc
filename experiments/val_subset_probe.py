"""How far the trainer's validation agrees with evaluate.py's, on one model or several.

The trainer selects every stage's best epoch on an evenly spaced subset of at most
`train.val_max` validation agents, with float32 banks built in memory; evaluate.py scores
the whole validation split with the banks as the checkpoint stores them (float16). For each
--checkpoint this evaluates K = 20 on the four combinations (whole split or subset, stored or
float32 banks rebuilt from the model's own autoencoders), one JSON line each.

    python experiments/val_subset_probe.py --data-root ../shared/data \\
        --checkpoint checkpoints/zara1 runs/chain/zara1_joint_paper --out results/chain/zara1_subset_probe.jsonl
"""
import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", nargs="+", required=True)
    ap.add_argument("--data-root")
    ap.add_argument("--out", required=True)
    args = ap.parse_args()

    from dpiu_jax import evaluation
    from dpiu_jax import models
    from dpiu_jax.data import load_split
    from dpiu_jax.train import loop

    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    with open(args.out, "w", buffering=1) as out:
        for ck in args.checkpoint:
            cfg, params, stored, _ = models.load_checkpoint(ck)
            train, subset = loop.load_training_data(cfg, args.data_root)
            full = load_split(cfg.data.dataset, "val", args.data_root, cfg.data)
            rebuilt, _ = loop.export_banks(cfg, params["ae"], train, None)
            for bank_name, banks in (("stored", stored), ("float32", rebuilt)):
                ready = evaluation.ready_banks(params, banks, cfg)
                for split_name, samples in (("whole", full), ("subset", subset)):
                    res, _ = evaluation.evaluate_model(cfg, params, ready, samples, [20])
                    line = json.dumps(dict(checkpoint=ck, dataset=cfg.data.dataset, banks=bank_name,
                                           split=split_name, n=len(samples),
                                           **{k: res[k] for k in ("minADE_20", "minFDE_20")}))
                    print(line, flush=True)
                    out.write(line + "\n")


if __name__ == "__main__":
    main()
