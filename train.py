"""Train DPIU: `python train.py --dataset sdd --data-root ../shared/data`.

With no arguments it trains the built-in synthetic default into runs/synthetic.
Re-running the same command resumes from the last checkpoint.
"""
from dpiu_jax.cli import train_main

if __name__ == "__main__":
    train_main()
