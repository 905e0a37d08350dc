"""ETH-UCY leave-one-out split 'zara1' (meters)."""
from ._eth_ucy import eth_ucy_config


def get_config():
    return eth_ucy_config("zara1")
