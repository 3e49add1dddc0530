"""The ``olsf`` command line, the top layer: one episode, a sweep of episodes, every job by name."""
