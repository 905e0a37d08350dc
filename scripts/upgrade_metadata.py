"""Rewrite the config stored in model checkpoints in today's form (`config.upgrade` and
`to_dict`): a format conversion that changes no setting (it refuses when the read-back config
differs). Arrays are untouched.

    python scripts/upgrade_metadata.py checkpoints/*/
"""
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from dpiu_jax import config as config_lib  # noqa: E402

for d in sys.argv[1:]:
    (meta_file,) = Path(d).glob("*/meta/metadata")
    meta = json.loads(meta_file.read_text())
    cfg = config_lib.from_dict(meta["config"])
    new = config_lib.to_dict(cfg)
    if config_lib.from_dict(new) != cfg:
        raise SystemExit(f"{d}: the rewritten config would read differently")
    if new != meta["config"]:
        meta["config"] = new
        tmp = meta_file.with_suffix(".tmp")
        tmp.write_text(json.dumps(meta))
        tmp.replace(meta_file)
        print(f"{d}: stored config rewritten in today's form")
