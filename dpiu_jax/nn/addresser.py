"""Learnable memory addresser F_add (eq. 10, method-notes §2.3)."""
from __future__ import annotations

from typing import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp

from dpiu_jax.nn.layers import MLP


def cosine(a: jax.Array, b: jax.Array, eps: float = 1e-8) -> jax.Array:
    """Cosine similarity over the last axis, broadcasting the leading ones."""
    a = a / jnp.maximum(jnp.linalg.norm(a, axis=-1, keepdims=True), eps)
    b = b / jnp.maximum(jnp.linalg.norm(b, axis=-1, keepdims=True), eps)
    return (a * b).sum(-1)


class Addresser(nn.Module):
    """Two MLPs W_q, W_m over memory keys of width `dim`; score = cos(W_q(query), W_m(key)).

    `__call__(query [B, D], mem [B, P, D]) -> scores [B, P]`; `embed_query`, `embed_memory`
    expose the two halves (the memory half can be precomputed for a whole bank).
    """
    dim: int
    hidden: Sequence[int] = (128, 128)

    def setup(self):
        self.query_w = MLP(self.dim, tuple(self.hidden), self.dim)
        self.memory_w = MLP(self.dim, tuple(self.hidden), self.dim)

    def embed_query(self, q):
        return self.query_w(q)

    def embed_memory(self, m):
        return self.memory_w(m)

    def __call__(self, q, mem):
        return cosine(self.query_w(q)[:, None], self.memory_w(mem))
