"""`python benchmarks/run.py ...` (`make bench`): the speed benchmark of `bench.py` beside it."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench import main  # noqa: E402

if __name__ == "__main__":
    main()
