"""Flax Linen modules of DPIU (no I/O, no state beyond parameters)."""
from dpiu_jax.nn.encoders import MLP, SocialEncoder, STEncoder
from dpiu_jax.nn.intention import IntentionNet
from dpiu_jax.nn.addresser import Addresser, cosine
from dpiu_jax.nn.gan import Discriminator, Generator

__all__ = ["MLP", "STEncoder", "SocialEncoder", "IntentionNet", "Addresser", "cosine",
           "Generator", "Discriminator"]
