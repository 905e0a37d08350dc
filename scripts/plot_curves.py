"""Validation curves of a training run: one PNG with a panel per validated stage.

  python scripts/plot_curves.py results/train_logs/sdd_long_metrics.jsonl results/curves/sdd.png

Reads the trainer's metrics.jsonl (one record per epoch) and plots every validation metric
(val_*) against the epoch, marking the best (selected) epoch of each stage, and the train loss
on a second axis.
"""
import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

STAGES = ("ae", "addr", "gan")


def main(src: str, dst: str) -> None:
    recs = [json.loads(line) for line in Path(src).read_text().splitlines() if line.strip()]
    stages = [s for s in STAGES if any(r.get("stage") == s and "val_score" in r for r in recs)]
    if not stages:
        raise SystemExit(f"{src}: no validated epochs")
    fig, axes = plt.subplots(1, len(stages), figsize=(4.5 * len(stages), 3.4), dpi=110, squeeze=False)
    for ax, s in zip(axes[0], stages):
        rows = [r for r in recs if r.get("stage") == s]
        val = [r for r in rows if "val_score" in r]
        for k in sorted({k for r in val for k in r if k.startswith("val_") and k != "val_score"}):
            ax.plot([r["epoch"] for r in val], [r[k] for r in val], marker=".", label=k[4:])
        best = min(val, key=lambda r: r["val_score"])
        ax.axvline(best["epoch"], color="0.6", ls="--", lw=1)
        ax.set_title(f"{s}: best epoch {best['epoch']} of {rows[-1]['epoch']}")
        ax.set_xlabel("epoch")
        ax.legend(fontsize=7)
        tl = ax.twinx()
        tl.plot([r["epoch"] for r in rows], [r["train_loss"] for r in rows], color="0.8", lw=1)
        tl.set_ylabel("train loss", color="0.5")
    fig.suptitle(Path(src).stem)
    fig.tight_layout()
    Path(dst).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(dst)
    print(f"wrote {dst}")


if __name__ == "__main__":
    if len(sys.argv) != 3:
        raise SystemExit(__doc__)
    main(sys.argv[1], sys.argv[2])
