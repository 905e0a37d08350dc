"""Evaluate a trained DPIU model or a baseline on a dataset split.

  python evaluate.py --k 20                                   # the latest run in runs/synthetic
  python evaluate.py --dataset sdd --data-root ../shared/data --checkpoint checkpoints/sdd --k 20
  python evaluate.py --dataset eth --data-root ../shared/data --baseline constant-velocity --k 1
"""
from dpiu_jax.cli import evaluate_main

if __name__ == "__main__":
    evaluate_main()
