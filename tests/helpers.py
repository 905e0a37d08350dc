"""Shared test utilities: tiny config and small batches."""
from __future__ import annotations

import contextlib
import http.server
import re
import sys
import threading
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from dpiu_jax import configs
from dpiu_jax.batch import Batch  # noqa: E402


def tiny_config():
    return configs.load("test")


def random_model(cfg=None, seed: int = 0):
    """(cfg, params, banks): the tiny test config (or `cfg`) with random parameters (shapes from
    eval_shape: no eager init) and random full banks, for tests that need no training."""
    import jax

    from dpiu_jax import memory, model
    cfg = cfg or tiny_config()
    rng = np.random.default_rng(seed)
    shapes = jax.eval_shape(lambda key: model.init_params(key, cfg), jax.random.key(0))
    params = jax.tree.map(lambda s: rng.normal(0, 0.3, s.shape).astype(s.dtype), shapes)
    f, cap = cfg.model.feat_dim, cfg.memory.capacity
    banks = tuple(memory.Bank(*(rng.normal(0, 1, (cap, d)).astype(np.float32)
                                for d in (2 * f, f, 2, 2)), np.ones(cap, bool))
                  for _ in cfg.model.windows)
    return cfg, params, banks


def random_batch(rng: np.random.Generator, b=5, n=4, t_obs=8, t_pred=12, n_valid=None) -> Batch:
    steps = rng.normal(0.4, 0.1, (b, 1, 2)) + rng.normal(0, 0.05, (b, t_obs + t_pred, 2))
    traj = np.cumsum(steps, 1) + rng.uniform(-5, 5, (b, 1, 2))
    nbr = traj[:, None, :t_obs] + rng.normal(0, 1.5, (b, n, 1, 2))
    mask = np.ones((b, n), bool)
    if n_valid is not None:
        mask[:, n_valid:] = False
        nbr = nbr * mask[..., None, None]
    return Batch(obs=traj[:, :t_obs].astype(np.float32), fut=traj[:, t_obs:].astype(np.float32),
                 nbr=nbr.astype(np.float32), nbr_mask=mask, mask=np.ones((b,), bool),
                 agent_type=np.zeros((b,), np.int32))


def largest_data_file(checkpoint_dir: Path) -> Path:
    """The largest array data file (orbax's `.../d/<hash>`) of a checkpoint directory."""
    return max((p for p in Path(checkpoint_dir).rglob("*") if p.is_file() and p.parent.name == "d"),
               key=lambda p: p.stat().st_size)


def xor_middle(path: Path, n: int = 300) -> None:
    """Damage a file as a bad disk or copy would: XOR `n` bytes in its middle with 0x5A."""
    raw = bytearray(Path(path).read_bytes())
    mid = len(raw) // 2
    for i in range(mid, mid + n):
        raw[i] ^= 0x5A
    Path(path).write_bytes(bytes(raw))


class RangeHandler(http.server.BaseHTTPRequestHandler):
    def do_GET(self):  # noqa: N802
        srv, rng = self.server, self.headers.get("Range")
        data = srv.files.get(self.path)
        if data is None:
            srv.log.append((self.path, rng, 404, 0))
            self.send_error(404)
            return
        start = int(re.fullmatch(r"bytes=(\d+)-", rng)[1]) if rng and srv.honour_range else 0
        if start >= len(data) > 0:
            srv.log.append((self.path, rng, 416, 0))
            self.send_response(416)
            self.send_header("Content-Range", f"bytes */{len(data)}")
            self.send_header("Content-Length", "0")
            self.end_headers()
            return
        status = 206 if start else 200
        self.send_response(status)
        if start:
            self.send_header("Content-Range", f"bytes {start}-{len(data) - 1}/{len(data)}")
        self.send_header("Content-Length", str(len(data) - start))
        self.end_headers()
        end = min(len(data), start + srv.cut.pop(self.path, len(data)))  # cut: drops once
        self.wfile.write(data[start:end])
        self.close_connection = end < len(data)
        srv.log.append((self.path, rng, status, end - start))

    def log_message(self, *args):
        pass


@contextlib.contextmanager
def local_server(files: dict[str, bytes] | None = None):
    """An HTTP server on 127.0.0.1 (random port) serving `files` ({url path: bytes}) with
    `RangeHandler`, stopped on exit; `.url`, `.files`, `.log`, `.cut`, `.honour_range`."""
    srv = http.server.ThreadingHTTPServer(("127.0.0.1", 0), RangeHandler)
    srv.files, srv.log, srv.cut, srv.honour_range = dict(files or {}), [], {}, True
    srv.url = f"http://127.0.0.1:{srv.server_address[1]}"
    thread = threading.Thread(target=srv.serve_forever, args=(0.02,), daemon=True)
    thread.start()
    try:
        yield srv
    finally:
        srv.shutdown()
        srv.server_close()
        thread.join()
