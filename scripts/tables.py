"""Render markdown tables from the committed JSON results (nothing is typed in by hand).

  python scripts/tables.py baselines      # results/baselines/cv_*.json
  python scripts/tables.py models         # results/models/*.json
"""
import json
import sys
from pathlib import Path

DATASETS = ["eth", "hotel", "univ", "zara1", "zara2", "sdd", "apolloscape"]


def load(pattern):
    out = {}
    for p in sorted(Path("results").glob(pattern)):
        r = json.loads(p.read_text())
        out[r["dataset"]] = r
    return out


def table(records, k):
    rows = [f"| dataset | n | units | minADE_{k} | minFDE_{k} | ADE_at_minFDE_{k} |",
            "|---|---:|---|---:|---:|---:|"]
    eth = []
    for d in DATASETS:
        if d not in records:
            continue
        r = records[d]
        rows.append(f"| {d} | {r['n']} | {r['units']} | {r[f'minADE_{k}']:.3f} | "
                    f"{r[f'minFDE_{k}']:.3f} | {r[f'ADE_at_minFDE_{k}']:.3f} |")
        if d in DATASETS[:5]:
            eth.append(r)
    if len(eth) == 5:
        avg = lambda key: sum(r[key] for r in eth) / 5
        rows.append(f"| ETH-UCY average | | m | {avg(f'minADE_{k}'):.3f} | {avg(f'minFDE_{k}'):.3f} | "
                    f"{avg(f'ADE_at_minFDE_{k}'):.3f} |")
    return "\n".join(rows)


def main():
    what = sys.argv[1] if len(sys.argv) > 1 else "baselines"
    if what == "baselines":
        print(table(load("baselines/cv_*.json"), 1))
    elif what == "models":
        k = int(sys.argv[2]) if len(sys.argv) > 2 else 20
        print(table(load("models/*.json"), k))
    else:
        raise SystemExit(f"unknown table {what!r}")


if __name__ == "__main__":
    main()
