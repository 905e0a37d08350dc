"""Argument parsing and error reporting shared by train.py and evaluate.py."""
from __future__ import annotations

import sys
from contextlib import contextmanager

from dpiu_jax.data import DataError
from dpiu_jax.train.checkpoint import CheckpointError


@contextmanager
def clear_errors():
    """Turn expected failures (bad data, bad checkpoint, bad config) into one message and exit 2.
    Also quiets orbax's absl progress warnings, which a user cannot act on."""
    import logging
    logging.getLogger("absl").setLevel(logging.ERROR)
    try:
        yield
    except (DataError, CheckpointError, FileNotFoundError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
    except KeyboardInterrupt:
        print("interrupted; run the same command again to resume from the last checkpoint",
              file=sys.stderr)
        sys.exit(130)
