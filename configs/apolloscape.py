"""ApolloScape trajectory, offline split of shared/data/apolloscape/SPLIT.md (meters, 2 fps).
Paper §IV-B: θ = 1, L = 240/300/360; 6 observed + 6 predicted; windows 6/5/3 (3/4 and 1/2)."""
from dpiu_jax.config import (ChainRun, Config, DataConfig, IntentConfig, MemoryConfig,
                             ModelConfig, Stopping, TrainConfig)

from ._eth_ucy import COVER_RANK_K  # the K < 20 choice, shared by every dataset


def get_config():
    return Config(
        name="apolloscape",
        data=DataConfig(dataset="apolloscape", t_obs=6, t_pred=6, max_neighbors=8),
        # trajectories 3/4 the constant-acceleration path to each intention, 1/4 the
        # generator's: validation minADE_20 -13.8 % (results/explore/kinematic/)
        # the addresser with a learned inverse temperature and a candidate head (the chain stage)
        model=ModelConfig(windows=(6, 5, 3), kinematic_weight=0.75, addresser="scaled",
                          candidate_hidden=(64, 64)),
        memory=MemoryConfig(theta_his=1.0, theta_des=1.0, capacity=8192),
        intent=IntentConfig(num_retrieved=(240, 300, 360), prefilter=(300, 375, 450),
                            kde_bandwidth=1.0, cover_rank_k=COVER_RANK_K),
        # ETH-UCY's long schedule (no MemoNet schedule exists for ApolloScape; its 21,819
        # training samples are of ETH-UCY's size), then the chain stage in two runs of the
        # likelihood, each epoch kept on the whole validation split with the agents of the
        # same scene and time held out of retrieval: validation minFDE_20 -18.2 % after the
        # first (still falling at its last epoch), ten more epochs from there
        # (docs/experiments.md, training the chain)
        train=TrainConfig(seed=0, batch_size=256, addr_batch_size=1024, ae_epochs=100,
                          addr_warm_epochs=2, addr_epochs=100, gan_epochs=100,
                          stopping=Stopping(eval_every=5, patience=25, val_max=1024),
                          addr_warm_lr=2e-3, addr_lr=2e-4, addr_label_thresh=2.0,
                          dest_noise=0.1, ckpt_every_steps=200,
                          chain=(ChainRun(epochs=6), ChainRun(epochs=10)),
                          chain_holdout="scene_time"),
    )
