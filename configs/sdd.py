"""SDD TrajNet split in pixels. Paper §IV-B: θ = 1 px, L = 120/180/240; MemoNet: reversal
augmentation, addresser label threshold 80 px, endpoint noise 5 px.

The networks see coordinates divided by a constant 20 px (`ScaleConfig("constant", value=20)`),
so every length below that acts in the model frame is in units of 20 px: θ = 0.05 (= 1 px),
label threshold 4 (= 80 px), noise 0.25 (= 5 px), KDE bandwidth 0.75 (= 15 px). Predictions
are mapped back, so every reported number is in pixels.

Training: 150 / 2 / 100 / 100 epochs with early stopping on validation (LONG_SCHEDULE), then
the chain stage's two runs (CHAIN).

The exported bank adds mirror images of the (already time-reversed) training samples
(`memory.export_augment`, adopted where it lowers the validation minFDE_20 by more than 1 %):
16.05 -> 15.75 px
(results/explore/bank_augment_sdd.jsonl)."""
from dpiu_jax.config import (ChainRun, Config, DataConfig, IntentConfig, MemoryConfig,
                             ModelConfig, ScaleConfig, Stopping, TrainConfig)

from ._eth_ucy import COVER_RANK_K  # the K < 20 choice, shared by every dataset

# 150 autoencoder epochs and 100 addresser and cGAN epochs (MemoNet: 600 per stage; this is
# what fits one 3-hour working session on 2 CPU cores with the decays completing), validated
# every 5 epochs on 1024 validation agents, a stage stopping 30 epochs after its best
# validation score. The addresser stages run 1024 agents per step with the learning rates
# scaled by sqrt(1024 / 256) = 2.
LONG_SCHEDULE = dict(ae_epochs=150, addr_warm_epochs=2, addr_epochs=100, gan_epochs=100,
                     stopping=Stopping(eval_every=5, patience=30, val_max=1024),
                     addr_warm_lr=2e-3, addr_lr=2e-4)
# The chain stage in two runs, each epoch kept on the whole validation split and the agents of
# the same scene and time held out of retrieval (docs/experiments.md, training the chain):
# first the likelihood and the coverage term at 1e-3, its epochs kept by minFDE_20 (validation
# minFDE_20 -3.0 %), then ten more epochs at 3e-3 kept by the validation likelihood, which
# makes the inclination beat uniform weights at K = 20 too.
RUN = dict(weights=(1.0, 0.0, 0.0, 1.0), stopping=Stopping(eval_every=1, patience=3, val_max=0))
CHAIN = (ChainRun(epochs=6, lr=1e-3, select="minfde", **RUN),
         ChainRun(epochs=10, lr=3e-3, select="nll", **RUN))


def get_config():
    return Config(
        name="sdd",
        data=DataConfig(dataset="sdd", t_obs=8, t_pred=12, max_neighbors=8, augment_reverse=True,
                        scale=ScaleConfig("constant", 0.0, 20.0)),
        # 12 % of SDD's neighbour slots hold a neighbour: encode at most a quarter of them;
        # trajectories half the generator's, half the constant-acceleration path to each
        # intention: validation ADE_at_minFDE_20 -2.1 % (results/explore/kinematic/);
        # the addresser with a learned inverse temperature and a candidate head (the chain stage)
        model=ModelConfig(nbr_fraction=0.25, kinematic_weight=0.5, addresser="scaled",
                          candidate_hidden=(64, 64)),
        # int8 banks (a float16 scale per row) to stay under 10 MB
        memory=MemoryConfig(theta_his=0.05, theta_des=0.05, capacity=16384, store_dtype="int8",
                            export_augment=("mirror",), export_capacity=32768),
        # L^r = 60/90/120 of a prefilter of 100/120/150 (half the paper's 120/180/240, so half
        # the decoded coarse intentions) and eq. 15-16 as 4 k-means++ restarts of 6 Lloyd
        # iterations: validation minFDE_20 -0.5 % against 120/180/240 with 2 restarts of 6 and
        # +0.1 % against 8 restarts of 10, over five evaluation keys
        # (results/selection/sdd_fewer*.jsonl, sdd_restarts*.jsonl; docs/performance.md)
        intent=IntentConfig(num_retrieved=(60, 90, 120), prefilter=(100, 120, 150),
                            kde_bandwidth=0.75, selection_restarts=4, kmeans_iters=6,
                            cover_rank_k=COVER_RANK_K),
        train=TrainConfig(seed=0, batch_size=256, addr_batch_size=1024, lr_schedule="cosine",
                          addr_label_thresh=4.0, dest_noise=0.25, ckpt_every_steps=200,
                          chain=CHAIN, chain_holdout="scene_time", **LONG_SCHEDULE),
    )
