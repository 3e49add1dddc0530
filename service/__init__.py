"""The online decision service: one decision function behind thin REST and gRPC transports."""
