"""dpiu-jax: DPIU goal-intention trajectory forecasting as a JAX/Flax functional library.

Submodules load on demand (`from dpiu_jax import intent, model, metrics`); `Predictor`
(`dpiu_jax.predictor`) and `Prediction` (`dpiu_jax.batch`, what both `model.predict` and
`Predictor.predict` return) are loaded on first access, so importing the package itself
changes no JAX setting and imports neither JAX nor orbax.
"""
__all__ = ["Prediction", "Predictor"]


def __getattr__(name):
    if name == "Predictor":
        from dpiu_jax import predictor
        return predictor.Predictor
    if name == "Prediction":
        from dpiu_jax import batch
        return batch.Prediction
    raise AttributeError(f"module 'dpiu_jax' has no attribute {name!r}")
