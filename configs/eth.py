"""ETH-UCY leave-one-out split 'eth' (meters)."""
from ._eth_ucy import eth_ucy_config


def get_config():
    return eth_ucy_config("eth")
