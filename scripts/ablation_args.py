"""The train.py arguments of one retrained Table VI row (scripts/retrain_ablation.sh), one per line.

    python scripts/ablation_args.py DATASET VARIANT train|off

`off`: the --set that switches the row's part off at inference. `train`: the row's training,
the dataset's recipe (configs/<dataset>.py, which is the shipped model's) with the part off in
training as at inference:
  no_multiscale  - every stage from scratch on the full window alone (model.windows=(8,):
                   "only the entire history trajectory"; one window, nothing to switch);
  no_inclination - the addresser, cGAN and chain stages again from fresh networks on the
                   shipped autoencoders (train.init_stage='addr_warm') with uniform weights in
                   every validation that picks their best epoch, and no chain run (it trains
                   the inclination, which is off);
  no_dropout     - the same keeping every coarse intention, with the recipe's chain runs.
"""
from __future__ import annotations

import sys

OFF = {"no_multiscale": "intent.use_multiscale", "no_inclination": "intent.use_inclination",
       "no_dropout": "intent.use_dropout"}


def args(dataset: str, variant: str, step: str) -> list[str]:
    if variant not in OFF:
        raise SystemExit(f"unknown variant {variant!r}; one of {', '.join(OFF)}")
    if step == "off":
        return [f"{OFF[variant]}=False"]
    if step != "train":
        raise SystemExit(f"step must be train or off, not {step!r}")
    if variant == "no_multiscale":
        return ["--dataset", dataset, "--set", "model.windows=(8,)"]
    out = ["--dataset", dataset, "--config", dataset, "--init-from", f"checkpoints/{dataset}",
           "--set", "train.init_stage='addr_warm'", "--set", f"{OFF[variant]}=False"]
    if variant == "no_inclination":
        out += ["--set", "train.chain=()"]
    return out


if __name__ == "__main__":
    print("\n".join(args(*sys.argv[1:4])))
