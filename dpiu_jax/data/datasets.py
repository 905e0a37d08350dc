"""The benchmark datasets' names and the units and time step of their numbers."""
from __future__ import annotations

from dpiu_jax.data import eth_ucy

DATASETS = eth_ucy.SCENES + ("sdd", "apolloscape", "synthetic")
UNITS = {**{s: "m" for s in eth_ucy.SCENES}, "sdd": "px", "apolloscape": "m", "synthetic": "m"}
# Seconds per model step, the one place the time step is written down: ETH-UCY frames 10 apart
# in 25 fps video, SDD (TrajNet) 12 apart in 30 fps video, ApolloScape 2 fps, synthetic by
# construction. Own tracks are resampled to the step of the config's `dataset` (`tracks`).
STEP_SECONDS = {**{s: 0.4 for s in eth_ucy.SCENES}, "sdd": 0.4, "apolloscape": 0.5,
                "synthetic": 0.4}
