"""Flax Linen modules of DPIU (no I/O, no state beyond parameters); their computations are pure
functions over named weight tuples (`layers`)."""
from dpiu_jax.nn.layers import GRU, MLP, Conv1d, Linear
from dpiu_jax.nn.encoders import SocialEncoder, STEncoder
from dpiu_jax.nn.intention import IntentionNet
from dpiu_jax.nn.addresser import Addresser, cosine
from dpiu_jax.nn.gan import Discriminator, Generator

__all__ = ["Linear", "MLP", "Conv1d", "GRU", "STEncoder", "SocialEncoder", "IntentionNet",
           "Addresser", "cosine", "Generator", "Discriminator"]
