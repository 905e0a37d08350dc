"""The building blocks every network is made of: a dense layer, an MLP, a 1-D convolution and a
GRU, each a Flax module that declares its parameters under fixed names and hands them out as a
named tuple of arrays (`weights()`), with the computation in pure functions over those tuples.

A network's fast formulations (a first layer split by rows, a GRU fed a constant input, fused
gates) call the same pure functions on the same tuples, so each computation lives in one place
and nothing outside a module reads a parameter tree by its key names. Names and initialisers are
those of `flax.linen.Dense`, `Conv` and `GRUCell`, so checkpoints written with those layers load
unchanged and a fresh `init` draws the same numbers.
"""
from __future__ import annotations

from typing import NamedTuple, Optional, Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp

lecun = nn.initializers.lecun_normal()
orthogonal = nn.initializers.orthogonal()
zeros = nn.initializers.zeros_init()


class Affine(NamedTuple):
    """x -> x w + b; w [I, O], b [O] or None."""
    w: jax.Array
    b: Optional[jax.Array]


def affine(a: Affine, x: jax.Array) -> jax.Array:
    """[..., I] -> [..., O], the same contraction as `flax.linen.Dense`."""
    y = jax.lax.dot_general(x, a.w, (((x.ndim - 1,), (0,)), ((), ())))
    return y if a.b is None else y + a.b


def mlp(layers: Sequence[Affine], x: jax.Array, first: int = 0) -> jax.Array:
    """Layers `first` .. n of an MLP (ReLU between layers, linear output). first = 0: the whole
    MLP on its input; first = 1: x is the activated first hidden layer (see `MLP`)."""
    n = len(layers)
    for i in range(first, n):
        x = affine(layers[i], x)
        if i < n - 1:
            x = jax.nn.relu(x)
    return x


class Linear(nn.Module):
    """`nn.Dense` with its input width declared, so its kernel exists before any call and its
    rows can be used one block at a time (W [a; b] = W_a a + W_b b)."""
    in_features: int
    features: int
    use_bias: bool = True
    kernel_init: nn.initializers.Initializer = lecun

    def setup(self):
        self.kernel = self.param("kernel", self.kernel_init, (self.in_features, self.features))
        self.bias = self.param("bias", zeros, (self.features,)) if self.use_bias else None

    def weights(self) -> Affine:
        return Affine(self.kernel, self.bias)

    def __call__(self, x: jax.Array) -> jax.Array:
        return affine(self.weights(), x)


class MLP(nn.Module):
    """Dense layers with ReLU between them and a linear output: [..., I] -> [..., out].
    Parameters Dense_0 .. Dense_n; `weights()` -> tuple of `Affine`, for `mlp`."""
    in_features: int
    hidden: Sequence[int]
    out: int

    def setup(self):
        dims = (self.in_features, *self.hidden, self.out)
        self.layers = [Linear(a, b, name=f"Dense_{i}")
                       for i, (a, b) in enumerate(zip(dims[:-1], dims[1:]))]

    def weights(self) -> tuple[Affine, ...]:
        return tuple(layer.weights() for layer in self.layers)

    def __call__(self, x: jax.Array) -> jax.Array:
        return mlp(self.weights(), x)


class ConvWeights(NamedTuple):
    kernel: jax.Array     # [3, C_in, C_out]
    bias: jax.Array       # [C_out]


def conv_relu(c: ConvWeights, x: jax.Array) -> jax.Array:
    """ReLU of a 'SAME'-padded 1-D convolution over time: [N, T, C_in] -> [N, T, C_out]
    (the contraction of `flax.linen.Conv`)."""
    y = jax.lax.conv_general_dilated(x, c.kernel, (1,), "SAME",
                                     dimension_numbers=("NHC", "HIO", "NHC"))
    return jax.nn.relu(y + c.bias)


class Conv1d(nn.Module):
    """Kernel-3 'SAME' convolution over time, `nn.Conv`'s parameters {kernel, bias}."""
    in_features: int
    features: int

    def setup(self):
        self.kernel = self.param("kernel", lecun, (3, self.in_features, self.features))
        self.bias = self.param("bias", zeros, (self.features,))

    def weights(self) -> ConvWeights:
        return ConvWeights(self.kernel, self.bias)


class GRUWeights(NamedTuple):
    """`nn.GRUCell`'s six maps: input ir, iz, in (with biases), recurrent hr, hz (without) and
    hn (with)."""
    ir: Affine
    iz: Affine
    in_: Affine
    hr: Affine
    hz: Affine
    hn: Affine


