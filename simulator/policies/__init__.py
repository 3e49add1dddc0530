"""Policies behind the one interface, and the registry that builds them by name."""

from __future__ import annotations

from collections.abc import Callable

from .base import Policy


def _r3() -> Policy:
    from .r3 import R3Policy

    return R3Policy()


def _g3() -> Policy:
    from .g3 import G3Policy

    return G3Policy()


def _csgh() -> Policy:
    from .csgh import CSGHPolicy

    return CSGHPolicy()


#: name -> factory. Later parts (exact solver, learned heads, remote service) add theirs.
REGISTRY: dict[str, Callable[[], Policy]] = {"r3": _r3, "g3": _g3, "csgh": _csgh}
HEURISTICS = ("r3", "g3", "csgh")


class UnknownPolicy(ValueError):
    pass


def make_policy(name: str) -> Policy:
    try:
        factory = REGISTRY[name]
    except KeyError:
        raise UnknownPolicy(f"unknown policy {name!r}; known: {', '.join(REGISTRY)}") from None
    return factory()
