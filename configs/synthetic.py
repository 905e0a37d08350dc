"""The embedded default: built-in synthetic walkers (meters). `python train.py` trains this;
sized so that `make demo` finishes in a few minutes on 2 CPU cores."""
from dpiu_jax.config import Config, DataConfig, IntentConfig, MemoryConfig, ModelConfig, TrainConfig


def get_config():
    return Config(
        name="synthetic",
        data=DataConfig(dataset="synthetic", t_obs=8, t_pred=12, max_neighbors=6,
                        synthetic_scenes=120, synthetic_agents=6),
        model=ModelConfig(),
        memory=MemoryConfig(theta_his=0.05, theta_des=0.05, capacity=4096),
        intent=IntentConfig(num_retrieved=(60, 90, 120), prefilter=(100, 120, 150),
                            kde_bandwidth=0.3),
        train=TrainConfig(seed=0, batch_size=128, ae_epochs=6, addr_warm_epochs=1, addr_epochs=2,
                          gan_epochs=4, addr_label_thresh=1.0, dest_noise=0.05,
                          ckpt_every_steps=100),
    )
