"""Data-parallel training with `jax.sharding` (practices.md B5, recipe (a)).

An **Auto** mesh with a single axis "data": every batch is split along its leading (row)
axis with `NamedSharding(mesh, P("data"))`, every state / parameter / bank is replicated with
`NamedSharding(mesh, P())`, and plain `jax.jit` partitions the step (the gradient all-reduce
is inserted by the compiler). The default Explicit mesh is avoided on purpose: Linen's RNN
carries and Dense backward passes fail under it (B5).

Multi-process (`jax.distributed`): the mesh spans the devices of every process. Each process
builds the same global batch (host numpy) and contributes only the rows of its own devices
(`jax.make_array_from_callback`); replicated values are assembled the same way, so every
process must pass identical host values. Results that a process needs on the host (per-row
eval outputs) are gathered with `to_host`.

    mesh = make_mesh(4)
    state = replicate(state, mesh)
    state, loss = jax.jit(step)(state, shard_batch(batch, mesh), replicate(key, mesh))
"""
from __future__ import annotations

from typing import Any, Callable

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec as P

from dpiu_jax.batch import Batch

AXIS = "data"


def initialize_distributed(coordinator: str | None, num_processes: int | None,
                           process_id: int | None, timeout_s: int = 300) -> None:
    """`jax.distributed.initialize`, only when a coordinator (or several processes) is given.
    Must run before any other JAX operation."""
    if coordinator is None and (num_processes or 1) <= 1:
        return
    if coordinator is None or num_processes is None or process_id is None:
        raise ValueError("multi-process training needs --coordinator HOST:PORT, "
                         "--num-processes P and --process-id I together")
    if not 0 <= process_id < num_processes:
        raise ValueError(f"--process-id {process_id} is outside [0, {num_processes})")
    jax.distributed.initialize(coordinator_address=coordinator, num_processes=num_processes,
                               process_id=process_id, initialization_timeout=timeout_s)


def is_main_process() -> bool:
    """True on process 0: the only one that writes logs, metrics and checkpoint files."""
    return jax.process_index() == 0


def make_mesh(n: int | None = None, devices=None) -> Mesh:
    """A 1-D Auto mesh named "data" over the first `n` devices (default: all, global)."""
    devs = list(jax.devices() if devices is None else devices)
    n = len(devs) if n is None else int(n)
    if n < 1:
        raise ValueError(f"need at least one device, got n={n}")
    if n > len(devs):
        raise ValueError(f"asked for {n} devices but only {len(devs)} are visible "
                         f"({jax.default_backend()}); on CPU simulate more with "
                         f"XLA_FLAGS=--xla_force_host_platform_device_count={n}")
    if jax.process_count() > 1 and n != len(devs):
        raise ValueError(f"with {jax.process_count()} processes the mesh must use all "
                         f"{len(devs)} global devices, not {n}")
    return jax.make_mesh((n,), (AXIS,), axis_types=(jax.sharding.AxisType.Auto,),
                         devices=devs[:n])


def _is_key(x) -> bool:
    return isinstance(x, jax.Array) and jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key)


def _place(x, sharding: NamedSharding):
    """One leaf onto `sharding`; a no-op when it already lives there."""
    if isinstance(x, jax.Array) and (x.sharding == sharding or
                                     x.sharding.is_equivalent_to(sharding, x.ndim)):
        return x
    if _is_key(x):
        impl = jax.random.key_impl(x)
        return jax.random.wrap_key_data(_place(jax.random.key_data(x), sharding), impl=impl)
    if not isinstance(x, (jax.Array, np.ndarray, np.generic, int, float, bool)):
        return x
    if jax.process_count() == 1:
        return jax.device_put(x, sharding)
    host = np.asarray(x)               # identical on every process (see module docstring)
    return jax.make_array_from_callback(host.shape, sharding, lambda idx: host[idx])


def replicate(tree: Any, mesh: Mesh) -> Any:
    """Every array leaf of `tree` replicated on all devices of `mesh` (P())."""
    s = NamedSharding(mesh, P())
    return jax.tree.map(lambda x: _place(x, s), tree)


def shard_batch(batch: Any, mesh: Mesh) -> Any:
    """Split every array leaf of `batch` along its leading axis over the "data" axis.

    Raises ValueError if the leading size is not a multiple of the number of devices.
    """
    n = mesh.shape[AXIS]
    s = NamedSharding(mesh, P(AXIS))

    def one(x):
        shape = np.shape(x)
        if not shape:
            raise ValueError("shard_batch needs arrays with a leading batch axis, got a scalar")
        if shape[0] % n:
            raise ValueError(f"batch size {shape[0]} is not divisible by the {n} devices of the "
                             f"mesh; choose train.batch_size as a multiple of {n}")
        return _place(x, s)

    return jax.tree.map(one, batch)


def to_host(tree: Any) -> Any:
    """numpy copies of every array leaf; arrays spread over other processes are gathered."""
    def one(x):
        if not isinstance(x, jax.Array):
            return x
        if x.is_fully_addressable or x.is_fully_replicated:
            return np.asarray(x)
        from jax.experimental import multihost_utils
        return np.asarray(multihost_utils.process_allgather(x, tiled=True))
    return jax.tree.map(one, tree)


def _per_row(a) -> bool:
    return isinstance(a, Batch) or getattr(type(a), "per_row", False)


def data_parallel(fn: Callable, mesh: Mesh, gather: bool = False) -> Callable:
    """Wrap a jitted fn: `Batch` arguments (and per-row ones: a class attribute `per_row`,
    e.g. `stages.Frozen`) are sharded, every other argument replicated;
    with `gather`, the outputs come back as host numpy (for per-row eval outputs)."""
    def wrapped(*args):
        placed = [shard_batch(a, mesh) if _per_row(a) else replicate(a, mesh) for a in args]
        out = fn(*placed)
        return to_host(out) if gather else out
    wrapped.__wrapped__ = fn
    return wrapped


__all__ = ["AXIS", "initialize_distributed", "is_main_process", "make_mesh", "replicate",
           "shard_batch", "to_host", "data_parallel"]
