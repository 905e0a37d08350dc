"""The one padded layout that every dataset produces and the model consumes (`Batch`), and
what the model returns (`Prediction`).

All arrays are in the dataset's world units (meters or pixels), absolute coordinates.
Shapes are static per dataset (B = batch size, N = `DataConfig.max_neighbors`), so the
jitted functions compile once.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np


class Batch(NamedTuple):
    """A batch of target agents with their neighbours.

    Attributes:
      obs: [B, T_obs, 2] float32, observed past of the target.
      fut: [B, T_pred, 2] float32, ground-truth future (never a model input).
      nbr: [B, N, T_obs, 2] float32, observed past of up to N neighbours (zeros where masked).
      nbr_mask: [B, N] bool, valid neighbours.
      mask: [B] bool, real (not padding) targets.
      agent_type: [B] int32, object type (ApolloScape 1-5; 0 elsewhere).
    """
    obs: np.ndarray
    fut: np.ndarray
    nbr: np.ndarray
    nbr_mask: np.ndarray
    mask: np.ndarray
    agent_type: np.ndarray


class Prediction(NamedTuple):
    """What `model.predict` returns. traj: [B, K, T_pred, 2] world coordinates; intentions:
    [B, K, 2] world; probs: [B, K]."""
    traj: np.ndarray
    intentions: np.ndarray
    probs: np.ndarray
