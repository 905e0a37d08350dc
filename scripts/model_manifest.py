"""Write the shipped models' manifest inside the package, `dpiu_jax/models.json`, from the
committed `checkpoints/<name>/` (every file's sha256 and the total size) and their test
numbers in `results/models/<name>.json` (written by `scripts/evaluate_all.sh`): "ade" / "fde" in
the benchmark's protocol, and, where that record is over several evaluation keys (`evaluate.py
--seeds`), "ade" / "fde" are the means, "ade_std" / "fde_std" the sample standard deviations
(ddof=1) and "eval_seeds" the keys.

    python scripts/model_manifest.py          # run again whenever a checkpoint is re-shipped
"""
from __future__ import annotations

import hashlib
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SDD_PROTOCOL = ("ADE_at_minFDE_20", "minFDE_20")
PROTOCOL = ("minADE_20", "minFDE_20")


def entry(name: str) -> dict:
    folder = ROOT / "checkpoints" / name
    files = sorted(f for f in folder.rglob("*") if f.is_file())
    record = json.loads((ROOT / "results" / "models" / f"{name}.json").read_text())
    ade, fde = SDD_PROTOCOL if record["dataset"] == "sdd" else PROTOCOL
    keys = ({"ade_std": record[f"{ade}_std"], "fde_std": record[f"{fde}_std"],
             "eval_seeds": record["eval_seeds"]} if "eval_seeds" in record else {})
    return {"dataset": record["dataset"], "units": record["units"], "protocol": f"{ade} / {fde}",
            "ade": record[ade], "fde": record[fde], **keys,
            "bytes": sum(f.stat().st_size for f in files),
            "files": {f.relative_to(folder).as_posix(): hashlib.sha256(f.read_bytes()).hexdigest()
                      for f in files}}


def main() -> None:
    names = ("eth", "hotel", "univ", "zara1", "zara2", "sdd", "apolloscape")
    out = ROOT / "dpiu_jax" / "models.json"
    out.write_text(json.dumps({n: entry(n) for n in names}, indent=1) + "\n")
    print(f"wrote {out.relative_to(ROOT)}: {len(names)} models")


if __name__ == "__main__":
    main()
