"""Intention selection study (issue 15, item 1), on the VALIDATION split only.

For a shipped model (its own exported banks, as evaluate.py uses them) this evaluates the
whole pipeline at K = 20 with each way of choosing the eq. 15-16 centres
(`intent.selection`, `intent.selection_restarts`) and inclination temperatures
(`intent.temperature`), and reports the oracle: the distance from the truth to the best of
all decoded coarse intentions (those A6's dropout keeps), beside the best of the 20 chosen
(minFDE_20).
One JSON line per run goes to stdout and to --out.

  python experiments/selection_study.py --checkpoint checkpoints/sdd --data-root ../shared/data \\
      --out results/selection/sdd.jsonl
  # a subset of VARIANTS (by index) under other evaluation keys, no oracle:
  python experiments/selection_study.py --checkpoint checkpoints/zara1 --data-root ../shared/data \\
      --variants 10 0 --eval-seeds 1 2 3 --out results/selection/zara1_seeds.jsonl
  # every variant relative to the paper's chain on a checkpoint shipped with another selection:
  python experiments/selection_study.py --checkpoint runs/zara1_long --paper-base \
      --data-root ../shared/data --out results/selection/zara1_long.jsonl
  # each variant with the inclination p and with uniform weights, under the same keys:
  python experiments/selection_study.py --checkpoint checkpoints/sdd --data-root ../shared/data \\
      --variants 0 8 2 --also-uniform --eval-seeds 1234 1 2 3 --out results/selection/sdd_cand_nll_cover_st_whole_pu.jsonl
"""
import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

