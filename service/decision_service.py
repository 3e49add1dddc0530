"""The one decision function, and the warehouses it decides for.

REST and gRPC both call :class:`DecisionService`: register a warehouse, report events,
assign (events, then one decision under a deadline, applied as reservations), read a
summary. Each warehouse has a lock held around read-decide-apply, so concurrent requests
never hand out a tote, slot or robot twice. Every mutating request carries a request_id:
a retry returns the first response and changes nothing; the same id with another body is
a conflict. A rejected request changes nothing: the state is rebuilt from the newest
snapshot and the log after it. Snapshots are taken in the background, every
``snapshot_every`` log entries of a warehouse, and saved to the store for recovery.
"""

from __future__ import annotations

import contextlib
import gc
import logging
import queue
import threading
import time
from typing import Any, Literal

from olsf.service import codec, schemas
from olsf.service.decided_ahead import decide_ahead, put_back
from olsf.service.errors import Conflict, Invalid, NotFound, ServiceError, Unavailable
from olsf.service.fallback import (
    DEADLINE_ERRORS,
    FALLBACK,
    PolicyFactory,
    build_policies,
)
from olsf.service.large_requests import collector_paused
from olsf.service.large_requests import digest as request_digest
from olsf.service.live_state import LiveState, apply_decision, apply_event, check_ahead
from olsf.service.prometheus import Metrics
from olsf.service.snapshot import SnapshotError
from olsf.service.state_store import Lost, RequestKey, Stale, Store, StoredWarehouse, new_generation
from olsf.service.warehouse_log import Entry, Warehouse
from olsf.service.watchdog import Watchdog
from olsf.simulator import instance_io
from olsf.simulator.domain import Decision
from olsf.simulator.events import WmsEvent
from olsf.simulator.feasibility import InfeasibleDecision, check
from olsf.stages.spec import STAGE_NAMES

log = logging.getLogger("olsf.service")


def _keep_out_of_gc() -> None:
    """The live state is long-lived: move it out of the cyclic collector's generations.

    A full collection scans every tracked object; with a few L-15 warehouses in memory that
    stalls every request in flight for tens of milliseconds. Frozen objects are still freed
    by reference counting.
    """
    gc.freeze()


