"""The warehouses one service process holds, and how each is found, rebuilt and held.

A warehouse is in memory (registered or rebuilt here), stored but not rebuilt yet
(recovery under way: the first request for it rebuilds it, so none waits for the others),
registered by another process (rebuilt from the store on first use), or broken (its stored
log could not be replayed: refused until registered again). Every request holds its
warehouse through :meth:`WarehouseDirectory.held`: the warehouse's lock in this process,
the store's lease against the other processes, and the copy made level with the store
first (another process may have gone on); both are released however the request ends.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

from olsf.service.errors import Conflict, NotFound, Unavailable
from olsf.service.fallback import PolicyFactory, build_policies
from olsf.service.live_state import LiveState
from olsf.service.snapshot import SnapshotError
from olsf.service.state_store import Store, StoredWarehouse
from olsf.service.warehouse_log import Warehouse
from olsf.simulator import instance_io
from olsf.simulator.domain import Instance

log = logging.getLogger("olsf.service")


class WarehouseDirectory:
    """The registry of warehouses in memory, with recovery and discovery from the store."""

    def __init__(
        self,
        store: Store,
        policy_factory: PolicyFactory,
        policy_name: str,
        chosen: Callable[[str], PolicyFactory] | None = None,
    ):
        self.store = store
        self.policy_factory = policy_factory
        self.policy_name = policy_name
        self._chosen = chosen  # the factory of a policy a registration names (its ``policy``)
        self.warehouses: dict[str, Warehouse] = {}
        self.broken: dict[str, str] = {}  # warehouse -> why its stored log could not be recovered
        self.unrecovered: set[str] = set()  # stored, not rebuilt yet (recovery under way)
        self._recovery_lock = threading.Lock()
        #: held by a registration (megabytes of instance: not the lock a view or a snapshot waits for)
        self.registry_lock = threading.Lock()

    def build(self, warehouse_id: str, instance: Instance, registration: dict[str, Any]) -> Warehouse:
        """A warehouse as registered: its policies new, its state the registration's."""
        name = registration.get("policy")  # the warehouse's own, checked when it was registered
        if name is not None and self._chosen is not None:
            policies = build_policies(self._chosen(name), name, instance)
        else:
            policies = build_policies(self.policy_factory, self.policy_name, instance)
        state = LiveState(instance, order_book_closed=registration["order_book_closed"])
        return Warehouse(warehouse_id, instance, registration, policies, state)

    # ------------------------------------------------------------ recovery

    def find_stored(self) -> list[str]:
        """The stored warehouses not in memory, now marked to be rebuilt (on first use, or by :meth:`recover`)."""
        with self._recovery_lock:
            self.unrecovered = set(self.store.ids()) - set(self.warehouses)
            return sorted(self.unrecovered)

    def recover(self) -> int:
        """Rebuild every stored warehouse; returns how many are in memory."""
        t0 = time.perf_counter()
        for warehouse_id in self.find_stored():
            self.recover_one(warehouse_id)
        if self.warehouses:
            log.info("recovered %d warehouses in %.2f s", len(self.warehouses), time.perf_counter() - t0)
        return len(self.warehouses)

    def recover_one(self, warehouse_id: str) -> None:
        with self._recovery_lock:
            if warehouse_id not in self.unrecovered:
                return  # done already, or registered anew meanwhile
            stored = self.store.load(warehouse_id)
            try:
                if stored is not None:
                    self.warehouses[warehouse_id] = self.restore(stored)
            except Exception as exc:  # one bad log does not keep the others from being served
                self.broken[warehouse_id] = f"{type(exc).__name__}: {exc}"
                log.error("warehouse %s cannot be recovered, not served: %s", warehouse_id, exc)
            self.unrecovered.discard(warehouse_id)

    def restore(self, stored: StoredWarehouse) -> Warehouse:
        """The warehouse from its newest snapshot and the log after it (the whole log if
        the snapshot cannot be used), its policies remembering every logged decision."""
        instance = instance_io.from_json(stored.registration["instance"])
        warehouse = self.build(stored.warehouse_id, instance, stored.registration)
        if stored.snapshot is not None:
            try:
                warehouse.start_from(stored.snapshot)
            except SnapshotError as exc:
                log.warning("the snapshot of warehouse %s is not used (%s): replaying its whole log", warehouse.id, exc)
                whole = self.store.load(stored.warehouse_id, snapshot=False)
                assert whole is not None  # just loaded with its snapshot
                stored, warehouse = whole, self.build(stored.warehouse_id, instance, stored.registration)
        warehouse.replay_log(stored.log, stored.log_start)
        return warehouse

    # ------------------------------------------------------------ registration

    def claim(self, warehouse_id: str) -> None:
        """A registration under way replaces what recovery would rebuild."""
        with self._recovery_lock:
            self.unrecovered.discard(warehouse_id)

    def install(self, warehouse: Warehouse, request_id: str, record: dict[str, Any]) -> None:
        """A registration stored and served from now on, replacing the warehouse of its id
        (a decision in flight for the old one finishes first, here and in another process).
        The caller holds ``registry_lock``."""
        old = self.warehouses.get(warehouse.id)
        if old is not None:
            old.lock.acquire()
        try:
            lease = self.store.lease(warehouse.id)
            try:
                self.store.register(warehouse.id, warehouse.registration, request_id, record)
            finally:
                self.store.release(warehouse.id, lease)
            self.warehouses[warehouse.id] = warehouse
        finally:
            if old is not None:
                old.lock.release()
        self.broken.pop(warehouse.id, None)

    def is_current(self, warehouse: Warehouse) -> bool:
        """Whether ``warehouse`` is the one served under its id (not replaced or dropped)."""
        return self.warehouses.get(warehouse.id) is warehouse

    # ------------------------------------------------------------ holding

    @contextmanager
    def held(self, warehouse_id: str) -> Iterator[Warehouse]:
        """The warehouse, held (module docstring), level with the store; released on leaving."""
        warehouse = self._acquire(warehouse_id)
        try:
            yield warehouse
        finally:
            try:
                self.store.release(warehouse.id, warehouse.lease)
            except Unavailable:
                log.warning("the lease of warehouse %s could not be released; it expires by itself", warehouse.id)
            finally:
                warehouse.lock.release()

    def _acquire(self, warehouse_id: str) -> Warehouse:
        while True:
            warehouse = self._find(warehouse_id)
            if warehouse is None:
                continue  # rebuilt or discovered just now: looked up again
            warehouse.lock.acquire()
            if not self.is_current(warehouse):
                warehouse.lock.release()  # replaced while we waited
                continue
            try:
                warehouse.lease = self.store.lease(warehouse_id)
                try:
                    self.sync(warehouse)
                except BaseException:
                    self.store.release(warehouse_id, warehouse.lease)
                    raise
            except BaseException:
                warehouse.lock.release()
                raise
            return warehouse

    def _find(self, warehouse_id: str) -> Warehouse | None:
        """The warehouse in memory; None after rebuilding or discovering it (look again);
        Unavailable for a broken one, NotFound for one nobody registered."""
        warehouse = self.warehouses.get(warehouse_id)
        if warehouse is not None:
            return warehouse
        if warehouse_id in self.unrecovered:
            self.recover_one(warehouse_id)
            return None
        if warehouse_id in self.broken:
            raise Unavailable(
                f"warehouse {warehouse_id!r} could not be recovered from the store "
                f"({self.broken[warehouse_id]}); register it again",
                "warehouse_id",
            )
        if self._discover(warehouse_id):
            return None
        raise NotFound(
            f"no warehouse {warehouse_id!r}; register it with PUT /v1/warehouses/{warehouse_id}", "warehouse_id"
        )

    def _discover(self, warehouse_id: str) -> bool:
        """A warehouse another process registered: rebuilt here from the store."""
        stored = self.store.load(warehouse_id)
        if stored is None:
            return False
        restored = self.restore(stored)
        with self.registry_lock:
            self.warehouses.setdefault(warehouse_id, restored)
        return True

    # ------------------------------------------------------------ level with the store

    def sync(self, warehouse: Warehouse) -> None:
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
        if not self.reload(warehouse):  # the store lost it: dropped from memory
            raise NotFound(f"the store no longer holds warehouse {warehouse.id!r}; register it again", "warehouse_id")
        if lost:
            raise self.lost_entries(warehouse, held)

    def reload(self, warehouse: Warehouse) -> bool:
        """The process's copy of a warehouse made the store's again, in place (its lock is
        held); False: the store lost it, and it is dropped from memory rather than served."""
        stored = self.store.load(warehouse.id)
        if stored is None:
            # not under registry_lock: a registration holds it while it waits for this very
            # warehouse's lock (install), which the caller holds: the two would wait for each
            # other. That lock is enough: no registration can replace the warehouse meanwhile.
            if self.is_current(warehouse):
                del self.warehouses[warehouse.id]
            log.error("the store no longer holds warehouse %s: not serving it from memory", warehouse.id)
            return False
        warehouse.adopt(self.restore(stored))
        return True

    @staticmethod
    def lost_entries(warehouse: Warehouse, held: int) -> Conflict:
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
