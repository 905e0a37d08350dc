"""SDD TrajNet split in pixels. Paper §IV-B: θ = 1 px, L = 120/180/240; MemoNet: reversal
augmentation, addresser label threshold 80 px, endpoint noise 5 px."""
from dpiu_jax.config import Config, DataConfig, IntentConfig, MemoryConfig, ModelConfig, TrainConfig


def get_config():
    return Config(
        name="sdd",
        data=DataConfig(dataset="sdd", t_obs=8, t_pred=12, max_neighbors=8, augment_reverse=True),
        model=ModelConfig(),
        memory=MemoryConfig(theta_his=1.0, theta_des=1.0, capacity=8192),
        intent=IntentConfig(num_retrieved=(120, 180, 240), prefilter=(200, 225, 300),
                            kde_bandwidth=15.0, literal_bandwidth=0.05),
        train=TrainConfig(seed=0, batch_size=256, ae_epochs=20, addr_warm_epochs=1, addr_epochs=3,
                          gan_epochs=8, addr_label_thresh=80.0, dest_noise=5.0,
                          ckpt_every_steps=200),
    )
