
import jax
import jax.numpy as jnp
import numpy as np

from helpers import random_batch
from dpiu_jax.config import DataConfig, ScaleConfig
from dpiu_jax.transforms import future_to_frame, normalize, to_world


def _cfgs():
    return [DataConfig(), DataConfig(rotate=True), DataConfig(rotate=True, scale=ScaleConfig("divide", 0.1, 1.2)),
            DataConfig(scale=ScaleConfig("constant", 0.0, 20.0)), DataConfig(scale=ScaleConfig("minus", 0.1, 0.05))]


def test_round_trip_to_world():
    b = random_batch(np.random.default_rng(0))
    for cfg in _cfgs():
        inputs, frame = normalize(b, cfg)
        fut = future_to_frame(jnp.asarray(b.fut), frame)
        np.testing.assert_allclose(to_world(fut, frame), b.fut, rtol=1e-5, atol=1e-4)
        past_world = to_world(inputs.past, frame)
        np.testing.assert_allclose(past_world, b.obs, rtol=1e-5, atol=1e-4)
        np.testing.assert_allclose(inputs.past[:, -1], 0.0, atol=1e-6)


def test_rotation_puts_first_point_on_positive_x():
    b = random_batch(np.random.default_rng(1))
    inputs, _ = normalize(b, DataConfig(rotate=True))
    first = np.asarray(inputs.past[:, 0])
    np.testing.assert_allclose(first[:, 1], 0.0, atol=1e-5)
    assert (first[:, 0] > 0).all()


def test_scale_rules_by_hand():
    b = random_batch(np.random.default_rng(2), n_valid=2)
    rel = b.obs - b.obs[:, -1:]
    own = np.linalg.norm(rel[:, 0], axis=-1)
    nb = np.linalg.norm(b.nbr[:, :2, 0] - b.nbr[:, :2, -1], axis=-1)
    mean = (own + nb.sum(-1)) / 3.0 / 3.0
    _, frame = normalize(b, DataConfig(scale=ScaleConfig("divide", 0.0, 1.2)))
    np.testing.assert_allclose(frame.scale, mean / 1.2, rtol=1e-5)
    _, frame = normalize(b, DataConfig(scale=ScaleConfig("divide", 1e9, 1.2)))
    np.testing.assert_allclose(frame.scale, 1.0)
    _, frame = normalize(b, DataConfig(scale=ScaleConfig("constant", 0.0, 0.8)))
    np.testing.assert_allclose(frame.scale, 0.8)


def test_future_never_enters_model_inputs():
    """Changing any future frame changes no model input."""
    rng = np.random.default_rng(3)
    b = random_batch(rng)
    for cfg in _cfgs():
        ref, ref_frame = normalize(b, cfg)
        for t in range(b.fut.shape[1]):
            fut = b.fut.copy()
            fut[:, t] += rng.normal(0, 10, fut[:, t].shape)
            got, frame = normalize(b._replace(fut=fut), cfg)
            for x, y in zip(jax.tree.leaves((ref, ref_frame)), jax.tree.leaves((got, frame))):
                np.testing.assert_array_equal(x, y)
