"""Policies behind the one interface, and the registry that builds them by name."""

from __future__ import annotations

from collections.abc import Callable

from .base import Policy


def _r3(time_limit_s: float | None) -> Policy:
    from .r3 import R3Policy

    return R3Policy()


def _g3(time_limit_s: float | None) -> Policy:
    from .g3 import G3Policy

    return G3Policy()


def _csgh(time_limit_s: float | None) -> Policy:
    from .csgh import CSGHPolicy

    return CSGHPolicy()


def _cpsat_rh(time_limit_s: float | None) -> Policy:
    from training.stages.rolling import CpSatRollingPolicy  # needs the ``solve`` extra (OR-Tools)

    return CpSatRollingPolicy() if time_limit_s is None else CpSatRollingPolicy(time_limit_s)


def _bq(time_limit_s: float | None) -> Policy:
    from heads.policy import BQPolicy  # needs onnxruntime and the models in model_store/

    return BQPolicy()


#: name -> factory(time_limit_s), the solve budget per stage for policies that solve (None: their default).
REGISTRY: dict[str, Callable[[float | None], Policy]] = {"r3": _r3, "g3": _g3, "csgh": _csgh, "cpsat-rh": _cpsat_rh, "bq": _bq}
HEURISTICS = ("r3", "g3", "csgh")


class UnknownPolicy(ValueError):
    pass


def make_policy(name: str, *, time_limit_s: float | None = None) -> Policy:
    try:
        factory = REGISTRY[name]
    except KeyError:
        raise UnknownPolicy(f"unknown policy {name!r}; known: {', '.join(REGISTRY)}") from None
    return factory(time_limit_s)
