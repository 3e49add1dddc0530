"""OLSF application layer: the command line and the benchmark harness."""
