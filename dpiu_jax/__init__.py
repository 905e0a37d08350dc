"""dpiu-jax: DPIU goal-intention trajectory forecasting as a JAX/Flax functional library.

Submodules load on demand (`from dpiu_jax import intent, model, metrics`); `Predictor` and
`Forecast` (`dpiu_jax.predictor`) are loaded on first access, so importing the package
itself changes no JAX setting and imports neither JAX nor orbax.
"""
__all__ = ["Forecast", "Predictor"]


def __getattr__(name):
    if name in __all__:
        from dpiu_jax import predictor
        return getattr(predictor, name)
    raise AttributeError(f"module 'dpiu_jax' has no attribute {name!r}")
