"""One training process per workdir: an advisory lock on `<workdir>/train.lock`.

The lock is `fcntl.flock` on an open file, so the kernel drops it when its process ends in any
way (a SIGKILL included): a lock left by a dead process is simply taken over. The file holds
the owner's PID and command line, so a refused second process can say who is running.
"""
from __future__ import annotations

import fcntl
import os
import sys
from pathlib import Path

from dpiu_jax.checkpoint import CheckpointError

LOCK_NAME = "train.lock"
_held: dict[Path, int] = {}      # workdir -> fd, for the locks this process holds


class WorkdirBusy(CheckpointError):
    """Another live process is training in this workdir."""


def acquire(workdir: str | os.PathLike) -> None:
    """Take the workdir's lock or raise `WorkdirBusy` naming the process that holds it.
    Taking it again in the process that holds it is a no-op."""
    workdir = Path(workdir).absolute()
    if workdir in _held:
        return
    path = workdir / LOCK_NAME
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        owner = os.pread(fd, 4096, 0).decode(errors="replace").strip() or "unknown"
        os.close(fd)
        raise WorkdirBusy(f"{workdir} is in use by another training process ({owner}); wait "
                          "for it to end or pass another --workdir") from None
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"pid {os.getpid()}: {' '.join(sys.argv)[:300]}\n".encode(), 0)
    _held[workdir] = fd


def release(workdir: str | os.PathLike) -> None:
    """Drop the lock this process holds on `workdir` (nothing if it holds none)."""
    fd = _held.pop(Path(workdir).absolute(), None)
    if fd is not None:
        os.ftruncate(fd, 0)
        fcntl.flock(fd, fcntl.LOCK_UN)
        os.close(fd)
