"""The train.py arguments of one retrained Table VI row (scripts/retrain_ablation.sh), one per line.

    python scripts/ablation_args.py DATASET VARIANT base|chain|chain2|off|infer

(`off`: the --set that switches the row's part off at inference; `infer`: the --set of the
shipped model's inference-only setting that a retrained model is evaluated with, like it:
`model.kinematic_weight`, which scripts/export_banks.py wrote into the shipped models.)

A shipped model with a chain stage was made in two runs: its stages before "chain" with the
dataset's config, then the chain stage `--init-from` that model with the settings of
experiments/train_chain.sh (the CHAIN fields below). A retrained row is made the same way:
  base  - the stages before "chain" with the shipped config, its CHAIN fields taken back from
          configs/<dataset>.py: no_multiscale from scratch with model.windows=(8,), the others
          from the shipped autoencoders (train.init_stage='addr_warm');
  chain - the chain stage on top of the base run's model with the shipped CHAIN fields
          (printed only where the shipped model has a chain stage and the row keeps the
          inclination, which is what the chain stage trains);
  chain2 - where the shipped model went through the chain stage twice (TWO_RUNS: the first
          run's fields that differ from the shipped ones), the second run on top of the
          first: `chain` then prints the first run's fields, `chain2` the shipped ones.
Every run switches the row's part off (`intent.use_*=False`) in training as at inference
(no_multiscale has one window: nothing to switch)."""
from __future__ import annotations

import sys

from dpiu_jax import checkpoint, config, configs, models

OFF = {"no_multiscale": "intent.use_multiscale", "no_inclination": "intent.use_inclination",
       "no_dropout": "intent.use_dropout"}
# the fields a chain-stage run (experiments/train_chain.sh) sets on top of the model it starts from
CHAIN = ("model.addresser", "model.candidate_hidden", "train.chain_epochs", "train.chain_lr",
         "train.chain_weights", "train.chain_bandwidth", "train.chain_holdout",
         "train.joint_epochs", "train.joint_lr", "train.joint_weights", "train.eval_every",
         "train.patience", "train.val_max", "train.chain_select")
# models made by two chain runs (experiments/train_chain.sh twice): the first run's settings
# where they differ from the shipped model's (SDD: cand_nll_cover_st_whole, then
# cand_nll_cover_st_whole_nllsel_lr3 on top of it)
TWO_RUNS = {"sdd": {"train.chain_lr": 0.001, "train.chain_epochs": 6, "train.chain_select": "minfde"}}


def flat(cfg) -> dict:
    d = config.to_dict(cfg)
    return {f"{p}.{k}": v for p in d if isinstance(d[p], dict) for k, v in d[p].items()}


def sets(pairs: dict) -> list[str]:
    out = []
    for k, v in pairs.items():
        v = tuple(v) if isinstance(v, list) else v
        out += ["--set", f"{k}={v!r}"]
    return out


def has_chain(dataset: str) -> bool:
    return flat(shipped(dataset))["train.chain_epochs"] > 0


def shipped(dataset: str):
    return config.from_dict(checkpoint.read_model_meta(models.resolve(f"checkpoints/{dataset}"))["config"])


def args(dataset: str, variant: str, step: str) -> list[str]:
    if variant not in OFF:
        raise SystemExit(f"unknown variant {variant!r}; one of {', '.join(OFF)}")
    if step == "off":
        return [f"{OFF[variant]}=False"]
    if step == "infer":
        return [f"model.kinematic_weight={shipped(dataset).model.kinematic_weight!r}"]
    ship, own = flat(shipped(dataset)), flat(configs.load(dataset))
    off = {} if variant == "no_multiscale" else {OFF[variant]: False}   # one window: moot
    if step in ("chain", "chain2"):
        if not has_chain(dataset) or variant == "no_inclination":
            return []
        if step == "chain2" and dataset not in TWO_RUNS:
            return []
        first = TWO_RUNS.get(dataset, {}) if step == "chain" else {}
        return sets({**{k: ship[k] for k in CHAIN}, **first, "train.init_stage": "chain", **off})
    if step != "base":
        raise SystemExit(f"step must be base, chain, chain2, off or infer, not {step!r}")
    base = {**{k: v for k, v in ship.items() if k in own and v != own[k]},
            **{k: own[k] for k in CHAIN}, **off}
    if variant == "no_inclination":
        base.update({"train.chain_epochs": 0, "train.joint_epochs": 0})
    if variant == "no_multiscale":
        base["model.windows"] = (8,)
        return ["--dataset", dataset] + sets({k: v for k, v in base.items() if v != own.get(k)})
    return ["--init-from", f"checkpoints/{dataset}", "--set", "train.init_stage='addr_warm'"] + sets(base)


if __name__ == "__main__":
    print("\n".join(args(*sys.argv[1:4])))