def _scoped(warehouse: Warehouse, request_id: str) -> RequestKey:
    """A call's request_id within its warehouse's registration: a new registration starts afresh."""
    return RequestKey(warehouse.generation, request_id)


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
    ):
        self.store = store
        self.policy_factory = policy_factory
        self.policy_name = policy_name
        self.deadline_ms = deadline_ms
        self.metrics = metrics or Metrics()
        self.warehouses: dict[str, Warehouse] = {}
        self.broken: dict[str, str] = {}  # warehouse -> why its stored log could not be recovered
        self._unrecovered: set[str] = set()  # stored, not rebuilt yet (recovery under way)
        self._recovery_lock = threading.Lock()
        self._registry_lock = threading.Lock()
        self._views: dict[str, Any] = {}  # warehouse -> its live view's trace so far (live_view.LiveTrace)
        self._views_lock = threading.Lock()  # (not the registry's: a registration of megabytes holds that one)
        self._watchdog = Watchdog()
        # Policies run under the GIL: decisions side by side only slow each other down, and a
        # policy that calls onnxruntime many times waits for the GIL after every call (a convoy
        # that pushed the learned heads past their deadline). One at a time, each runs as fast as
        # alone and its deadline measures its own work; requests queue for it instead.
        self._deciding = threading.BoundedSemaphore(concurrent_decisions)
        self.snapshot_every = snapshot_every
        self._snapshots: queue.Queue[Warehouse] = queue.Queue()
        if snapshot_every:
            threading.Thread(target=self._snapshot_worker, name="olsf-snapshots", daemon=True).start()
        self.ready = False
        self.metrics.watch(self._open_orders, self._busy_robots, lambda: len(self.warehouses))

    # ------------------------------------------------------------ recovery

    def recover(self) -> int:
        """Rebuild every stored warehouse; returns how many. Run in the background by
        ``olsf serve``: until it ends ``ready`` is False, and a request for a warehouse not
        yet rebuilt rebuilds that one first (lazily), so no warehouse waits for the others."""
        t0 = time.perf_counter()
        with self._recovery_lock:
            self._unrecovered = set(self.store.ids()) - set(self.warehouses)
        for wid in sorted(self._unrecovered):
            self._recover_one(wid)
        _keep_out_of_gc()
        self.ready = True
        if self.warehouses:
            log.info("recovered %d warehouses in %.2f s", len(self.warehouses), time.perf_counter() - t0)
        return len(self.warehouses)

    def _recover_one(self, warehouse_id: str) -> None:
        with self._recovery_lock:
            if warehouse_id not in self._unrecovered:
                return  # done already, or registered anew meanwhile
            stored = self.store.load(warehouse_id)
            try:
                if stored is not None:
                    self.warehouses[warehouse_id] = self._restore(stored)
            except Exception as exc:  # one bad log does not keep the others from being served
                self.broken[warehouse_id] = f"{type(exc).__name__}: {exc}"
                log.error("warehouse %s cannot be recovered, not served: %s", warehouse_id, exc)
            self._unrecovered.discard(warehouse_id)

    def _restore(self, stored: StoredWarehouse) -> Warehouse:
        """The warehouse from its newest snapshot and the log after it (the whole log if
        the snapshot cannot be used), its policies remembering every logged decision."""
        instance = instance_io.from_json(stored.registration["instance"])

        def fresh() -> Warehouse:
            policies = build_policies(self.policy_factory, self.policy_name, instance)
            state = LiveState(instance, order_book_closed=stored.registration["order_book_closed"])
            return Warehouse(stored.warehouse_id, instance, stored.registration, policies, state)

        warehouse = fresh()
        if stored.snapshot is not None:
            try:
                warehouse.start_from(stored.snapshot)
            except SnapshotError as exc:
                log.warning("the snapshot of warehouse %s is not used (%s): replaying its whole log", warehouse.id, exc)
                whole = self.store.load(stored.warehouse_id, snapshot=False)
                assert whole is not None  # just loaded with its snapshot
                stored, warehouse = whole, fresh()
        warehouse.replay_log(stored.log, stored.log_start)
        return warehouse

    def _reload(self, warehouse: Warehouse) -> bool:
        """The process's copy of a warehouse made the store's again, in place (its lock is
        held); False: the store lost it, and it is dropped from memory rather than served."""
        stored = self.store.load(warehouse.id)
        if stored is None:
            with self._registry_lock:
                if self.warehouses.get(warehouse.id) is warehouse:
                    del self.warehouses[warehouse.id]
            log.error("the store no longer holds warehouse %s: not serving it from memory", warehouse.id)
            return False
        warehouse.adopt(self._restore(stored))
        return True

    def _sync(self, warehouse: Warehouse) -> None:
        """Bring the copy level with the store (another process may have gone on): replay
        the log's tail, or reload on a new registration; NotFound if the store lost it."""
        version = self.store.version(warehouse.id)
        held, lost = warehouse.length, False
        if version is not None and not warehouse.uncertain:
            generation, length = version
            if generation == warehouse.generation and length >= held:
                if length > held:
                    warehouse.replay_log(self.store.tail(warehouse.id, held), held)
                return
            lost = generation == warehouse.generation  # a shorter log of the same registration
        if not self._reload(warehouse):  # the store lost it: dropped from memory
            raise NotFound(f"the store no longer holds warehouse {warehouse.id!r}; register it again", "warehouse_id")
        if lost:
            raise self._lost_entries(warehouse, held)

    def _lost_entries(self, warehouse: Warehouse, held: int) -> Conflict:
        """The store's log of this registration is shorter than the one this process held (a
        Redis restarted without its last writes): never taken up silently."""
        n = held - warehouse.length
        log.error(
            "the store lost the last %d log entries of warehouse %r (it holds %d, this process held %d): "
            "data was lost; the warehouse is now as the store holds it",
            n,
            warehouse.id,
            warehouse.length,
            held,
        )
        return Conflict(
            f"the store lost the last {n} log entries of warehouse {warehouse.id!r} (a Redis restarted without its "
            f"last writes): data was lost; the warehouse is now as the store holds it ({warehouse.length} entries, "
            "GET it for the summary); report again what happened since, then retry",
            "warehouse_id",
        )

    def _discover(self, warehouse_id: str) -> bool:
        """A warehouse another process registered: rebuilt here from the store."""
        stored = self.store.load(warehouse_id)
        if stored is None:
            return False
        restored = self._restore(stored)
        with self._registry_lock:
            self.warehouses.setdefault(warehouse_id, restored)
        return True

    # ------------------------------------------------------------ operations

    def register(self, warehouse_id: str, request: schemas.RegisterRequest) -> schemas.RegisterResponse:
        digest = request_digest(request)
        with self._registry_lock, collector_paused():
            prior = self._prior(warehouse_id, RequestKey(None, request.request_id), digest)
            if prior is not None:
                return schemas.RegisterResponse.model_validate(prior)
            try:
                instance = instance_io.from_json(request.instance, format_optional=True)
            except instance_io.InstanceError as exc:
                raise Invalid(str(exc).split(": ", 1)[-1], f"instance.{exc.field}") from None
            registration = {
                "instance": instance_io.to_json(instance),
                "order_book_closed": request.order_book_closed,
                "generation": new_generation(),  # scopes the request_ids of this registration's calls
            }
            policies = build_policies(self.policy_factory, self.policy_name, instance)
            warehouse = Warehouse(
                warehouse_id,
                instance,
                registration,
                policies,
                LiveState(instance, order_book_closed=request.order_book_closed),
            )
            with self._recovery_lock:  # a registration replaces what recovery would rebuild
                self._unrecovered.discard(warehouse_id)
            # the first decision, known from the registration alone (service/decided_ahead.py)
            warehouse.ahead = decide_ahead(policies, warehouse.state, 0, self._deciding, self._watchdog)
            old = self.warehouses.get(warehouse_id)
            response = schemas.RegisterResponse(
                warehouse_id=warehouse_id,
                request_id=request.request_id,
                replaced=old is not None,
                summary=self._summary(warehouse),
            )
            record = {"digest": digest, "response": response.model_dump(mode="json")}
            with old.lock if old is not None else contextlib.nullcontext():  # a decision in flight finishes first
                lease = self.store.lease(warehouse_id)  # and one in another process
                try:
                    self.store.register(warehouse_id, registration, request.request_id, record)
                finally:
                    self.store.release(warehouse_id, lease)
                self.warehouses[warehouse_id] = warehouse
            self.broken.pop(warehouse_id, None)
            _keep_out_of_gc()
            return response

    def report(self, warehouse_id: str, request: schemas.EventsRequest) -> schemas.EventsResponse:
        digest = request_digest(request)
        warehouse = self._locked(warehouse_id)
        try:
            prior = self._prior(warehouse_id, _scoped(warehouse, request.request_id), digest)
            if prior is not None:
                return schemas.EventsResponse.model_validate(prior)
            events = tuple(codec.event_from_body(b) for b in request.events)
            self._apply_events(warehouse, events)
            self._drop_ahead(warehouse)
            entry = Entry(events)
            response = schemas.EventsResponse(
                warehouse_id=warehouse_id,
                request_id=request.request_id,
                applied=len(events),
                summary=self._summary(warehouse, len(events)),
            )
            self._commit(warehouse, entry, request.request_id, digest, response)
            return response
        finally:
            self._release(warehouse)

    def assign(self, warehouse_id: str, request: schemas.AssignRequest) -> schemas.AssignResponse:
        t0 = time.perf_counter()
        digest = request_digest(request)
        warehouse = self._locked(warehouse_id)
        try:
            timing = {"lock_wait": time.perf_counter() - t0}
            prior = self._prior(warehouse_id, _scoped(warehouse, request.request_id), digest)
            if prior is not None:
                return schemas.AssignResponse.model_validate(prior)
            t = time.perf_counter()
            events = tuple(codec.event_from_body(b) for b in request.events)
            self._apply_events(warehouse, events)
            now = warehouse.state.now
            try:
                response, entry = self._decide_and_apply(warehouse, request, events, timing, t, t0)
            except ServiceError:  # rejected before the decision was applied: only the events and the time moved
                if events:
                    warehouse.rebuild()
                else:
                    warehouse.state.now = now
                raise
            except Exception:  # nothing of a failed request stays applied
                warehouse.rebuild()
                raise
            self._commit(warehouse, entry, request.request_id, digest, response)
            return response
        finally:
            self._release(warehouse)

    def _decide_and_apply(
        self, warehouse: Warehouse, request, events, timing, t, t0
    ) -> tuple[schemas.AssignResponse, Entry]:
        state = warehouse.state
        if request.now_s is not None:
            if request.now_s < state.now:
                raise Conflict(f"now_s {request.now_s:g} is before the warehouse's time {state.now:g} s", "now_s")
            check_ahead(state, request.now_s, "now_s")
            state.now = request.now_s
        timing["events"] = time.perf_counter() - t
        budget_ms = min(request.deadline_ms or self.deadline_ms, self.deadline_ms)
        ahead = warehouse.ahead
        if ahead is not None and ahead.fits(warehouse.length, state.now, len(events)):
            warehouse.ahead = None
            timing.update(ahead.stage_seconds, ahead=ahead.seconds, queue=0.0, policy=0.0)
            self.metrics.decided_ahead.labels("used").inc()
            return self._applied(warehouse, request, events, ahead.decision, "primary", None, timing, t0)
        self._drop_ahead(warehouse)
        t = time.perf_counter()
        with self._deciding:
            # the deadline rule (docs/service.md): the budget is the decision's own, from here, once
            # the warehouse and a decision slot are held; the waits for them are reported, not spent
            started = time.perf_counter()
            timing["queue"] = started - t
            decision, source, reason = self._decide(warehouse, started + budget_ms / 1000.0, timing)
        return self._applied(warehouse, request, events, decision, source, reason, timing, t0)

    def _applied(
        self,
        warehouse: Warehouse,
        request: schemas.AssignRequest,
        events: tuple[WmsEvent, ...],
        decision: Decision,
        source: str,
        reason: schemas.FallbackReason | Literal["late"] | None,
        timing: dict[str, float],
        t0: float,
    ) -> tuple[schemas.AssignResponse, Entry]:
        """The decision applied to the state, and the response and log entry that say so."""
        state = warehouse.state
        t = time.perf_counter()
        try:
            apply_decision(state, decision, checked=source == "primary")  # _decide checked the primary's
        except InfeasibleDecision as exc:  # C-SGH broke a rule: a bug, never the client's fault
            raise ServiceError(f"the fallback policy's decision was rejected: {exc}") from None
        timing["apply"] = time.perf_counter() - t
        label = warehouse.policies.primary_name if source == "primary" else FALLBACK
        # the order head ran out of its share of the budget: C-SGH's rule opened the slots left
        order_label = f"{label}+csgh" if source == "primary" and "order_rule" in timing else label
        timing["total"] = time.perf_counter() - t0
        response = schemas.AssignResponse(
            warehouse_id=warehouse.id,
            request_id=request.request_id,
            epoch=warehouse.decisions + 1,
            now_s=state.now,
            decision=schemas.DecisionBody.model_validate(codec.decision_to_json(decision)),
            policy=schemas.PolicyParts(order=order_label, tote=label, robot=label),
            fallback_reason=reason if source == "fallback" and reason != "late" else None,  # "late": the primary's
            timing_ms={k: round(v * 1000.0, 3) for k, v in timing.items()},
        )
        tried = source == "fallback" and reason != "model-missing"
        return response, Entry(events, state.now, decision, source, tried)

    def summary(self, warehouse_id: str) -> schemas.WarehouseSummary:
        warehouse = self._locked(warehouse_id)
        try:
            return self._summary(warehouse)
        finally:
            self._release(warehouse)

    def view(self, warehouse_id: str) -> str:
        """The live replay page of a warehouse (service/live_view.py), built outside its lock:
        the lock is held only to read where the log ends, and the page drawn from the log up
        to there, each view turning only the entries since the one before."""
        from olsf.service import live_view

        warehouse = self._locked(warehouse_id)
        try:
            generation, length = warehouse.generation, warehouse.length
            instance, policy = warehouse.instance, warehouse.policies.primary_name
        finally:
            self._release(warehouse)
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
                trace.extend(raw)
            return live_view.page(warehouse_id, trace)

    # ------------------------------------------------------------ deciding

    def _decide(
        self, warehouse: Warehouse, due: float, timing: dict[str, float]
    ) -> tuple[Decision, str, schemas.FallbackReason | Literal["late"] | None]:
        """The primary's decision by ``due`` (a ``perf_counter`` time), keeping back what the
        fallback needs (1.5 times its last time in this warehouse and 2 ms, at most half the
        budget; before it was measured, half for the first decision, a fifth after); else C-SGH's.

        A primary that finishes late with a valid decision is used as it is (reason ``late``):
        recomputing it with the fallback could only answer later still."""
        policies = warehouse.policies
        state = warehouse.state
        reason: schemas.FallbackReason | Literal["late"] | None = None
        t = time.perf_counter()
        if policies.primary is None:
            reason = "model-missing"
        else:
            budget = max(due - t, 0.0)
            reserve = 0.5 * budget
            if warehouse.fallback_s is not None:  # with a margin: C-SGH's time varies from epoch to epoch
                reserve = min(reserve, 1.5 * warehouse.fallback_s + 0.002)
            elif warehouse.decisions:  # not yet measured; the first decision (every slot free) is C-SGH's heaviest
                reserve = 0.2 * budget
            deadline = time.monotonic() + budget - reserve
            token = self._watchdog.arm(deadline, policies.cancel)
            try:
                decision = policies.decide_primary(state, deadline)
                late = time.monotonic() > deadline
                check(state, decision)
                if late:
                    reason = "late"
            except DEADLINE_ERRORS:
                reason = "deadline"
            except InfeasibleDecision as exc:
                log.warning(
                    "policy %s gave an infeasible decision in warehouse %s: %s",
                    policies.primary_name,
                    warehouse.id,
                    exc,
                )
                reason = "infeasible"
            except Exception:
                if time.monotonic() > deadline:  # a run stopped by the watchdog fails with the runtime's own error
                    reason = "deadline"
                else:
                    log.exception("policy %s failed in warehouse %s", policies.primary_name, warehouse.id)
                    reason = "model-error"
            finally:
                self._watchdog.disarm(token)
            stages = policies.primary_timing()
            for stage in (*STAGE_NAMES, "order_rule"):
                if stage in stages:
                    timing[stage] = stages[stage]
        timing["policy"] = time.perf_counter() - t
        if reason is None:
            return decision, "primary", None
        if reason == "late":
            self.metrics.late.inc()
            return decision, "primary", reason
        self.metrics.fallbacks.labels(reason).inc()
        t = time.perf_counter()
        decision = policies.fallback.decide(state)
        timing["fallback"] = warehouse.fallback_s = time.perf_counter() - t
        return decision, "fallback", reason

    # ------------------------------------------------------------ helpers

    def _locked(self, warehouse_id: str) -> Warehouse:
        """The warehouse, held: its lock in this process and its lease in the store (against
        other processes), level with the store. The caller calls ``_release``."""
        while True:
            warehouse = self.warehouses.get(warehouse_id)
            if warehouse is None and warehouse_id in self._unrecovered:
                self._recover_one(warehouse_id)
                continue
            if warehouse is None:
                if warehouse_id in self.broken:
                    raise Unavailable(
                        f"warehouse {warehouse_id!r} could not be recovered from the store "
                        f"({self.broken[warehouse_id]}); register it again",
                        "warehouse_id",
                    )
                if self._discover(warehouse_id):
                    continue
                raise NotFound(
                    f"no warehouse {warehouse_id!r}; register it with PUT /v1/warehouses/{warehouse_id}", "warehouse_id"
                )
            warehouse.lock.acquire()
            if self.warehouses.get(warehouse_id) is not warehouse:
                warehouse.lock.release()  # replaced while we waited
                continue
            try:
                warehouse.lease = self.store.lease(warehouse_id)
                try:
                    self._sync(warehouse)
                except BaseException:
                    self.store.release(warehouse_id, warehouse.lease)
                    raise
            except BaseException:
                warehouse.lock.release()
                raise
            return warehouse

    def _release(self, warehouse: Warehouse) -> None:
        try:
            self.store.release(warehouse.id, warehouse.lease)
        except Unavailable:
            log.warning("the lease of warehouse %s could not be released; it expires by itself", warehouse.id)
        finally:
            warehouse.lock.release()

    def _prior(self, warehouse_id: str, key: RequestKey, digest: str) -> dict[str, Any] | None:
        record = self.store.request(warehouse_id, key)
        if record is None:
            return None
        if record["digest"] != digest:
            raise Conflict(f"request_id {key.request_id!r} was used before with a different body", "request_id")
        return record["response"]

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
        record = {"digest": digest, "response": response.model_dump(mode="json")}
        key = _scoped(warehouse, request_id)
        try:
            self.store.append(
                warehouse.id, entry.to_json(), key, record, generation=warehouse.generation, length=warehouse.length
            )
        except (Lost, Stale) as exc:
            held = warehouse.length
            if not self._reload(warehouse):
                raise NotFound(
                    f"the store no longer holds warehouse {warehouse.id!r} (a Redis restarted without persistence "
                    "loses every warehouse); register it again",
                    "warehouse_id",
                ) from None
            if isinstance(exc, Stale) and warehouse.length < held:
                raise self._lost_entries(warehouse, held) from None
            what = "registered again" if isinstance(exc, Lost) else "changed by another service process"
            raise Conflict(
                f"warehouse {warehouse.id!r} was {what}; nothing was applied, retry", "warehouse_id"
            ) from None
        except Unavailable:
            try:
                landed = self.store.request(warehouse.id, key)
            except Unavailable:
                warehouse.uncertain = True  # settled by the store on the next request
                raise
            if landed is None or landed.get("digest") != digest:
                warehouse.rebuild()  # not stored: not applied
                raise
        warehouse.logged(entry)
        due = self.snapshot_every and len(warehouse.tail) >= self.snapshot_every  # (a synced tail can pass the mark)
        if due and not warehouse.snapshot_queued and warehouse.policies.snapshottable:
            warehouse.snapshot_queued = True
            self._snapshots.put(warehouse)

    # ------------------------------------------------------------ snapshots

    def _snapshot_worker(self) -> None:
        """Takes the snapshots that fell due, off the request path: a request waits for one
        only if it is for the same warehouse."""
        while True:
            warehouse = self._snapshots.get()
            try:
                with warehouse.lock:
                    current = self.warehouses.get(warehouse.id) is warehouse and not warehouse.uncertain
                    if current and len(warehouse.tail) >= self.snapshot_every:
                        t = time.perf_counter()
                        base = warehouse.take_snapshot()
                        self.store.save_snapshot(
                            warehouse.id, base.data, generation=warehouse.generation, length=base.length
                        )
                        self.metrics.snapshots.inc()
                        self.metrics.snapshot_seconds.inc(time.perf_counter() - t)
            except Exception as exc:  # a snapshot saves time; the log stays the truth
                log.warning("snapshot of warehouse %s not saved: %s", warehouse.id, exc)
            finally:
                warehouse.snapshot_queued = False
                self._snapshots.task_done()

    def wait_for_snapshots(self) -> None:
        """Until the snapshots due have been taken (tests, shutdown)."""
        self._snapshots.join()

    def _summary(self, warehouse: Warehouse, new_events: int = 0) -> schemas.WarehouseSummary:
        s = warehouse.state
        orders = {"pending": 0, "open": 0, "done": 0}
        for order in s.orders.values():
            if order.status in orders:
                orders[order.status] += 1
        totes = {"storage": 0, "station": 0, "robot": 0, "reserved": 0}
        for tote in s.totes.values():
            totes[tote.where] += 1
            totes["reserved"] += tote.move is not None
        return schemas.WarehouseSummary(
            warehouse_id=warehouse.id,
            name=warehouse.instance.name,
            system=warehouse.instance.system,
            now_s=s.now,
            order_book_closed=s.order_book_closed,
            orders=orders,
            totes=totes,
            robots={"idle": len(s.idle_robots), "busy": len(s.robots) - len(s.idle_robots)},
            events_applied=warehouse.events_applied + new_events,
            decisions=warehouse.decisions,
            policy=warehouse.policies.primary_name if warehouse.policies.primary is not None else FALLBACK,
        )

    def _open_orders(self) -> float:
        return float(
            sum(len(st.open_orders) for w in list(self.warehouses.values()) for st in w.state.stations.values())
        )

    def _busy_robots(self) -> float:
        return float(sum(len(w.state.robots) - len(w.state.idle_robots) for w in list(self.warehouses.values())))
