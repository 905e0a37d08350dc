"""Sample counts of every dataset split, as a markdown table.

    python -m dpiu_jax.data.counts --data-root ../shared/data --out results/data_counts.md

Columns: dataset, split, files, samples, units, max neighbours found (before the
`max_neighbors` cap). ETH-UCY / SDD / synthetic use 8 + 12 steps, ApolloScape 6 + 6.
Exit status 2 on a `DataError`.
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from dpiu_jax.config import DataConfig
from dpiu_jax.data import DATASETS, SPLITS, DataError, load_split


def steps_for(dataset: str) -> tuple[int, int]:
    """(t_obs, t_pred) of the standard protocol of a dataset."""
    return (6, 6) if dataset == "apolloscape" else (8, 12)


def count_rows(data_root: str | None, datasets=DATASETS, cfg: DataConfig = DataConfig()) -> list[dict]:
    """One dict per (dataset, split) with the table's columns."""
    rows = []
    for ds in datasets:
        t_obs, t_pred = steps_for(ds)
        c = dataclasses.replace(cfg, dataset=ds, t_obs=t_obs, t_pred=t_pred)
        for split in SPLITS:
            s = load_split(ds, split, data_root, c)
            rows.append(dict(dataset=ds, split=split, files=len(s.identity["files"]),
                             samples=len(s), units=s.units, steps=f"{t_obs}+{t_pred}",
                             max_nbr=int(s.nbr_count.max()) if len(s) else 0))
    return rows


def to_markdown(rows: list[dict], cfg: DataConfig = DataConfig()) -> str:
    lines = [
        "# Dataset sample counts",
        "",
        "Made by `python -m dpiu_jax.data.counts`. A sample is one agent present in every frame of a",
        "t_obs + t_pred window (stride 1 frame step); neighbours are the other agents complete in the",
        f"same window (SDD: the PECNet group, {cfg.sdd_dist_thresh:g} px). 'max nbr' is the largest number",
        f"of neighbours found for one sample before the cap of max_neighbors = {cfg.max_neighbors}.",
        f"Synthetic: {cfg.synthetic_scenes} scenes x {cfg.synthetic_agents} agents per split.",
        "",
        "| dataset | split | files | samples | units | steps | max nbr |",
        "|---|---|---:|---:|---|---|---:|",
    ]
    for r in rows:
        lines.append(f"| {r['dataset']} | {r['split']} | {r['files']} | {r['samples']} | {r['units']}"
                     f" | {r['steps']} | {r['max_nbr']} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data-root", default=None, help="default: $DPIU_DATA or ./data")
    p.add_argument("--out", default=None, help="also write the table to this file")
    p.add_argument("--datasets", default=",".join(DATASETS), help="comma-separated subset")
    args = p.parse_args(argv)
    try:
        rows = count_rows(args.data_root, tuple(d for d in args.datasets.split(",") if d))
    except DataError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    text = to_markdown(rows)
    print(text, end="")
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
