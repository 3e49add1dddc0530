"""Coordination training: the stage heads fine-tuned together by PPO (MAPPO, and IPPO as the ablation)."""
