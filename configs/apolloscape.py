"""ApolloScape trajectory, offline split of shared/data/apolloscape/SPLIT.md (meters, 2 fps).
Paper §IV-B: θ = 1, L = 240/300/360; 6 observed + 6 predicted; windows 6/5/3 (3/4 and 1/2)."""
from dpiu_jax.config import Config, DataConfig, IntentConfig, MemoryConfig, ModelConfig, TrainConfig


def get_config():
    return Config(
        name="apolloscape",
        data=DataConfig(dataset="apolloscape", t_obs=6, t_pred=6, max_neighbors=8),
        model=ModelConfig(windows=(6, 5, 3), fused_encoders=True),
        memory=MemoryConfig(theta_his=1.0, theta_des=1.0, capacity=8192),
        intent=IntentConfig(num_retrieved=(240, 300, 360), prefilter=(300, 375, 450),
                            kde_bandwidth=1.0, literal_bandwidth=0.05),
        train=TrainConfig(seed=0, batch_size=256, ae_epochs=8, addr_warm_epochs=1, addr_epochs=2,
                          gan_epochs=3, addr_label_thresh=2.0, dest_noise=0.1,
                          ckpt_every_steps=200),
    )
