"""OLSF simulator: domain model, instance sets, event engine, warehouse dynamics, baselines."""
