"""The one policy interface: ``decide(state) -> Decision``.

A heuristic, the exact solver, a neural pipeline and a remote service all implement it;
which one runs is chosen once, when the policy object is built (see ``make_policy``).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from ..model import Decision, Instance
from ..state import WarehouseState


@runtime_checkable
class Policy(Protocol):
    name: str

    def reset(self, instance: Instance, seed: int) -> None:
        """Called once before an episode; a stochastic policy seeds its own generator here."""

    def decide(self, state: WarehouseState) -> Decision:
        """Read the state (never mutate it) and return this epoch's decision."""
