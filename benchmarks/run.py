"""`python benchmarks/run.py ...` in a checkout: the same as `dpiu-bench` (dpiu_jax/bench.py)."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from dpiu_jax.bench import main  # noqa: E402

if __name__ == "__main__":
    main()
