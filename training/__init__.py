"""Training: exact solvers, imitation learning and MAPPO (later issues)."""
