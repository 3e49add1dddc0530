"""The ground layer: the domain model, instance sets and files, the event engine, warehouse
dynamics, the feasibility check, metrics and trace, and the policy protocol."""