def _gru_update(g: GRUWeights, h, xr, xz, xn) -> jax.Array:
    """The new state from h [N, H] and the input maps xr, xz, xn (W_i x + b_i, [N, H])."""
    r = jax.nn.sigmoid(xr + affine(g.hr, h))
    z = jax.nn.sigmoid(xz + affine(g.hz, h))
    n = jnp.tanh(xn + r * affine(g.hn, h))
    return (1.0 - z) * n + z * h


def gru_step(g: GRUWeights, h: jax.Array, x: jax.Array) -> jax.Array:
    """One step of `nn.GRUCell`, its operations in its order: h [N, H], x [N, C] -> [N, H]."""
    return _gru_update(g, h, affine(g.ir, x), affine(g.iz, x), affine(g.in_, x))


def gru_scan(g: GRUWeights, x: jax.Array, h0: Optional[jax.Array] = None) -> jax.Array:
    """Last state over x [N, T, C] from h0 [N, H] (zeros if None): `nn.RNN(nn.GRUCell)`'s scan.
    With gradients it measured faster than `gru_last`'s fused gates (10 vs 20 ms forward +
    backward over [2304, 8, 16] on the 2-core CPU), so training uses it."""
    if h0 is None:
        h0 = jnp.zeros(x.shape[:1] + g.hr.w.shape[:1], x.dtype)
    h, _ = jax.lax.scan(lambda h, xt: (gru_step(g, h, xt), None), h0, jnp.swapaxes(x, 0, 1))
    return h


def gru_last(g: GRUWeights, x: jax.Array) -> jax.Array:
    """Last state from a zero carry, x [N, T, C] -> [N, H], for inference: the three input
    maps are one matmul over all steps, the three recurrent ones one matmul per step, the
    steps unrolled (the first without its vanishing recurrent products). Equals `gru_scan` up
    to float round-off."""
    wi = jnp.concatenate([g.ir.w, g.iz.w, g.in_.w], 1)
    bi = jnp.concatenate([g.ir.b, g.iz.b, g.in_.b])
    wh = jnp.concatenate([g.hr.w, g.hz.w, g.hn.w], 1)
    f = g.hr.w.shape[0]
    xi = x @ wi + bi                                                          # [N, T, 3F]
    h = None
    for t in range(x.shape[1]):
        xr, xz, xn = xi[:, t, :f], xi[:, t, f:2 * f], xi[:, t, 2 * f:]
        if h is None:                       # zero carry: the recurrent products vanish
            r, z = jax.nn.sigmoid(xr), jax.nn.sigmoid(xz)
            h = (1.0 - z) * jnp.tanh(xn + r * g.hn.b)
        else:
            hh = h @ wh
            r = jax.nn.sigmoid(xr + hh[:, :f])
            z = jax.nn.sigmoid(xz + hh[:, f:2 * f])
            n = jnp.tanh(xn + r * (hh[:, 2 * f:] + g.hn.b))
            h = (1.0 - z) * n + z * h
    return h


def gru_constant_input(g: GRUWeights, x: jax.Array, h0: jax.Array, steps: int) -> jax.Array:
    """States of the GRU fed the same input x [M, C] at each of `steps` steps from h0 [M, H]
    -> [M, steps, H]. The input maps are computed once instead of at every step; each step adds
    them in `gru_step`'s order, so the states are the same floats as `gru_scan`'s."""
    xr, xz, xn = affine(g.ir, x), affine(g.iz, x), affine(g.in_, x)

    def step(h, _):
        h = _gru_update(g, h, xr, xz, xn)
        return h, h

    return jnp.swapaxes(jax.lax.scan(step, h0, None, length=steps)[1], 0, 1)


class GRU(nn.Module):
    """A GRU cell with `nn.GRUCell`'s parameters {ir, iz, in, hr, hz, hn} and initialisers;
    `weights()` -> `GRUWeights`; calling it runs `gru_scan` over x [N, T, C] -> [N, H]."""
    in_features: int
    features: int

    def setup(self):
        i, f = self.in_features, self.features
        self.maps = {"ir": Linear(i, f, name="ir"), "iz": Linear(i, f, name="iz"),
                     "in": Linear(i, f, name="in"),
                     "hr": Linear(f, f, False, orthogonal, name="hr"),
                     "hz": Linear(f, f, False, orthogonal, name="hz"),
                     "hn": Linear(f, f, True, orthogonal, name="hn")}

    def weights(self) -> GRUWeights:
        m = {k: v.weights() for k, v in self.maps.items()}
        return GRUWeights(m["ir"], m["iz"], m["in"], m["hr"], m["hz"], m["hn"])

    def __call__(self, x: jax.Array, h0: Optional[jax.Array] = None) -> jax.Array:
        return gru_scan(self.weights(), x, h0)
