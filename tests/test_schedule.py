"""The optional cosine learning-rate decay of the autoencoder / cGAN stages."""
import math

import jax.numpy as jnp
import pytest

from helpers import tiny_config
from dpiu_jax import config as config_lib
from dpiu_jax.train import loop, stages


def _step_sizes(decay_steps, n):
    # With a constant gradient Adam's normalised step is ~1, so the parameter moves by ~lr_t.
    state = stages.make_state({"w": jnp.zeros(())}, 1.0, clip=1e9, decay_steps=decay_steps)
    sizes, prev = [], 0.0
    for _ in range(n):
        state = state.apply_gradients(grads={"w": jnp.ones(())})
        w = float(state.params["w"])
        sizes.append(prev - w)
        prev = w
    return sizes


def test_cosine_decay_follows_the_hand_computed_schedule():
    sizes = _step_sizes(10, 14)
    for t, s in enumerate(sizes):
        expect = 0.05 + 0.95 * 0.5 * (1 + math.cos(math.pi * min(t, 10) / 10))
        assert s == pytest.approx(expect, rel=1e-3), t


def test_constant_rate_without_decay():
    assert _step_sizes(0, 5) == pytest.approx([1.0] * 5, rel=1e-3)


def test_unknown_schedule_is_rejected():
    cfg = config_lib.replace(tiny_config(), **{"train.lr_schedule": "linear"})
    with pytest.raises(ValueError, match="lr_schedule"):
        loop.fresh_run(cfg, 10)
