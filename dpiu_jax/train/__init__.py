"""Training shell: stage step functions, the resumable loop, orbax checkpoints."""