# The variants by index (results/selection/*.jsonl and docs/ name them so); None marks a
# variant whose setting was retired (CHANGELOG.md), kept so that the later indices stay.
VARIANTS = [   # the first 11 are indices 0-10 of results/selection/*.jsonl
    {},                                                             # the paper's chain
    {"intent.selection_restarts": 8},
    None,                                                           # k-medians
    None,                                                           # k-medians, 8 restarts
    {"intent.selection": "facility"},
    {"intent.temperature": 0.5},
    {"intent.temperature": 2.0},
    {"intent.selection": "facility", "intent.temperature": 0.5},
    {"intent.selection": "facility", "intent.temperature": 2.0},
    {"intent.selection": "facility", "intent.temperature": 4.0},
    {"intent.selection": "kmeans", "intent.selection_restarts": 1, "intent.temperature": 1.0},  # the
    # paper's chain spelled out, for checkpoints whose own settings (variant 0) are another selection
    # fewer k-means restarts, Lloyd iterations or prefiltered candidates, for speed
    # (docs/performance.md)
    {"intent.selection_restarts": 4},
    {"intent.selection_restarts": 2},
    {"intent.selection_restarts": 4, "intent.kmeans_iters": 6},
    {"intent.selection_restarts": 8, "intent.kmeans_iters": 6},
    {"intent.selection_restarts": 2, "intent.kmeans_iters": 6},
    {"intent.selection_restarts": 2, "intent.kmeans_iters": 6, "intent.prefilter": (150, 200, 270)},
    {"intent.selection_restarts": 2, "intent.kmeans_iters": 6, "intent.prefilter": (120, 180, 240)},
    # fewer decoded coarse intentions (A6's dropout keeps fewer, or fewer are retrieved), on
    # top of the checkpoint's own settings (docs/performance.md)
    {"intent.keep_frac": 0.5},
    {"intent.keep_frac": 0.3},
    {"intent.num_retrieved": (60, 90, 120), "intent.prefilter": (100, 120, 150)},
    {"intent.num_retrieved": (60, 90, 120), "intent.prefilter": (100, 120, 150),
     "intent.keep_frac": 0.5},
    {"intent.num_retrieved": (40, 60, 80), "intent.prefilter": (80, 100, 120)},
    {"intent.num_retrieved": (60, 90, 120), "intent.prefilter": (100, 120, 150),
     "intent.selection_restarts": 4},
    {"intent.num_retrieved": (60, 90, 120), "intent.prefilter": (100, 120, 150),
     "intent.selection_restarts": 8, "intent.kmeans_iters": 10},
    {"intent.num_retrieved": (80, 120, 160), "intent.prefilter": (120, 150, 200)},
    # the chain's parts (docs/experiments.md): a spatial merge of eq. 12 (radius 0.05, 0.15
    # in the model frame), dropout by inclination (0.5, 0.8 instead of by count; 0.8 after it)
    None, None, None, None, None,
]
PAPER = 10     # the paper's chain spelled out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--data-root")
    ap.add_argument("--out", required=True)
    ap.add_argument("--variants", type=int, nargs="+", help="indices into VARIANTS (default: all)")
    ap.add_argument("--eval-seeds", type=int, nargs="+",
                    help="evaluation keys (default: the config's train.eval_seed, with the oracle)")
    ap.add_argument("--paper-base", action="store_true",
                    help="apply every variant on top of the paper's chain (variant 10), not "
                         "on the checkpoint's own selection settings (zara1, zara2: facility)")
    ap.add_argument("--also-uniform", action="store_true",
                    help="evaluate every variant a second time with the inclination off "
                         "(intent.use_inclination=False: uniform weights), under the same key")
    args = ap.parse_args()

    import jax
    import jax.numpy as jnp

    from dpiu_jax import config as config_lib
    from dpiu_jax import models
    from dpiu_jax import evaluation, intent, model
    from dpiu_jax.data import load_split
    from dpiu_jax.train import loop, stages

    cfg, params, banks, _ = models.load_checkpoint(args.checkpoint)
    if args.paper_base:
        cfg = config_lib.replace(cfg, **VARIANTS[PAPER])
    val = load_split(cfg.data.dataset, "val", args.data_root, cfg.data)
    banks = evaluation.ready_banks(params, banks, cfg)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    out = open(args.out, "w", buffering=1)

    def emit(rec):
        line = json.dumps(dict(dataset=cfg.data.dataset, split="val", n=len(val),
                               checkpoint=args.checkpoint, **rec))
        print(line, flush=True)
        out.write(line + "\n")

    @jax.jit
    def oracle(batch):
        inputs, fut, frame = stages.prepare(batch, cfg)
        coarse, _, _ = model.coarse_intentions(params, banks, inputs, cfg)
        err = jnp.linalg.norm(jnp.concatenate(coarse, 1) - fut[:, None, -1], axis=-1).min(-1)
        return err * frame.scale

    if not args.eval_seeds:
        (orc,) = loop.map_rows(val, evaluation.EVAL_BATCH, lambda b, i: oracle(b))
        emit(dict(oracle_min_over_all_coarse_intentions=float(orc.mean()),
                  coarse_per_agent=int(sum(intent.num_kept(n, cfg.intent)
                                           for n in cfg.intent.num_retrieved))))
    if args.variants:
        retired = [i for i in args.variants if VARIANTS[i] is None]
        if retired:
            ap.error(f"variants {retired}: their settings were retired (CHANGELOG.md)")
        variants = [VARIANTS[i] for i in args.variants]
    else:
        variants = [v for v in VARIANTS if v is not None]
    for seed in args.eval_seeds or [None]:
        for ov in [v for ov in variants
                   for v in ([ov, {**ov, "intent.use_inclination": False}]
                             if args.also_uniform else [ov])]:
            c = config_lib.replace(cfg, **ov) if ov else cfg
            res, _ = evaluation.evaluate_model(c, params, banks, val, [20], eval_seed=seed)
            emit(dict(overrides=ov, **({} if seed is None else {"eval_seed": seed}),
                      **{k: res[k] for k in ("minADE_20", "minFDE_20", "ADE_at_minFDE_20")}))
    out.close()


if __name__ == "__main__":
    main()
