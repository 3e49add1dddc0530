"""The policy registry: every policy by name, built with one set of options.

It sits above every policy it builds, and the CLI, the benchmarks and the decision service
all build their policies here, so a name means the same policy everywhere. Policies with
heavy dependencies are imported only when asked for: ``cpsat-rh`` needs OR-Tools (the
``solve`` extra), ``bq`` onnxruntime and the models in the model store.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from olsf.policies.learned.model_store import DEFAULT_STORE
from olsf.simulator.domain import System
from olsf.simulator.policy_protocol import Policy


@dataclass(frozen=True, slots=True)
class PolicyOptions:
    #: the solve budget per stage, seconds, for policies that solve (None: the policy's default)
    time_limit_s: float | None = None
    #: where the learned heads live (``<store>/<system>/<stage>/``)
    model_store: str | Path = DEFAULT_STORE
    #: onnxruntime intra-op threads per head session
    intra_op_threads: int = 1


def _r3(options: PolicyOptions, system: System | None) -> Policy:
    from olsf.policies.r3 import R3Policy

    return R3Policy()


def _g3(options: PolicyOptions, system: System | None) -> Policy:
    from olsf.policies.g3 import G3Policy

    return G3Policy()


def _csgh(options: PolicyOptions, system: System | None) -> Policy:
    from olsf.policies.csgh import csgh

    return csgh()


def _csgh_v1(options: PolicyOptions, system: System | None) -> Policy:
    from olsf.policies.csgh import csgh
    from olsf.policies.csgh_params import V1

    return csgh(V1, name="csgh-v1")


def _cpsat_rh(options: PolicyOptions, system: System | None) -> Policy:
    from olsf.policies.cpsat_rh import CpSatRollingPolicy

    if options.time_limit_s is None:
        return CpSatRollingPolicy()
    return CpSatRollingPolicy(options.time_limit_s)


def _bq(options: PolicyOptions, system: System | None) -> Policy:
    from olsf.policies.learned.bq import bq

    return bq(system, store=options.model_store, intra_op_threads=options.intra_op_threads)


def _bq_order(options: PolicyOptions, system: System | None) -> Policy:
    from olsf.policies.learned.bq import bq

    return bq(
        system,
        store=options.model_store,
        intra_op_threads=options.intra_op_threads,
        stages=("order",),
        name="bq-order",
    )


def _coordinated(trainer: str) -> Callable[[PolicyOptions, System | None], Policy]:
    """The heads a coordination trainer (``olsf train mappo|ippo``) fine-tuned, in ``bq``'s
    pipeline; the stages it did not train (``--stages``) decide as C-SGH does."""

    def factory(options: PolicyOptions, system: System | None) -> Policy:
        from olsf.features import STAGES
        from olsf.policies.learned import model_store
        from olsf.policies.learned.bq import bq

        # without a system the heads load at reset, all of the channel's stages then
        stages = model_store.channel_stages(options.model_store, system, trainer) if system else STAGES
        if not stages:
            model_store.current_version(options.model_store, system, "order", trainer)  # raises: how to train one
        return bq(
            system,
            store=options.model_store,
            intra_op_threads=options.intra_op_threads,
            name=trainer,
            channel=trainer,
            stages=stages,
        )

    return factory


#: name -> factory(options, system); ``system`` given, a policy loads what it needs now (the
#: learned heads), so that a missing model fails when the policy is built, not mid-episode.
REGISTRY: dict[str, Callable[[PolicyOptions, System | None], Policy]] = {
    "r3": _r3,
    "g3": _g3,
    "csgh": _csgh,
    "csgh-v1": _csgh_v1,
    "cpsat-rh": _cpsat_rh,
    "bq": _bq,
    "bq-order": _bq_order,  # the learned order head alone, C-SGH's tote, hold and robot choosers
    "mappo": _coordinated("mappo"),
    "ippo": _coordinated("ippo"),
}
HEURISTICS = ("r3", "g3", "csgh")


class UnknownPolicy(ValueError):
    pass


def check_name(name: str, *, where: str = "policy") -> None:
    if name not in REGISTRY:
        raise UnknownPolicy(f"unknown {where} {name!r}; known: {', '.join(REGISTRY)}")


def make_policy(name: str, options: PolicyOptions | None = None, *, system: System | None = None) -> Policy:
    check_name(name)
    return REGISTRY[name](options or PolicyOptions(), system)
