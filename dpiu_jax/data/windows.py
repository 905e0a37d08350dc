"""The sample rule, in one place: rows of one file -> fixed-length windows -> samples.

Rules (each has a test in tests/test_data.py):
  * Frame step: per file, the most common positive difference of consecutive unique frames
    (ETH-UCY 10, SDD 12, ApolloScape 1). A file with a single frame has no windows.
  * Duplicate rows (same frame and id): identical values -> the repeat is dropped;
    different values -> DataError naming both lines (we never guess which one is right).
  * A window starts at every annotated frame f of an agent; the agent is a sample if it is
    annotated at every one of f, f+step, ..., f+(T-1)*step, T = t_obs + t_pred. So a track with
    a gap (a missing frame, or frames off the step grid) is split there: no window spans it.
  * Neighbours: the other samples of the same group (ETH-UCY / ApolloScape / synthetic: the
    agents complete in the same window, i.e. the same start frame; SDD: the PECNet group),
    the `max_neighbors` nearest at the last observed step first (ties: file order), padded
    with zeros and mask False. `nbr_count` keeps the number found before the cap.

Shapes: R rows, S windows, T = t_obs + t_pred, N = max_neighbors.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from dpiu_jax.data.errors import DataError, Table


@dataclasses.dataclass(frozen=True)
class Tracks:
    """The annotated points of one file.

    Attributes:
      path: the source file (for error messages).
      frame: [R] float64; agent: [R] float64 ids; xy: [R, 2] float64;
      agent_type: [R] int32 (0 where the format has none); line: [R] int64 source lines.
    """
    path: str
    frame: np.ndarray
    agent: np.ndarray
    xy: np.ndarray
    agent_type: np.ndarray
    line: np.ndarray

    def take(self, idx: np.ndarray) -> "Tracks":
        return Tracks(self.path, self.frame[idx], self.agent[idx], self.xy[idx],
                      self.agent_type[idx], self.line[idx])


def tracks_from_table(table: Table, frame: int, agent: int, x: int, y: int,
                      agent_type: int | None = None) -> Tracks:
    """Pick the columns (0-based) of a `Table`."""
    v = table.values
    at = (np.zeros(len(v), np.int32) if agent_type is None
          else v[:, agent_type].astype(np.int32))
    return Tracks(table.path, v[:, frame].copy(), v[:, agent].copy(),
                  np.ascontiguousarray(v[:, [x, y]]), at, table.lines.copy())


def dedupe(tr: Tracks) -> Tracks:
    """Sort by (agent, frame, line) and resolve duplicate (frame, agent) rows (see module rules)."""
    order = np.lexsort((tr.line, tr.frame, tr.agent))
    tr = tr.take(order)
    if len(tr.frame) < 2:
        return tr
    same = (tr.agent[1:] == tr.agent[:-1]) & (tr.frame[1:] == tr.frame[:-1])
    if not same.any():
        return tr
    # compare every repeat with the first row of its run
    run_start = np.maximum.accumulate(np.where(np.concatenate([[True], ~same]),
                                               np.arange(len(tr.frame)), 0))
    rep = np.flatnonzero(np.concatenate([[False], same]))
    first = run_start[rep]
    conflict = np.any(tr.xy[rep] != tr.xy[first], axis=1) | (tr.agent_type[rep] != tr.agent_type[first])
    if conflict.any():
        k = int(np.flatnonzero(conflict)[0])
        r, f = rep[k], first[k]
        raise DataError(
            f"conflicting duplicate of line {tr.line[f]} (frame {tr.frame[r]:g}, id {tr.agent[r]:g}):"
            f" ({tr.xy[f, 0]:g}, {tr.xy[f, 1]:g}) vs ({tr.xy[r, 0]:g}, {tr.xy[r, 1]:g})",
            tr.path, int(tr.line[r]))
    keep = np.ones(len(tr.frame), bool)
    keep[rep] = False
    return tr.take(np.flatnonzero(keep))


def frame_step(frames: np.ndarray) -> float | None:
    """Most common positive difference of consecutive unique frames (smallest on ties); None if < 2 frames."""
    uniq = np.unique(frames)
    if len(uniq) < 2:
        return None
    diffs = np.round(np.diff(uniq), 6)
    values, counts = np.unique(diffs, return_counts=True)
    return float(values[np.argmax(counts)])


@dataclasses.dataclass(frozen=True)
class Windows:
    """The complete T-step windows of one file.

    Attributes:
      traj: [S, T, 2] float64 positions; agent: [S] ids; start_frame: [S] first frames;
      agent_type: [S] int32 (type at the last observed step); line: [S] source line of the
      first step; step: the file's frame step (None: no windows possible).
    """
    traj: np.ndarray
    agent: np.ndarray
    start_frame: np.ndarray
    agent_type: np.ndarray
    line: np.ndarray
    step: float | None

    def __len__(self) -> int:
        return int(self.traj.shape[0])


def find_windows(tr: Tracks, t_obs: int, t_pred: int) -> Windows:
    """Every (agent, start frame) annotated at all T consecutive frame steps. Vectorised.

    Order of the windows: by agent id, then start frame.
    """
    T = t_obs + t_pred
    tr = dedupe(tr)
    step = frame_step(tr.frame)
    n = len(tr.frame)
    if step is None or n < T:
        idx = np.zeros((0,), np.int64)
    else:
        ok = (tr.agent[1:] == tr.agent[:-1]) & np.isclose(tr.frame[1:] - tr.frame[:-1], step,
                                                          rtol=0.0, atol=1e-6)
        csum = np.concatenate([[0], np.cumsum(ok)])
        starts = np.arange(n - T + 1)
        idx = starts[(csum[starts + T - 1] - csum[starts]) == T - 1]
    rows = idx[:, None] + np.arange(T)[None, :]                     # [S, T]
    return Windows(traj=tr.xy[rows].reshape(len(idx), T, 2), agent=tr.agent[idx],
                   start_frame=tr.frame[idx], agent_type=tr.agent_type[rows[:, t_obs - 1]],
                   line=tr.line[idx], step=step)


def nearest_in_group(group: np.ndarray, pos: np.ndarray, max_neighbors: int
                     ) -> tuple[np.ndarray, np.ndarray]:
    """For each sample, the other samples of its group, nearest first.

    Args:
      group: [S] int group labels; pos: [S, 2] positions (the last observed step).
    Returns:
      idx: [S, N] int64 sample indices, -1 where padded; count: [S] int32 group size - 1.
    """
    S, N = len(group), max_neighbors
    if S == 0:
        return np.zeros((0, N), np.int64), np.zeros((0,), np.int32)
    _, gid = np.unique(group, return_inverse=True)
    order = np.argsort(gid, kind="stable")
    sizes = np.bincount(gid)
    first = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    rank = np.empty(S, np.int64)
    rank[order] = np.arange(S) - first[gid[order]]
    members = -np.ones((len(sizes), int(sizes.max())), np.int64)
    members[gid, rank] = np.arange(S)
    cand = members[gid]                                               # [S, Gmax]
    valid = (cand >= 0) & (cand != np.arange(S)[:, None])
    d = np.linalg.norm(pos[np.maximum(cand, 0)] - pos[:, None, :], axis=-1)
    d = np.where(valid, d, np.inf)
    srt = np.argsort(d, axis=1, kind="stable")[:, :N]
    idx = np.take_along_axis(cand, srt, axis=1)
    idx = np.where(np.take_along_axis(valid, srt, axis=1), idx, -1)
    if idx.shape[1] < N:
        idx = np.concatenate([idx, -np.ones((S, N - idx.shape[1]), np.int64)], axis=1)
    return idx, valid.sum(axis=1).astype(np.int32)


def sample_arrays(win: Windows, nbr_idx: np.ndarray, nbr_count: np.ndarray, t_obs: int,
                  scene: int) -> dict[str, np.ndarray]:
    """The `Samples` arrays of one file. Neighbour trajectories are index-aligned by step."""
    mask = nbr_idx >= 0
    nb = win.traj[np.maximum(nbr_idx, 0)] * mask[:, :, None, None]    # [S, N, T, 2]
    return dict(obs=win.traj[:, :t_obs], fut=win.traj[:, t_obs:],
                nbr=nb[:, :, :t_obs], nbr_fut=nb[:, :, t_obs:], nbr_mask=mask,
                agent_type=win.agent_type, scene=np.full(len(win), scene, np.int32),
                agent_id=win.agent, start_frame=win.start_frame, nbr_count=nbr_count)


def same_window_neighbours(win: Windows, t_obs: int, max_neighbors: int
                           ) -> tuple[np.ndarray, np.ndarray]:
    """ETH-UCY / ApolloScape / synthetic / own-tracks neighbour rule: the agents complete in
    the same window (the same start frame), nearest at the last observed step first
    (`nearest_in_group`): idx [S, N] (-1 where padded), count [S]."""
    return nearest_in_group(win.start_frame, win.traj[:, t_obs - 1], max_neighbors)


def same_window_samples(tr: Tracks, t_obs: int, t_pred: int, max_neighbors: int,
                        scene: int) -> dict[str, np.ndarray]:
    """ETH-UCY / ApolloScape / synthetic rule: neighbours = agents complete in the same window."""
    win = find_windows(tr, t_obs, t_pred)
    idx, count = same_window_neighbours(win, t_obs, max_neighbors)
    return sample_arrays(win, idx, count, t_obs, scene)
