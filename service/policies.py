"""The policies a warehouse decides with: the configured one and C-SGH, its fallback.

Built once per warehouse when it is registered. ``bq`` (the learned heads, ``heads/``) is
built with the model store and thread settings; any other name comes from the simulator's
registry. A ``bq`` whose code or models are missing is not an error: every decision is then
C-SGH's, marked ``csgh-fallback`` with reason ``model-missing``.
"""

from __future__ import annotations

import heapq
import inspect
import itertools
import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from simulator.model import Decision, Instance
from simulator.policies import REGISTRY, UnknownPolicy, make_policy
from simulator.policies.base import Policy
from simulator.policies.csgh import CSGHPolicy
from simulator.state import WarehouseState

from .settings import Settings

log = logging.getLogger("olsf.service")

FALLBACK = "csgh-fallback"

#: builds the configured policy for an instance; raises to say it is missing.
PolicyFactory = Callable[[Instance], Policy]


class PolicyMissing(Exception):
    pass


def _deadline_errors() -> tuple[type[BaseException], ...]:
    try:
        from heads.runtime import DeadlineExceeded
    except Exception:  # noqa: BLE001  (not installed, or broken: the service still runs, on C-SGH)
        return (TimeoutError,)
    return (TimeoutError, DeadlineExceeded)


#: what a policy raises when its deadline passed (the learned heads raise ``DeadlineExceeded``).
DEADLINE_ERRORS = _deadline_errors()


@dataclass
class Policies:
    primary: Policy | None  # None: missing
    fallback: CSGHPolicy
    primary_name: str
    missing: str | None = None  # why the primary is missing
    takes_deadline: bool = False

    def decide_primary(self, state: WarehouseState, deadline: float | None) -> Decision:
        if self.takes_deadline:
            return self.primary.decide(state, deadline=deadline)
        return self.primary.decide(state)

    def cancel(self) -> None:
        cancel = getattr(self.primary, "cancel", None)
        if cancel is not None:
            cancel()


def default_factory(settings: Settings) -> PolicyFactory:
    """Builds ``settings.policy``; an unknown name fails here, when the service starts."""
    name = settings.policy
    if name != "bq" and name not in REGISTRY:
        raise UnknownPolicy(f"unknown policy {name!r} (OLSF_POLICY); known: bq, {', '.join(REGISTRY)}")

    def build(instance: Instance) -> Policy:
        if name != "bq":
            return make_policy(name)
        try:
            from heads.policy import BQPolicy
        except Exception as exc:  # noqa: BLE001  (not installed, or broken)
            raise PolicyMissing(f"the bq policy cannot be imported ({type(exc).__name__}: {exc})") from None
        try:
            return BQPolicy(instance.system, store=settings.model_store, intra_op_threads=settings.intra_op_threads)
        except Exception as exc:  # noqa: BLE001  (ModelStoreError: a model missing or of another schema; or one onnxruntime refuses)
            raise PolicyMissing(f"the bq models cannot be loaded: {exc}") from None

    return build


def build_policies(factory: PolicyFactory, name: str, instance: Instance) -> Policies:
    fallback = CSGHPolicy()
    fallback.reset(instance, instance.seed)
    try:
        primary = factory(instance)
        primary.reset(instance, instance.seed)
    except PolicyMissing as exc:
        log.warning("policy %s is missing for warehouse %s: every decision will be C-SGH's (%s)", name, instance.name, exc)
        return Policies(None, fallback, name, missing=str(exc))
    takes_deadline = "deadline" in inspect.signature(primary.decide).parameters
    return Policies(primary, fallback, getattr(primary, "name", name), takes_deadline=takes_deadline)


class Watchdog:
    """One thread that calls a callback when its deadline passes, unless disarmed before.

    It stops a runaway model run (``BQPolicy.cancel`` sets onnxruntime's ``RunOptions.terminate``).
    """

    def __init__(self) -> None:
        self._cv = threading.Condition()
        self._heap: list[tuple[float, int]] = []
        self._callbacks: dict[int, Callable[[], None]] = {}
        self._seq = itertools.count()
        self._running: int | None = None
        self._thread = threading.Thread(target=self._run, name="olsf-watchdog", daemon=True)
        self._thread.start()

    def arm(self, deadline: float, callback: Callable[[], None]) -> int:
        with self._cv:
            token = next(self._seq)
            self._callbacks[token] = callback
            heapq.heappush(self._heap, (deadline, token))
            self._cv.notify()
            return token

    def disarm(self, token: int) -> None:
        """After this returns the callback will not run (and is not running): a late cancel
        can never hit the next request's run."""
        with self._cv:
            self._callbacks.pop(token, None)
            while self._running == token:
                self._cv.wait()

    def _run(self) -> None:
        while True:
            with self._cv:
                while not self._heap:
                    self._cv.wait()
                deadline, token = self._heap[0]
                wait = deadline - time.monotonic()
                if wait > 0:
                    self._cv.wait(wait)
                    continue
                heapq.heappop(self._heap)
                callback = self._callbacks.pop(token, None)
                self._running = token if callback is not None else None
            if callback is None:
                continue
            try:
                callback()
            except Exception:  # a failing cancel must not kill the watchdog
                log.exception("cancelling a policy run failed")
            finally:
                with self._cv:
                    self._running = None
                    self._cv.notify_all()
