"""The one decision function, and the warehouses it decides for.

REST and gRPC both call :class:`DecisionService`: register a warehouse, report events,
assign (events, then one decision under a deadline, applied as reservations), read a
summary. It is a facade over the pieces that each hold one idea:

* :mod:`~olsf.service.directory`: the warehouses in memory, recovery and discovery from the
  store, and ``held(warehouse_id)``, the warehouse's lock and store lease around
  read-decide-apply, so that concurrent requests never hand out a tote, slot or robot twice;
* :mod:`~olsf.service.idempotency`: every mutating request carries a request_id; a retry
  returns the first response and changes nothing, the same id with another body is a conflict;
* :mod:`~olsf.service.deciding`: one decision within its budget (the primary, C-SGH's fallback);
* :mod:`~olsf.service.snapshot_worker`: snapshots in the background, every
  ``snapshot_every`` log entries of a warehouse, saved to the store for recovery.

A rejected request changes nothing: the state is rebuilt from the newest snapshot and the
log after it.
"""

from __future__ import annotations

import gc
import logging
import threading
import time
from collections.abc import Callable
from typing import Any

from olsf.service import codec, idempotency, schemas
from olsf.service.decided_ahead import decide_ahead, put_back
from olsf.service.deciding import Decided, decide_within
from olsf.service.directory import WarehouseDirectory
from olsf.service.errors import Conflict, Invalid, NotFound, ServiceError, Unavailable
from olsf.service.fallback import FALLBACK, PolicyFactory, check_registrable
from olsf.service.large_requests import collector_paused
from olsf.service.large_requests import digest as request_digest
from olsf.service.live_state import apply_decision, apply_event, check_ahead
from olsf.service.prometheus import Metrics
from olsf.service.snapshot_worker import SnapshotWorker
from olsf.service.state_store import Lost, Stale, Store, new_generation
from olsf.service.summary import summarize
from olsf.service.warehouse_log import Entry, Warehouse
from olsf.service.watchdog import Watchdog
from olsf.simulator import instance_io
from olsf.simulator.budget import Deadline
from olsf.simulator.events import WmsEvent
from olsf.simulator.feasibility import InfeasibleDecision

log = logging.getLogger("olsf.service")


def _keep_out_of_gc() -> None:
    """The live state is long-lived: move it out of the cyclic collector's generations.

    A full collection scans every tracked object; with a few L-15 warehouses in memory that
    stalls every request in flight for tens of milliseconds. Frozen objects are still freed
    by reference counting.
    """
    gc.freeze()


#: the longest recovery waits before it asks a store that could not be reached again
RECOVERY_RETRY_S = 5.0


