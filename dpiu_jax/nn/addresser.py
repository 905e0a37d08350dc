"""Learnable memory addresser F_add (eq. 10, method-notes §2.3), three score kinds.

Every kind scores a query against a memory item as one dot product of a query side and a
memory side, s = <phi_q(q), phi_m(item)>, so the memory side of a whole bank is computed once
per model (`model.prepare_banks`) and a query costs one gather and one product per candidate:

- "cosine" (MemoNet): phi_q = unit(W_q q), phi_m = unit(W_m key); s in [-1, 1].
- "scaled": the cosine times a learned exp(log_scale) (an inverse temperature), unbounded,
  so the inclination softmax of eq. 13 can be as sharp as training makes it.
- "attention": query-conditioned dot-product attention over the item's key and value (its
  future feature f_fut): phi_q = exp(log_scale) W_q q / sqrt(D), phi_m = W_m [key; value];
  unbounded ("MLP structures with attention mechanisms", Section III-D).

With `candidate_hidden`, a third MLP scores each *decoded* coarse intention y (eq. 11) given the
query, g([q; y]) times a learned gate (0 at initialisation, so a trained addresser starts
unchanged), added to the inclination's logits after decoding (`candidate_score`): it can judge
an endpoint against the observed motion, which the key-and-value score cannot see.
"""
from __future__ import annotations

import math
from typing import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp

from dpiu_jax.memory import unit
from dpiu_jax.nn.layers import MLP, affine, mlp

KINDS = ("cosine", "scaled", "attention")


def cosine(a: jax.Array, b: jax.Array, eps: float = 1e-8) -> jax.Array:
    """Cosine similarity over the last axis, broadcasting the leading ones."""
    a = a / jnp.maximum(jnp.linalg.norm(a, axis=-1, keepdims=True), eps)
    b = b / jnp.maximum(jnp.linalg.norm(b, axis=-1, keepdims=True), eps)
    return (a * b).sum(-1)


class Addresser(nn.Module):
    """Two MLPs W_q [dim -> dim], W_m [dim (+ value_dim for "attention") -> dim].

    - `query_side(q [..., dim]) -> [..., dim]`, `memory_side(key [..., dim], value [..., value_dim])
      -> [..., dim]`: the two factors of the score (module docstring).
    - `__call__(q [B, dim], key [B, P, dim], value [B, P, value_dim]) -> scores [B, P]`.
    - `embed_query`, `embed_memory`: the raw MLP outputs (the warm-up stage's identity target).
    """
    dim: int
    hidden: Sequence[int] = (128, 128)
    kind: str = "cosine"
    value_dim: int = 0
    candidate_hidden: Sequence[int] = ()

    def setup(self):
        if self.kind not in KINDS:
            raise ValueError(f"model.addresser must be one of {KINDS}, not {self.kind!r}")
        mem_in = self.dim + (self.value_dim if self.kind == "attention" else 0)
        self.query_w = MLP(self.dim, tuple(self.hidden), self.dim)
        self.memory_w = MLP(mem_in, tuple(self.hidden), self.dim)
        if self.kind != "cosine":
            self.log_scale = self.param("log_scale", nn.initializers.zeros_init(), ())
        if self.candidate_hidden:
            self.candidate_w = MLP(self.dim + 2, tuple(self.candidate_hidden), 1)
            self.candidate_gate = self.param("candidate_gate", nn.initializers.zeros_init(), ())

    def embed_query(self, q):
        return self.query_w(q)

    def embed_memory(self, key, value=None):
        if self.kind == "attention":
            return self.memory_w(jnp.concatenate([key, value.astype(key.dtype)], -1))
        return self.memory_w(key)

    def query_side(self, q):
        e = self.query_w(q)
        if self.kind == "cosine":
            return unit(e)
        if self.kind == "scaled":
            return jnp.exp(self.log_scale) * unit(e)
        return e * (jnp.exp(self.log_scale) / math.sqrt(self.dim))

    def memory_side(self, key, value=None):
        e = self.embed_memory(key, value)
        return e if self.kind == "attention" else unit(e)

    def candidate_score(self, q, y):
        """q [B, dim], decoded coarse intentions y [B, L, 2] -> [B, L]; zeros without a
        candidate head."""
        if not self.candidate_hidden:
            return jnp.zeros(y.shape[:-1], y.dtype)
        w = self.candidate_w.weights()
        a = affine(w[0]._replace(w=w[0].w[:self.dim]), q)[:, None]     # the query part once
        h = jax.nn.relu(a + y.astype(a.dtype) @ w[0].w[self.dim:])
        return self.candidate_gate * mlp(w, h, first=1)[..., 0]

    def __call__(self, q, key, value=None, y=None):
        s = (self.query_side(q)[:, None] * self.memory_side(key, value)).sum(-1)
        return s if y is None else s + self.candidate_score(q, y)
