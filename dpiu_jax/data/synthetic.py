"""Built-in synthetic dataset: goal-directed walkers that avoid each other.

Units: meters, one step = 0.4 s. Each scene has `DataConfig.synthetic_agents` agents that
start on a circle of radius 4-7 m around the origin and head for a goal roughly across it, at
a preferred speed of 0.35-0.65 m/step (~0.9-1.6 m/s), with a soft exponential repulsion
between agents (computed one step ahead, with a sideways part so that they sidestep),
velocity smoothing and small noise; they slow down on arrival. Each scene is
simulated for exactly t_obs + t_pred steps (frames 0..T-1, step 1) and goes through the same
window rule as the benchmark files, so every agent is one sample and its neighbours are the
other agents of its scene. `DataConfig.synthetic_scenes` scenes per split; train / val / test
use different seeds (`SEEDS`). Fully deterministic (numpy PCG64).
"""
from __future__ import annotations

import hashlib

import numpy as np

from dpiu_jax.config import DataConfig
from dpiu_jax.data import samples as samples_lib
from dpiu_jax.data import windows

SEEDS = {"train": 20240, "val": 20241, "test": 20242}
REPULSION = 0.8      # m/step at zero distance
REPULSION_RANGE = 0.6  # m
SIDESTEP = 0.5       # tangential part of the repulsion (agents pass each other on the right)
ANTICIPATION = 1.0   # steps: repulsion acts on the positions predicted this far ahead
SMOOTHING = 0.5      # weight of the previous velocity
NOISE = 0.02         # m/step


def simulate(num_scenes: int, num_agents: int, num_steps: int, seed: int) -> np.ndarray:
    """Positions [num_scenes, num_steps, num_agents, 2] (meters)."""
    rng = np.random.default_rng(seed)
    S, A = num_scenes, num_agents
    radius = rng.uniform(4.0, 7.0, (S, 1))
    ang = (2 * np.pi * np.arange(A) / A + rng.uniform(-0.3, 0.3, (S, A))
           + rng.uniform(0, 2 * np.pi, (S, 1)))
    pos = radius[..., None] * np.stack([np.cos(ang), np.sin(ang)], -1)
    gang = ang + np.pi + rng.uniform(-0.6, 0.6, (S, A))
    grad = radius * rng.uniform(0.8, 1.2, (S, A))
    goal = grad[..., None] * np.stack([np.cos(gang), np.sin(gang)], -1)
    v0 = rng.uniform(0.35, 0.65, (S, A))

    def desired(p):
        to_goal = goal - p
        dist = np.linalg.norm(to_goal, axis=-1, keepdims=True)
        return to_goal / np.maximum(dist, 1e-9) * np.minimum(v0[..., None], dist)

    vel = desired(pos)
    out = np.empty((S, num_steps, A, 2))
    out[:, 0] = pos
    eye = np.eye(A, dtype=bool)
    for t in range(1, num_steps):
        ahead = pos + ANTICIPATION * vel
        diff = ahead[:, :, None, :] - ahead[:, None, :, :]             # [S, A, A, 2]
        dist = np.linalg.norm(diff, axis=-1)
        mag = np.where(eye, 0.0, REPULSION * np.exp(-dist / REPULSION_RANGE))
        unit = diff / np.maximum(dist, 1e-9)[..., None]
        push = unit + SIDESTEP * np.stack([unit[..., 1], -unit[..., 0]], axis=-1)
        rep = (mag[..., None] * push).sum(axis=2)
        vel = SMOOTHING * vel + (1 - SMOOTHING) * (desired(pos) + rep)
        vel = vel + rng.normal(0.0, NOISE, vel.shape)
        speed = np.linalg.norm(vel, axis=-1, keepdims=True)
        vel = vel * np.minimum(1.0, 1.6 * v0[..., None] / np.maximum(speed, 1e-9))
        pos = pos + vel
        out[:, t] = pos
    return out


def load(split: str, cfg: DataConfig) -> samples_lib.Samples:
    """The synthetic split (`train`, `val` or `test`)."""
    T = cfg.t_obs + cfg.t_pred
    seed = SEEDS[split]
    traj = simulate(cfg.synthetic_scenes, cfg.synthetic_agents, T, seed)
    S, _, A, _ = traj.shape
    frame = np.repeat(np.arange(T, dtype=np.float64), A)
    agent = np.tile(np.arange(A, dtype=np.float64), T)
    parts, names = [], []
    for k in range(S):
        tracks = windows.Tracks(path=f"synthetic/{split}/scene_{k:03d}", frame=frame, agent=agent,
                                xy=traj[k].reshape(T * A, 2), agent_type=np.zeros(T * A, np.int32),
                                line=np.arange(1, T * A + 1, dtype=np.int64))
        parts.append(windows.same_window_samples(tracks, cfg.t_obs, cfg.t_pred,
                                                 cfg.max_neighbors, scene=k))
        names.append(f"scene_{k:03d}")
    digest = hashlib.sha256(np.ascontiguousarray(traj).tobytes()).hexdigest()[:16]
    ident = dict(dataset="synthetic", split=split, seed=seed,
                 files=[(f"synthetic/{split}", digest, S * T * A)])
    return samples_lib.build(parts, scene_names=names, units="m", identity=ident,
                             t_obs=cfg.t_obs, t_pred=cfg.t_pred, max_neighbors=cfg.max_neighbors)