class DecisionService:
    def __init__(
        self,
        store: Store,
        policy_factory: PolicyFactory,
        *,
        policy_name: str,
        deadline_ms: float = 50.0,
        metrics: Metrics | None = None,
        concurrent_decisions: int = 1,
        snapshot_every: int = 500,
        chosen: tuple[Callable[[str], PolicyFactory], frozenset[str]] | None = None,
    ):
        """``chosen``: the factory of a policy a registration names for its warehouse, and the
        names it may (``OLSF_WAREHOUSE_POLICIES``); None: every warehouse decides with the
        service's policy."""
        self.store = store
        self._registrable = chosen[1] if chosen is not None else frozenset()
        self.policy_name = policy_name
        self.deadline_ms = deadline_ms
        self.metrics = metrics or Metrics()
        self.directory = WarehouseDirectory(store, policy_factory, policy_name, chosen[0] if chosen else None)
        self._views: dict[str, Any] = {}  # warehouse -> its live view's trace so far (live_view.LiveTrace)
        self._views_lock = threading.Lock()  # (not the registry's: a registration of megabytes holds that one)
        self._watchdog = Watchdog()
        # Policies run under the GIL: decisions side by side only slow each other down, and a
        # policy that calls onnxruntime many times waits for the GIL after every call (a convoy
        # that pushed the learned heads past their deadline). One at a time, each runs as fast as
        # alone and its deadline measures its own work; requests queue for it instead.
        self._deciding = threading.BoundedSemaphore(concurrent_decisions)
        self.snapshots = SnapshotWorker(store, self.metrics, snapshot_every, self.directory.is_current)
        self.ready = False
        self.metrics.watch(self._open_orders, self._busy_robots, lambda: len(self.warehouses))

    @property
    def warehouses(self) -> dict[str, Warehouse]:
        """The warehouses in memory, by id (read them under their lock)."""
        return self.directory.warehouses

    def recover(self, elsewhere: Callable[[list[str]], set[str]] | None = None) -> int:
        """Rebuild every stored warehouse (but those ``elsewhere`` says other live processes
        own: ``WarehouseDirectory.recover``); returns how many are in memory. Run in the
        background by ``olsf serve``: until it ends ``ready`` is False, and a request for a
        warehouse not yet rebuilt rebuilds that one first (lazily), so no warehouse waits for
        the others. A store that cannot be reached pauses it: it goes on once the store
        answers again (tried every ``RECOVERY_RETRY_S`` at most), and then ends ready."""
        pause = RECOVERY_RETRY_S / 64
        while True:
            try:
                recovered = self.directory.recover(elsewhere)
                break
            except Unavailable as exc:
                log.warning("recovery waits for the store (%s): trying again in %.1f s", exc.message, pause)
                time.sleep(pause)
                pause = min(2 * pause, RECOVERY_RETRY_S)
        _keep_out_of_gc()
        self.ready = True
        return recovered

    def wait_for_snapshots(self) -> None:
        """Until the snapshots due have been taken (tests, shutdown)."""
        self.snapshots.wait()

    def answered_by(self, warehouse_id: str, response: schemas.AssignResponse) -> str:
        """The policy that answered an assign, as the metrics label it: the warehouse's (the
        service's, or the one its registration chose: names the service offers, so the
        labels stay few), or the fallback."""
        if response.fallback_reason is not None:
            return FALLBACK
        warehouse = self.warehouses.get(warehouse_id)
        return warehouse.policies.primary_name if warehouse is not None else self.policy_name

    # ------------------------------------------------------------ operations

    def register(self, warehouse_id: str, request: schemas.RegisterRequest) -> schemas.RegisterResponse:
        digest = request_digest(request)
        with self.directory.registry_lock, collector_paused():
            prior = idempotency.prior(
                self.store, warehouse_id, idempotency.registration_key(request.request_id), digest
            )
            if prior is not None:
                return schemas.RegisterResponse.model_validate(prior)
            if request.policy is not None:  # before the instance, which may be megabytes
                try:
                    check_registrable(request.policy, self._registrable)
                except ValueError as exc:
                    raise Invalid(str(exc), "policy") from None
            try:
                instance = instance_io.from_json(request.instance, format_optional=True)
            except instance_io.InstanceError as exc:
                raise Invalid(str(exc).split(": ", 1)[-1], f"instance.{exc.field}") from None
            registration = {
                "instance": instance_io.to_json(instance),
                "order_book_closed": request.order_book_closed,
                "generation": new_generation(),  # scopes the request_ids of this registration's calls
            }
            if request.policy is not None:
                registration["policy"] = request.policy  # recovery builds the same
            warehouse = self.directory.build(warehouse_id, instance, registration)
            if request.policy is not None and warehouse.policies.primary is None:  # asked for, not there
                raise Invalid(warehouse.policies.missing or f"the {request.policy} policy cannot be built", "policy")
            # the store's word: a stored warehouse not rebuilt here (recovery under way, broken, or
            # registered by another process) is replaced too
            replaced = warehouse_id in self.warehouses or self.store.version(warehouse_id) is not None
            self.directory.claim(warehouse_id)
            # the first decision, known from the registration alone (service/decided_ahead.py)
            warehouse.ahead = decide_ahead(warehouse.policies, warehouse.state, 0, self._deciding, self._watchdog)
            response = schemas.RegisterResponse(
                warehouse_id=warehouse_id,
                request_id=request.request_id,
                replaced=replaced,
                summary=summarize(warehouse),
            )
            self.directory.install(warehouse, request.request_id, idempotency.record(digest, response))
            _keep_out_of_gc()
            return response

    def report(self, warehouse_id: str, request: schemas.EventsRequest) -> schemas.EventsResponse:
        digest = request_digest(request)
        with self.directory.held(warehouse_id) as warehouse:
            prior = idempotency.prior(
                self.store, warehouse_id, idempotency.scoped(warehouse, request.request_id), digest
            )
            if prior is not None:
                return schemas.EventsResponse.model_validate(prior)
            events = tuple(codec.event_from_body(b) for b in request.events)
            self._apply_events(warehouse, events)
            self._drop_ahead(warehouse)
            response = schemas.EventsResponse(
                warehouse_id=warehouse_id,
                request_id=request.request_id,
                applied=len(events),
                summary=summarize(warehouse, len(events)),
            )
            self._commit(warehouse, Entry(events), request.request_id, digest, response)
            return response

    def assign(self, warehouse_id: str, request: schemas.AssignRequest) -> schemas.AssignResponse:
        t0 = time.perf_counter()
        digest = request_digest(request)
        with self.directory.held(warehouse_id) as warehouse:
            timing = {"lock_wait": time.perf_counter() - t0}
            prior = idempotency.prior(
                self.store, warehouse_id, idempotency.scoped(warehouse, request.request_id), digest
            )
            if prior is not None:
                return schemas.AssignResponse.model_validate(prior)
            t = time.perf_counter()
            events = tuple(codec.event_from_body(b) for b in request.events)
            self._apply_events(warehouse, events)
            now = warehouse.state.now
            decided: Decided | None = None
            try:
                self._move_clock(warehouse, request)
                timing["events"] = time.perf_counter() - t
                decided = self._decided(warehouse, request, events, timing)
                response, entry = self._applied(warehouse, request, events, decided, timing, t0)
            except ServiceError:  # rejected before the decision was applied: only the events and the time moved
                if events:
                    warehouse.rebuild()
                else:
                    warehouse.state.now = now
                warehouse.uncertain |= decided is not None  # the policies remember it: reloaded before the next
                raise
            except Exception:  # nothing of a failed request stays applied
                warehouse.rebuild()
                warehouse.uncertain = True  # nor in the policies' memory: reloaded from the store before the next
                raise
            self._commit(warehouse, entry, request.request_id, digest, response)
            return response

    def summary(self, warehouse_id: str) -> schemas.WarehouseSummary:
        with self.directory.held(warehouse_id) as warehouse:
            return summarize(warehouse)

    def view(self, warehouse_id: str) -> str:
        """The live replay page of a warehouse (service/live_view.py), built outside its lock:
        the lock is held only to read where the log ends, and the page drawn from the log up
        to there, each view turning only the entries since the one before."""
        from olsf.service import live_view

        with self.directory.held(warehouse_id) as warehouse:
            generation, length = warehouse.generation, warehouse.length
            instance, policy = warehouse.instance, warehouse.policies.primary_name
        with self._views_lock:
            trace = self._views.get(warehouse_id)
            if trace is None or trace.generation != generation:
                trace = self._views[warehouse_id] = live_view.LiveTrace(instance, policy, generation)
        with trace.lock:  # one view of the warehouse builds at a time; decisions go on
            if trace.length < length:
                raw = self.store.tail(warehouse_id, trace.length)[: length - trace.length]
                version = self.store.version(warehouse_id)
                if version is None or version[0] != generation:  # registered again meanwhile: not this log
                    raise Conflict(f"warehouse {warehouse_id!r} was registered again; reload the view", "warehouse_id")
                trace.extend(raw, between=self._deciding)  # a slice at a time, never beside a decision
            return live_view.page(warehouse_id, trace)

    # ------------------------------------------------------------ deciding

    @staticmethod
    def _move_clock(warehouse: Warehouse, request: schemas.AssignRequest) -> None:
        """The warehouse's clock to the request's ``now_s``, if it gives one (never back)."""
        state = warehouse.state
        if request.now_s is not None:
            if request.now_s < state.now:
                raise Conflict(f"now_s {request.now_s:g} is before the warehouse's time {state.now:g} s", "now_s")
            check_ahead(state, request.now_s, "now_s")
            state.now = request.now_s

    def _decided(
        self,
        warehouse: Warehouse,
        request: schemas.AssignRequest,
        events: tuple[WmsEvent, ...],
        timing: dict[str, float],
    ) -> Decided:
        """The decision made at registration where it fits this request, else one made now within the budget."""
        ahead = warehouse.ahead
        if ahead is not None and ahead.fits(warehouse.length, warehouse.state.now, len(events)):
            warehouse.ahead = None
            timing.update(ahead.stage_seconds, ahead=ahead.seconds, queue=0.0, policy=0.0)
            self.metrics.decided_ahead.labels("used").inc()
            return Decided(ahead.decision, "primary", None, ahead.parts)
        self._drop_ahead(warehouse)
        budget_ms = min(request.deadline_ms or self.deadline_ms, self.deadline_ms)
        t = time.perf_counter()
        with self._deciding:
            # the deadline rule (docs/service.md): the budget is the decision's own, from here, once
            # the warehouse and a decision slot are held; the waits for them are reported, not spent
            budget = Deadline.within(budget_ms / 1000.0)
            timing["queue"] = time.perf_counter() - t
            decided = decide_within(
                warehouse.policies,
                warehouse.state,
                budget,
                timing,
                fallback_s=warehouse.fallback_s,
                first=warehouse.decisions == 0,
                watchdog=self._watchdog,
                where=warehouse.id,
            )
        if decided.fallback_s is not None:
            warehouse.fallback_s = decided.fallback_s
        if decided.reason == "late":
            self.metrics.late.inc()
        elif decided.reason is not None:
            self.metrics.fallbacks.labels(decided.reason).inc()
        return decided

    def _applied(
        self,
        warehouse: Warehouse,
        request: schemas.AssignRequest,
        events: tuple[WmsEvent, ...],
        decided: Decided,
        timing: dict[str, float],
        t0: float,
    ) -> tuple[schemas.AssignResponse, Entry]:
        """The decision applied to the state, and the response and log entry that say so."""
        state, source, reason = warehouse.state, decided.source, decided.reason
        t = time.perf_counter()
        try:
            apply_decision(state, decided.decision, checked=source == "primary")  # decide_within checked the primary's
        except InfeasibleDecision as exc:  # C-SGH broke a rule: a bug, never the client's fault
            raise ServiceError(f"the fallback policy's decision was rejected: {exc}") from None
        timing["apply"] = time.perf_counter() - t
        timing["total"] = time.perf_counter() - t0
        response = schemas.AssignResponse(
            warehouse_id=warehouse.id,
            request_id=request.request_id,
            epoch=warehouse.decisions + 1,
            now_s=state.now,
            decision=schemas.DecisionBody.model_validate(codec.decision_to_json(decided.decision)),
            policy=schemas.PolicyParts.model_validate(decided.parts),
            fallback_reason=reason if source == "fallback" and reason != "late" else None,  # "late": the primary's
            timing_ms={k: round(v * 1000.0, 3) for k, v in timing.items()},
        )
        tried = source == "fallback" and reason != "model-missing"
        return response, Entry(events, state.now, decided.decision, source, tried)

    # ------------------------------------------------------------ helpers

    def _drop_ahead(self, warehouse: Warehouse) -> None:
        """Events changed the state the first decision was made in at registration: not used."""
        ahead, warehouse.ahead = warehouse.ahead, None
        if ahead is not None:
            put_back(warehouse.policies, ahead)
            self.metrics.decided_ahead.labels("dropped").inc()

    def _apply_events(self, warehouse: Warehouse, events: tuple[WmsEvent, ...]) -> None:
        i = 0
        try:
            for i, event in enumerate(events):
                apply_event(warehouse.state, event, f"events[{i}]")
        except ServiceError:
            if i > 0:  # an event is checked before it changes anything: a first one rejected changed nothing
                warehouse.rebuild()
            raise

    def _commit(self, warehouse: Warehouse, entry: Entry, request_id: str, digest: str, response) -> None:
        """Append the entry, checked against the store; a reply that never came is settled
        by reading the request's record back, so that memory and store never disagree."""
        key = idempotency.scoped(warehouse, request_id)
        try:
            self.store.append(
                warehouse.id,
                entry.to_json(),
                key,
                idempotency.record(digest, response),
                generation=warehouse.generation,
                length=warehouse.length,
                release=warehouse.lease,  # one round trip for both
            )
            warehouse.lease = None
        except (Lost, Stale) as exc:
            raise self._refused(warehouse, exc) from None
        except Unavailable:
            try:
                landed = self.store.request(warehouse.id, key)
            except Unavailable:
                warehouse.uncertain = True  # settled by the store on the next request
                raise
            if landed is None or landed.get("digest") != digest:
                warehouse.rebuild()  # not stored: not applied
                warehouse.uncertain = True  # and the policies that decided it reloaded too, before the next request
                raise
        warehouse.logged(entry)
        self.snapshots.offer(warehouse)

    def _refused(self, warehouse: Warehouse, exc: Lost | Stale) -> ServiceError:
        """The store refused an append (the warehouse was registered again, or changed by
        another process): the copy reloaded, and the error the client gets."""
        held = warehouse.length
        if not self.directory.reload(warehouse):
            return NotFound(
                f"the store no longer holds warehouse {warehouse.id!r} (a Redis restarted without persistence "
                "loses every warehouse); register it again",
                "warehouse_id",
            )
        if isinstance(exc, Stale) and warehouse.length < held:
            return self.directory.lost_entries(warehouse, held)
        what = "registered again" if isinstance(exc, Lost) else "changed by another service process"
        return Conflict(f"warehouse {warehouse.id!r} was {what}; nothing was applied, retry", "warehouse_id")

    def _open_orders(self) -> float:
        return float(
            sum(len(st.open_orders) for w in list(self.warehouses.values()) for st in w.state.stations.values())
        )

    def _busy_robots(self) -> float:
        return float(sum(len(w.state.robots) - len(w.state.idle_robots) for w in list(self.warehouses.values())))
