"""Tiny CPU config for the test suite: synthetic data, small networks, one epoch per stage (the chain stage with all three loss terms)."""
from dpiu_jax.config import (ChainRun, Config, DataConfig, IntentConfig, MemoryConfig,
                             ModelConfig, Stopping, TrainConfig)


def get_config():
    return Config(
        name="test",
        data=DataConfig(dataset="synthetic", t_obs=8, t_pred=12, max_neighbors=4,
                        synthetic_scenes=12, synthetic_agents=4),
        model=ModelConfig(feat_dim=8, conv_channels=4, mlp_hidden=(16,), addresser_hidden=(16,),
                          addresser="scaled", gen_hidden=16, dest_embed=4, disc_hidden=16,
                          noise_dim=4),
        memory=MemoryConfig(theta_his=0.01, theta_des=0.01, capacity=256),
        intent=IntentConfig(num_retrieved=(10, 12, 14), prefilter=(16, 18, 20),
                            num_intentions=6, num_clusters=(3, 4, 5), kde_bandwidth=0.3),
        train=TrainConfig(seed=0, batch_size=32, ae_epochs=1, addr_warm_epochs=1, addr_epochs=1,
                          gan_epochs=1,
                          chain=(ChainRun(epochs=1, weights=(1.0, 0.5, 0.5),
                                          stopping=Stopping(eval_every=1, patience=0, val_max=1024)),),
                          addr_label_thresh=1.0, dest_noise=0.05,
                          ckpt_every_steps=3),
    )
