"""The policies a warehouse decides with: the configured one and C-SGH, its fallback.

Built once per warehouse when it is registered, by the policy registry with the service's
model store and thread settings. A ``bq`` whose code or models are missing is not an error:
every decision is then C-SGH's, marked ``csgh-fallback`` with reason ``model-missing``.
What the service may ask of the primary beyond ``decide(state, deadline)`` (cancel a run,
report its per-stage timing and what decided each stage, remember a logged decision without deciding again, give its
memory for a snapshot) it learns from the declared protocols, once, here.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import cast

from olsf.policies.compose import csgh
from olsf.policies.pipeline import EpochPipeline
from olsf.policies.registry import PolicyOptions, UnknownPolicy, check_name, make_policy, split_name
from olsf.service.settings import Settings
from olsf.simulator.budget import Deadline
from olsf.simulator.domain import Decision, Instance
from olsf.simulator.policy_protocol import (
    Cancellable,
    DeadlineExceeded,
    Policy,
    Remembering,
    Replayable,
    StageLabelled,
    StageTimed,
)
from olsf.simulator.state import WarehouseState
from olsf.stages.spec import STAGE_NAMES

log = logging.getLogger("olsf.service")

FALLBACK = "csgh-fallback"

#: builds the configured policy for an instance; raises to say it is missing.
PolicyFactory = Callable[[Instance], Policy]

#: what a policy raises when its deadline passed.
DEADLINE_ERRORS: tuple[type[BaseException], ...] = (TimeoutError, DeadlineExceeded)


class PolicyMissing(Exception):
    pass


@dataclass
class Policies:
    primary: Policy | None  # None: missing
    fallback: EpochPipeline  # C-SGH
    primary_name: str
    missing: str | None = None  # why the primary is missing

    def decide_primary(self, state: WarehouseState, deadline: Deadline | None) -> Decision:
        if self.primary is None:
            raise PolicyMissing(self.missing or self.primary_name)
        return self.primary.decide(state, deadline)

    def cancel(self) -> None:
        if isinstance(self.primary, Cancellable):
            self.primary.cancel()

    def primary_timing(self) -> Mapping[str, float]:
        """Seconds per stage of the primary's last decision (empty for a policy that does not say)."""
        return self.primary.last_timing if isinstance(self.primary, StageTimed) else {}

    def primary_parts(self) -> dict[str, str]:
        """What decided each stage of the primary's last decision: what the policy says
        (:class:`StageLabelled`: a pipeline's heads and rules), else its name for every stage."""
        said: Mapping[str, str] = self.primary.last_parts if isinstance(self.primary, StageLabelled) else {}
        return {stage: said.get(stage, self.primary_name) for stage in STAGE_NAMES}

    def replay(self, state: WarehouseState, decision: Decision, *, primary: bool, fallback: bool) -> None:
        """Move the memory of the policies that decided (``primary``, ``fallback``) in ``state``
        as deciding did: without deciding where a policy can (:class:`Replayable`)."""
        for policy, asked in ((self.primary, primary and self.primary is not None), (self.fallback, fallback)):
            if not asked:
                continue
            if isinstance(policy, Replayable):
                policy.replay(state, decision)
            else:
                assert policy is not None  # asked: the primary is there
                policy.decide(state, None)

    @property
    def snapshottable(self) -> bool:
        """Whether the memory of both policies can be saved (:class:`Remembering`)."""
        return all(p is None or isinstance(p, Remembering) for p in (self.primary, self.fallback))

    # memory and restore: only where ``snapshottable`` (the snapshot's callers check it)
    def memory(self) -> dict:
        primary = cast(Remembering, self.primary).memory() if self.primary is not None else None
        return {"primary": primary, "fallback": self.fallback.memory()}

    def restore(self, memory: dict) -> None:
        if self.primary is not None:
            cast(Remembering, self.primary).restore(memory["primary"])
        self.fallback.restore(memory["fallback"])


def default_factory(settings: Settings) -> PolicyFactory:
    """Builds ``settings.policy``; an unknown name fails here, when the service starts."""
    check_name(settings.policy, where="policy (OLSF_POLICY)")
    return named_factory(settings)(settings.policy)


def named_factory(settings: Settings) -> Callable[[str], PolicyFactory]:
    """The factory of a policy named by the registry (the service's, or a warehouse's own)."""
    options = PolicyOptions(model_store=settings.model_store, intra_op_threads=settings.intra_op_threads)
    return lambda name: _factory(name, options)


def registrable(settings: Settings) -> frozenset[str]:
    """The policies a registration may choose for its warehouse (``OLSF_WAREHOUSE_POLICIES``):
    registry names without a channel (any channel of theirs is then offered); a name the
    registry does not know fails here, when the service starts, not at a registration."""
    names = frozenset(p.strip() for p in settings.warehouse_policies.split(",") if p.strip())
    for name in sorted(names):
        if "@" in name:
            raise UnknownPolicy(f"OLSF_WAREHOUSE_POLICIES: {name!r}: name the policy alone, its channels come with it")
        check_name(name, where="policy of OLSF_WAREHOUSE_POLICIES")
    return names


def check_registrable(name: str, allowed: frozenset[str]) -> None:
    """A registration's ``policy``: one of ``allowed``, a learned one on any channel; a
    ValueError says which are."""
    base, _ = split_name(name)
    if base not in allowed:
        offered = ", ".join(sorted(allowed)) or "none (OLSF_WAREHOUSE_POLICIES is empty)"
        raise ValueError(f"{name!r} is not a policy this service lets a warehouse choose; it offers {offered}")
    check_name(name)  # a channel on a policy that takes none


def _factory(name: str, options: PolicyOptions) -> PolicyFactory:
    def build(instance: Instance) -> Policy:
        try:
            return make_policy(name, options, system=instance.system)
        except Exception as exc:
            raise PolicyMissing(f"the {name} policy cannot be built ({type(exc).__name__}: {exc})") from None

    return build


def build_policies(factory: PolicyFactory, name: str, instance: Instance) -> Policies:
    fallback = csgh()
    fallback.reset(instance, instance.seed)
    try:
        primary = factory(instance)
        primary.reset(instance, instance.seed)
    except PolicyMissing as exc:
        log.warning(
            "policy %s is missing for warehouse %s: every decision will be C-SGH's (%s)", name, instance.name, exc
        )
        return Policies(None, fallback, name, missing=str(exc))
    return Policies(primary, fallback, primary.name)
