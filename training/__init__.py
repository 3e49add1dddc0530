"""Training: the multi-agent RL env, expert trajectories and imitation learning of the heads (torch)."""
