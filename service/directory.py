"""The warehouses one service process holds, and how each is found, rebuilt and held.

A warehouse is in memory (registered or rebuilt here), stored but not rebuilt yet
(recovery under way: the first request for it rebuilds it, so none waits for the others),
registered by another process (rebuilt from the store on first use), or broken (its stored
log could not be replayed: refused, with no replay, until registered again, here or by
another process). A rebuild reads the store and replays outside the lock that keeps the
directory's books, so a slow one holds up only the requests for its own warehouse. Every request holds its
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
from dataclasses import dataclass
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


@dataclass(frozen=True, slots=True)
class Broken:
    """A stored registration whose log could not be replayed: refused (without a replay) while
    the store holds that registration (``generation``), until it is registered again."""

    generation: str
    reason: str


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
        self.broken: dict[str, Broken] = {}  # warehouse -> why its stored log could not be recovered
        self.unrecovered: set[str] = set()  # stored, not rebuilt yet (recovery under way)
        self._rebuilding: dict[str, threading.Event] = {}  # warehouse -> set once its rebuild under way ends
        #: guards ``unrecovered``, ``_rebuilding`` and what a rebuild puts in ``warehouses``
        #: and ``broken``; never held across a store call or a replay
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
        return self._mark(self.store.ids(), set())

    def _mark(self, ids: list[str], elsewhere: set[str]) -> list[str]:
        """Mark to be rebuilt those of ``ids`` not in memory, not being rebuilt, not broken,
        and not owned by another live process (``elsewhere``)."""
        with self._recovery_lock:
            found = set(ids) - elsewhere - self.warehouses.keys() - self._rebuilding.keys() - self.broken.keys()
            self.unrecovered |= found
            return sorted(found)

    def recover(self, elsewhere: Callable[[list[str]], set[str]] | None = None) -> int:
        """Rebuild every stored warehouse, but those another live process owns (``elsewhere``
        names them among the stored ids: rebuilding one here would replay its log for nothing;
        it is rebuilt here if it comes to be served here), each then held once: taken by this
        process, level with the store. Returns how many are in memory. Unavailable: the store
        went away; the warehouses not rebuilt yet stay marked (a request rebuilds its own) and
        a pass again goes on with them."""
        t0 = time.perf_counter()
        ids = self.store.ids()
        others = elsewhere(ids) if elsewhere is not None else set()
        for warehouse_id in self._mark(ids, others):
            if self._rebuild(warehouse_id, recovering=True) and warehouse_id in self.warehouses:
                try:
                    with self.held(warehouse_id):
                        pass
                except NotFound:  # the store lost it meanwhile
                    continue
        if self.warehouses or others:
            log.info(
                "recovered %d warehouses in %.2f s; %d owned by other processes, left to them",
                len(self.warehouses),
                time.perf_counter() - t0,
                len(others),
            )
        return len(self.warehouses)

    def _rebuild(self, warehouse_id: str, *, recovering: bool = False) -> bool:
        """Rebuild a stored warehouse (marked by recovery, or registered by another process)
        from the store; False: the store does not hold it (``recovering``: or it is no longer
        marked, registered anew meanwhile: nothing for recovery to do). The store read and the replay run
        outside ``_recovery_lock``, which guards only the bookkeeping: a request for another
        warehouse (or a registration) goes on meanwhile, one for this warehouse waits for this
        rebuild, and a registration meanwhile wins over its copy (:meth:`claim` drops it). A
        log that cannot be replayed marks the warehouse broken; Unavailable (the store could
        not be read) leaves it as it was, to be rebuilt by the next request."""
        with self._recovery_lock:
            if warehouse_id in self.warehouses:
                return True  # rebuilt or registered meanwhile
            under_way = self._rebuilding.get(warehouse_id)
            if under_way is None:
                marked = warehouse_id in self.unrecovered
                if recovering and not marked:
                    return False
                self.unrecovered.discard(warehouse_id)
                mine = self._rebuilding[warehouse_id] = threading.Event()
        if under_way is not None:
            under_way.wait()
            return True  # looked up again: in memory, broken, or not stored after all
        try:
            rebuilt = self._rebuilt(warehouse_id)
        except BaseException:
            with self._recovery_lock:
                if self._rebuilding.get(warehouse_id) is mine:
                    del self._rebuilding[warehouse_id]
                    if marked:
                        self.unrecovered.add(warehouse_id)  # still to be rebuilt
            mine.set()
            raise
        with self._recovery_lock:
            if self._rebuilding.get(warehouse_id) is mine:  # not claimed by a registration meanwhile
                del self._rebuilding[warehouse_id]
                if isinstance(rebuilt, Broken):
                    self.broken[warehouse_id] = rebuilt
                elif rebuilt is not None:
                    self.warehouses.setdefault(warehouse_id, rebuilt)
        mine.set()
        return rebuilt is not None

    def _rebuilt(self, warehouse_id: str) -> Warehouse | Broken | None:
        """The warehouse as stored; Broken if its log cannot be replayed; None if not stored."""
        stored = self.store.load(warehouse_id)
        if stored is None:
            return None
        try:
            return self.restore(stored)
        except Unavailable:
            raise
        except Exception as exc:  # one bad log does not keep the others from being served
            log.error("warehouse %s cannot be recovered, not served: %s", warehouse_id, exc)
            return Broken(stored.generation, f"{type(exc).__name__}: {exc}")

    def _still_broken(self, warehouse_id: str, broken: Broken) -> bool:
        """Whether the store still holds the registration whose log could not be replayed; if
        not (registered again, maybe by another process, or deleted), the mark is dropped."""
        version = self.store.version(warehouse_id)
        if version is not None and version[0] == broken.generation:
            return True
        with self._recovery_lock:
            if self.broken.get(warehouse_id) is broken:
                del self.broken[warehouse_id]
        return False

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
        """A registration under way replaces what recovery would rebuild (or is rebuilding)."""
        with self._recovery_lock:
            self.unrecovered.discard(warehouse_id)
            self._rebuilding.pop(warehouse_id, None)  # its copy, once rebuilt, is dropped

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
                if warehouse.lease is not None:  # (None: released by the request's append)
                    self.store.release(warehouse.id, warehouse.lease)
                    warehouse.lease = None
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
                    self.sync(warehouse, warehouse.lease.version)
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
        broken = self.broken.get(warehouse_id)
        if broken is not None and self._still_broken(warehouse_id, broken):
            raise Unavailable(
                f"warehouse {warehouse_id!r} could not be recovered from the store "
                f"({broken.reason}); register it again",
                "warehouse_id",
            )
        if self._rebuild(warehouse_id):  # (marked by recovery, or registered by another process)
            return None
        raise NotFound(
            f"no warehouse {warehouse_id!r}; register it with PUT /v1/warehouses/{warehouse_id}", "warehouse_id"
        )

    # ------------------------------------------------------------ level with the store

    def sync(self, warehouse: Warehouse, version: tuple[str, int] | None) -> None:
        """Bring the copy level with the store's ``version`` of it (read with the lease; another
        process may have gone on): replay the log's tail, or reload on a new registration;
        NotFound if the store lost it."""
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
