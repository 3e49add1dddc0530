"""Imitation learning of the BQ-NCO policy heads from expert construction sequences."""
