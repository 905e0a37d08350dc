"""Shared ETH-UCY settings (meters). Paper §IV-B: θ = 0.02, L = 320/400/480; MemoNet's ETH
speed-scale and rotation handling per scene (method-notes §1.2)."""
from dpiu_jax.config import (ChainRun, Config, DataConfig, IntentConfig, MemoryConfig,
                             ModelConfig, ScaleConfig, Stopping, TrainConfig)

SCENE = {
    "eth": dict(rotate=True, scale=ScaleConfig("divide", 1.3, 1.2)),
    "hotel": dict(rotate=True, scale=ScaleConfig("minus", 1.46, 0.2)),
    "univ": dict(rotate=True, scale=ScaleConfig("constant", 0.0, 0.8)),
    "zara1": dict(rotate=False, scale=ScaleConfig("divide", 1.5, 1.2)),
    "zara2": dict(rotate=False, scale=ScaleConfig("divide", 1.5, 1.2)),
}

# Bank of the exported model (MemoryConfig.export_augment), chosen per split on validation:
# adopted where it lowers the validation minFDE_20 by more than 1 %
# (results/explore/bank_augment_<scene>.jsonl). Every model ships int8 banks (a float16 scale
# per row, checkpoint.encode_banks) to stay under 10 MB; zara1's and zara2's reverse-augmented
# banks keep an even 24,576 of their rows per scale, the lowest validation minFDE_20 of the
# candidates within 10 MB (docs/results.md, the training records).
EXPORT = {
    "zara1": dict(export_augment=("reverse",), export_capacity=24576),
    "zara2": dict(export_augment=("reverse",), export_capacity=24576),
    "univ": dict(export_augment=("mirror",)),
}

# Inference settings of eq. 12-14 chosen per split on validation (shipped models, exported banks;
# results/explore/tune/): a 10x sharper inclination softmax (omega^r x 10, the same ratios) with
# L^r = 120/180/240 as on SDD lowers the validation minFDE_20 of univ, zara1 and zara2 by
# 1.5-2.0 % and raises eth and hotel's, which keep the paper's 320/400/480 and omega.
UCY_INTENT = dict(omega=(8.0, 7.0, 6.0), num_retrieved=(120, 180, 240), prefilter=(150, 225, 300))
# The intention selection study (results/selection/, docs/experiments.md): greedy facility
# location with k-median steps on inclinations at temperature 2 lowers the validation minFDE_20 of
# zara1 by 1.8 % (2.4 % over three more evaluation keys) and of zara2 by 1.3 %.
ZARA_INTENT = dict(UCY_INTENT, selection="facility", temperature=2.0)
INTENT = {"univ": UCY_INTENT, "zara1": ZARA_INTENT, "zara2": ZARA_INTENT}
# Each trajectory is (1 - w) x the generator's + w x the constant-acceleration path from the
# last observed velocity to its intention (ModelConfig.kinematic_weight), w chosen per split on
# validation among 0.25-1 (experiments/kinematic_sweep.sh): minADE_20 -2.0 to -6.0 %.
KINEMATIC = {"eth": 0.75, "hotel": 0.75, "univ": 0.5, "zara1": 0.5, "zara2": 0.5}
# Below K = 20 ETH-UCY and SDD keep the K intentions that cover the p-weighted candidates best
# instead of the K most probable (experiments/cover_rank.sh, docs/experiments.md): validation
# minFDE_8 falls by 6-13 % and minFDE_2 by 4-11 % on these six splits (ApolloScape loses at
# K = 14, 8 and 1 and keeps the paper's ranking).
COVER_RANK_K = 19

# MemoNet's ETH-UCY length (100 epochs), validated every 5 epochs on 1024 validation agents,
# a stage stopping 25 epochs after its best validation score; addresser stages at 1024 agents
# per step, learning rates x2.
LONG_SCHEDULE = dict(ae_epochs=100, addr_warm_epochs=2, addr_epochs=100, gan_epochs=100,
                     stopping=Stopping(eval_every=5, patience=25, val_max=1024),
                     addr_batch_size=1024, addr_warm_lr=2e-3, addr_lr=2e-4)
# The short schedule (12 / 1 / 1 / 3 epochs, each validated): zara2's, whose long addresser
# overfits (validation minFDE_20 +2.1 % against the short networks, docs/results.md).
SHORT_SCHEDULE = dict(ae_epochs=12, addr_warm_epochs=1, addr_epochs=1, gan_epochs=3,
                      stopping=Stopping(eval_every=1, patience=0, val_max=1024),
                      addr_batch_size=0, addr_warm_lr=1e-3, addr_lr=1e-4)
SCHEDULE = {"zara2": SHORT_SCHEDULE}

# The chain stage (train.chain): the addressers, with a learned inverse temperature and a
# candidate head over each decoded coarse intention, trained through the intent chain on the
# true endpoint's likelihood, with the agents of the same scene and time held out of retrieval
# and each epoch kept on the whole validation split (docs/experiments.md, training the chain):
# validation minFDE_20 eth -3.8 %, hotel -1.2 %, zara2 -2.2 %. On univ and zara1 the stage kept
# its starting epoch (no later epoch better on validation): they keep the cosine addresser.
CHAIN = (ChainRun(epochs=6, lr=1e-3, weights=(1.0, 0.0, 0.0), select="minfde",
                  stopping=Stopping(eval_every=1, patience=3, val_max=0)),)
CHAINED = ("eth", "hotel", "zara2")


def eth_ucy_config(scene: str) -> Config:
    chained = scene in CHAINED
    return Config(
        name=scene,
        data=DataConfig(dataset=scene, t_obs=8, t_pred=12, max_neighbors=8, **SCENE[scene]),
        model=ModelConfig(kinematic_weight=KINEMATIC[scene],
                          **(dict(addresser="scaled", candidate_hidden=(64, 64)) if chained else {})),
        memory=MemoryConfig(theta_his=0.02, theta_des=0.02, capacity=32768, store_dtype="int8",
                            **EXPORT.get(scene, {})),
        intent=IntentConfig(**{**dict(num_retrieved=(320, 400, 480), prefilter=(400, 500, 600),
                                      kde_bandwidth=0.3, cover_rank_k=COVER_RANK_K),
                               **INTENT.get(scene, {})}),
        train=TrainConfig(seed=1, batch_size=256, lr_schedule="cosine",
                          addr_label_thresh=1.0, dest_noise=0.05, ckpt_every_steps=200,
                          **SCHEDULE.get(scene, LONG_SCHEDULE),
                          **(dict(chain=CHAIN, chain_holdout="scene_time") if chained else {})),
    )
