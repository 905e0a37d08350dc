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


def plot_forecast(scene, forecast, history: float | None = None, title: str = ""):
    """A scene's tracks up to the forecast frame and every forecast agent's K futures.

    Args:
      scene: `data.tracks.SceneTracks` (its own units); forecast: `data.tracks.SceneForecast`
        of it (`Predictor.predict_tracks`).
      history: frames of past drawn before `forecast.at` (None: twice the observed window).
    Returns a matplotlib Figure: the tracks in grey, the observed windows in blue, the futures
    in orange (opacity by probability), the intentions shaded by probability.
    """
    fig, ax = plt.subplots(figsize=(6, 6), dpi=100)
    at = forecast.at
    span = 2 * (forecast.past_frames[-1] - forecast.past_frames[0]) if history is None else history
    seen = (scene.frame <= at) & (scene.frame >= at - span)
    for aid in np.unique(scene.agent[seen]):
        rows = seen & (scene.agent == aid)
        order = np.argsort(scene.frame[rows])
        xy = scene.xy[rows][order]
        ax.plot(xy[:, 0], xy[:, 1], color="0.75", lw=0.8)
    for aid, f in forecast.items():
        p = np.asarray(f.probs) / max(float(np.max(f.probs)), 1e-12)
        for kk in range(f.traj.shape[0]):
            line = np.concatenate([f.past[-1:], f.traj[kk]], 0)
            ax.plot(line[:, 0], line[:, 1], color="tab:orange", lw=0.8, alpha=0.2 + 0.8 * p[kk])
        ax.scatter(f.intentions[:, 0], f.intentions[:, 1], c=p, cmap="Reds", vmin=0, vmax=1,
                   s=14, edgecolors="k", linewidths=0.2, zorder=3)
        ax.plot(f.past[:, 0], f.past[:, 1], "o-", color="tab:blue", ms=2, lw=1.2)
        ax.annotate(str(aid), f.past[-1], fontsize=6, xytext=(2, 2), textcoords="offset points")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel(f"x ({forecast.units})")
    ax.set_ylabel(f"y ({forecast.units})")
    k = next(iter(forecast.values())).traj.shape[0] if len(forecast) else 0
    ax.set_title(title or f"{len(forecast)} agents at frame {at:g}, {k} futures each", fontsize=8)
    fig.tight_layout()
    return fig
