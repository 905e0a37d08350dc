"""Plots of scenes: past, ground truth, K predicted trajectories, intentions shaded by
probability (the paper's Fig. 5 and 7). Returns matplotlib figures; saving is the caller's."""
from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def plot_scene(obs, fut, nbr, nbr_mask, traj, intentions, probs, title: str = ""):
    """obs [T_obs, 2], fut [T_pred, 2], nbr [N, T_obs, 2], nbr_mask [N], traj [K, T_pred, 2],
    intentions [K, 2], probs [K] (world units) -> matplotlib Figure."""
    fig, ax = plt.subplots(figsize=(5, 5), dpi=100)
    for j in np.flatnonzero(nbr_mask):
        ax.plot(nbr[j, :, 0], nbr[j, :, 1], color="0.7", lw=1)
    p = np.asarray(probs) / max(float(np.max(probs)), 1e-12)
    for kk in range(traj.shape[0]):
        line = np.concatenate([obs[-1:], traj[kk]], 0)
        ax.plot(line[:, 0], line[:, 1], color="tab:orange", lw=0.8, alpha=0.3 + 0.7 * p[kk])
    ax.scatter(intentions[:, 0], intentions[:, 1], c=p, cmap="Reds", vmin=0, vmax=1, s=30,
               edgecolors="k", linewidths=0.3, zorder=3, label="intentions (shade = prob.)")
    ax.plot(obs[:, 0], obs[:, 1], "o-", color="tab:blue", ms=3, label="past")
    gt = np.concatenate([obs[-1:], fut], 0)
    ax.plot(gt[:, 0], gt[:, 1], "o-", color="tab:green", ms=3, label="ground truth")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=7, loc="best")
    ax.set_title(title, fontsize=8)
    fig.tight_layout()
    return fig


def save_scenes(out_dir, samples, preds, n: int, prefix: str) -> list[str]:
    """Write PNGs of n evenly spaced samples; returns their paths."""
    from pathlib import Path
    traj, ints, probs = preds
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for i in np.linspace(0, len(samples) - 1, n).astype(int):
        fig = plot_scene(samples.obs[i], samples.fut[i], samples.nbr[i], samples.nbr_mask[i],
                         traj[i], ints[i], probs[i], title=f"{prefix} sample {i}")
        path = out / f"{prefix}_{i:05d}.png"
        fig.savefig(path)
        plt.close(fig)
        paths.append(str(path))
    return paths
