"""The policy registry: every policy by name, built with one set of options.

It sits above every policy it builds, and the CLI, the benchmarks and the decision service
all build their policies here, so a name means the same policy everywhere. Policies with
heavy dependencies are imported only when asked for: ``cpsat-rh`` needs OR-Tools (the
``solve`` extra), ``bq`` onnxruntime and the models in the model store.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

from olsf.policies.learned.model_store import DEFAULT_STORE, ModelStoreError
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
    #: the model-store channel ``bq`` and ``bq-order`` serve (None: ``current``, the shipped
    #: generalist); a site's own model is a channel (``olsf train site --name NAME``)
    channel: str | None = None


def _r3(options: PolicyOptions, system: System | None) -> Policy:
    from olsf.policies.r3 import R3Policy

    return R3Policy()


def _g3(options: PolicyOptions, system: System | None) -> Policy:
    from olsf.policies.g3 import G3Policy

    return G3Policy()


def _csgh(options: PolicyOptions, system: System | None) -> Policy:
    from olsf.policies.compose import csgh

    if options.channel in (None, "current"):
        return csgh()
    params = _site_params(options, system)
    if params is None:
        raise ModelStoreError(f"csgh@{options.channel}: no site C-SGH setting in that channel (olsf train site)")
    return csgh(params, name=f"csgh@{options.channel}")


def _site_params(options: PolicyOptions, system: System | None):
    """The C-SGH setting a site channel was tuned to (``olsf train site``), None for a channel without one."""
    from olsf.policies.csgh_params import CSGHParams
    from olsf.policies.learned import model_store

    if system is None:
        raise ValueError(f"a policy on the channel {options.channel!r} needs the instance's system to load")
    assert options.channel is not None  # the callers serve the default channel themselves
    _, manifest = model_store.load(options.model_store, system, "order", channel=options.channel)
    site = manifest.get("site")
    return None if site is None else CSGHParams(**site["csgh_params"])


def _csgh_v1(options: PolicyOptions, system: System | None) -> Policy:
    from olsf.policies.compose import csgh
    from olsf.policies.csgh_params import V1

    return csgh(V1, name="csgh-v1")


def _csgh_family(options: PolicyOptions, system: System | None) -> Policy:
    from olsf.policies.compose import csgh
    from olsf.policies.csgh_params import FAMILY_TUNED

    return csgh(FAMILY_TUNED, name="csgh-family")


def _cpsat_rh(options: PolicyOptions, system: System | None) -> Policy:
    from olsf.policies.cpsat_rh import CpSatRollingPolicy

    if options.time_limit_s is None:
        return CpSatRollingPolicy()
    return CpSatRollingPolicy(options.time_limit_s)


def _bq(options: PolicyOptions, system: System | None) -> Policy:
    from olsf.policies.learned import model_store
    from olsf.policies.learned.bq import bq

    threads = options.intra_op_threads
    on = _channel(options, "bq", system)
    if on["channel"] == "current" or system is None:
        return bq(system, store=options.model_store, intra_op_threads=threads, **on)
    # on another channel, the heads it holds (a family's order, tote and hold heads, say), C-SGH's
    # choosers for the stages it holds none of
    stages = model_store.channel_stages(options.model_store, system, on["channel"])
    if not stages:
        model_store.current_version(options.model_store, system, "order", on["channel"])  # raises: how to make one
    return bq(system, store=options.model_store, intra_op_threads=threads, stages=stages, **on)


def _channel(options: PolicyOptions, name: str, system: System | None) -> dict:
    """The channel, the policy's name (``bq-order`` on ``current``, ``bq-order@site`` on a
    channel) and, on a site's channel, the C-SGH setting it was tuned to."""
    if options.channel in (None, "current"):
        return {"channel": "current", "name": name}
    site = _site_params(options, system) if system is not None else None
    return {"channel": options.channel, "name": f"{name}@{options.channel}", "params": site}


def _bq_order(options: PolicyOptions, system: System | None) -> Policy:
    from olsf.policies.learned.bq import bq

    return bq(
        system,
        store=options.model_store,
        intra_op_threads=options.intra_op_threads,
        stages=("order",),
        **_channel(options, "bq-order", system),
    )


def _coordinated(trainer: str) -> Callable[[PolicyOptions, System | None], Policy]:
    """The heads a coordination trainer (``olsf train mappo|ippo``) fine-tuned, in ``bq``'s
    pipeline; the stages it did not train (``--stages``) decide as C-SGH does."""

    def factory(options: PolicyOptions, system: System | None) -> Policy:
        from olsf.policies.csgh_params import tuned_on
        from olsf.policies.learned import model_store
        from olsf.policies.learned.bq import bq
        from olsf.stages.spec import STAGE_NAMES

        channel = options.channel if options.channel not in (None, "current") else trainer
        # without a system the heads load at reset, all of the channel's stages then
        stages: tuple[str, ...] = STAGE_NAMES
        params = None
        if system is not None:
            stages = model_store.channel_stages(options.model_store, system, channel)
            if not stages:
                model_store.current_version(options.model_store, system, "order", channel)  # raises: how to train one
            # the stages it did not train decide as the C-SGH of its training (the family's, for a family run)
            params = tuned_on(
                model_store.manifest_of(options.model_store, system, stages[0], channel).get("profile", "default")
            )[1]
        return bq(
            system,
            store=options.model_store,
            intra_op_threads=options.intra_op_threads,
            name=trainer if channel == trainer else f"{trainer}@{channel}",
            channel=channel,
            stages=stages,
            params=params,
        )

    return factory


#: name -> factory(options, system); ``system`` given, a policy loads what it needs now (the
#: learned heads), so that a missing model fails when the policy is built, not mid-episode.
REGISTRY: dict[str, Callable[[PolicyOptions, System | None], Policy]] = {
    "r3": _r3,
    "g3": _g3,
    "csgh": _csgh,
    "csgh-v1": _csgh_v1,
    "csgh-family": _csgh_family,  # C-SGH tuned on the order-profile family, the reference of the family-trained heads
    "cpsat-rh": _cpsat_rh,
    "bq": _bq,
    "bq-order": _bq_order,  # the learned order head alone, C-SGH's tote, hold and robot choosers
    "mappo": _coordinated("mappo"),
    "ippo": _coordinated("ippo"),
}
HEURISTICS = ("r3", "g3", "csgh")


class UnknownPolicy(ValueError):
    pass


#: the learned policies a model-store channel applies to (``bq-order@site``)
ON_CHANNELS = ("bq", "bq-order", "csgh", "mappo", "ippo")


def split_name(name: str) -> tuple[str, str | None]:
    """``bq-order@site`` -> (``bq-order``, ``site``): a learned policy on a channel; a plain name has none."""
    base, _, channel = name.partition("@")
    return base, channel or None


def check_name(name: str, *, where: str = "policy") -> None:
    base, channel = split_name(name)
    if base not in REGISTRY:
        raise UnknownPolicy(f"unknown {where} {name!r}; known: {', '.join(REGISTRY)}")
    if channel is not None and base not in ON_CHANNELS:
        raise UnknownPolicy(f"{where} {name!r}: only {', '.join(ON_CHANNELS)} take a model-store channel (@NAME)")


def make_policy(name: str, options: PolicyOptions | None = None, *, system: System | None = None) -> Policy:
    """The policy ``name`` (``bq-order@site``: on the model-store channel ``site``)."""
    check_name(name)
    base, channel = split_name(name)
    options = options or PolicyOptions()
    if channel is not None:
        options = replace(options, channel=channel)
    return REGISTRY[base](options, system)
