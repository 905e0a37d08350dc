"""Learnable memory addresser F_add (eq. 10, method-notes §2.3), three score kinds.

Every kind splits the score of a query q against a memory item (key k, value f_fut) into a
query side phi_q(q) and a memory side phi_m(k, f_fut), joined per candidate by `pair_score`, so
the memory side of a whole bank is computed once per model (`model.prepare_banks`) and a query
costs one gather and a small join per candidate:

- "cosine" (MemoNet): phi_q = unit(W_q q), phi_m = unit(W_m k); s = <phi_q, phi_m> in [-1, 1].
- "scaled": the cosine times a learned exp(log_scale) (an inverse temperature), unbounded,
  so the inclination softmax of eq. 13 can be as sharp as training makes it.
- "attention" ("MLP structures with attention mechanisms", Section III-D): the scaled cosine
  plus an additive-attention MLP over the query and the item's past *and future* features,
  s = scaled cosine + g a([q; k; f_fut]), a = an MLP whose first layer is split by rows,
  A_q q + A_m [k; f_fut] + b (the memory half a column block of phi_m), then ReLU and
  `attention_hidden` layers to one logit; g a learned gate, 0 at initialisation. It sees the
  stored future, from which the decoder makes the coarse intention (eq. 11), so it can rank
  the items *before* they are decoded; the chain stage trains it (`train.stages.chain_terms`).
  The pseudo-label stage (§3.1) trains the cosine part alone (`pair_score(attend=False)`).

With `candidate_hidden`, a further MLP scores each *decoded* coarse intention y (eq. 11) given
the query, g([q; y]) times a learned gate (0 at initialisation, so a trained addresser starts
unchanged), added to the inclination's logits after decoding (`candidate_score`): it can judge
an endpoint against the observed motion, which the key-and-value score cannot see.
"""
from __future__ import annotations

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
    """Two MLPs W_q, W_m [dim -> dim] (+ for "attention" the split first layer A_q [dim -> H],
    A_m [dim + value_dim -> H] of an MLP `attention_hidden` -> 1, and its gate).

    - `query_side(q [..., dim]) -> [..., S]`, `memory_side(key [..., dim], value [...,
      value_dim]) -> [..., S]` (S = dim, + H for "attention"), `pair_score(qs [B, S], ms
      [B, P, S]) -> [B, P]`: the score's two halves and their join (module docstring).
    - `__call__(q [B, dim], key [B, P, dim], value [B, P, value_dim]) -> scores [B, P]`.
    - `embed_query`, `embed_memory`: W_q q, W_m key (the warm-up stage's identity target).
    """
    dim: int
    hidden: Sequence[int] = (128, 128)
    kind: str = "cosine"
    value_dim: int = 0
    candidate_hidden: Sequence[int] = ()
    attention_hidden: Sequence[int] = (64, 64)

    def setup(self):
        if self.kind not in KINDS:
            raise ValueError(f"model.addresser must be one of {KINDS}, not {self.kind!r}")
        self.query_w = MLP(self.dim, tuple(self.hidden), self.dim)
        self.memory_w = MLP(self.dim, tuple(self.hidden), self.dim)
        if self.kind != "cosine":
            self.log_scale = self.param("log_scale", nn.initializers.zeros_init(), ())
        if self.kind == "attention":
            if not self.attention_hidden:
                raise ValueError("Addresser.attention_hidden must name at least one layer")
            self.attention_w = MLP(2 * self.dim + self.value_dim, tuple(self.attention_hidden), 1)
            self.attention_gate = self.param("attention_gate", nn.initializers.zeros_init(), ())
        if self.candidate_hidden:
            self.candidate_w = MLP(self.dim + 2, tuple(self.candidate_hidden), 1)
            self.candidate_gate = self.param("candidate_gate", nn.initializers.zeros_init(), ())

    def embed_query(self, q):
        return self.query_w(q)

    def embed_memory(self, key, value=None):
        return self.memory_w(key)

    def query_side(self, q):
        e = unit(self.query_w(q))
        if self.kind == "cosine":
            return e
        e = jnp.exp(self.log_scale) * e
        if self.kind == "scaled":
            return e
        w = self.attention_w.weights()[0]
        return jnp.concatenate([e, q @ w.w[:self.dim]], -1)

    def memory_side(self, key, value=None):
        e = unit(self.memory_w(key))
        if self.kind != "attention":
            return e
        w = self.attention_w.weights()[0]
        a = affine(w._replace(w=w.w[self.dim:]), jnp.concatenate([key, value.astype(key.dtype)], -1))
        return jnp.concatenate([e, a], -1)

    def pair_score(self, qs, ms, contract: bool = False, attend: bool = True):
        """The score of query sides qs [B, S] with the memory sides ms [B, P, S] of their
        candidates -> [B, P]: the (scaled) cosine as a product and a sum over its D columns
        (`contract`: one einsum instead, equal up to round-off, whose gradient is about half
        as costly), for "attention" plus the gated attention MLP over the rest (`attend`)."""
        d = self.dim
        qd, md = (qs, ms) if self.kind != "attention" else (qs[..., :d], ms[..., :d])
        s = jnp.einsum("bd,bpd->bp", qd, md) if contract else (qd[:, None] * md).sum(-1)
        if self.kind != "attention" or not attend:
            return s
        h = jax.nn.relu(qs[:, None, d:] + ms[..., d:])
        return s + self.attention_gate * mlp(self.attention_w.weights(), h, first=1)[..., 0]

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
        s = self.pair_score(self.query_side(q), self.memory_side(key, value))
        return s if y is None else s + self.candidate_score(q, y)
