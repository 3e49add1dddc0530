"""The background thread that snapshots warehouses, off the request path.

Every ``every`` log entries of a warehouse (its tail since the newest snapshot) a commit
offers it here; one thread takes the snapshots in turn (:mod:`olsf.service.snapshot`: the
bytes) and saves them to the store, so that recovery and a rejected request replay only
the log after it. A request waits for a snapshot only if it is for the same warehouse. A
snapshot only saves time: one that fails is logged and the log stays the truth.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Callable

from olsf.service.prometheus import Metrics
from olsf.service.state_store import Store
from olsf.service.warehouse_log import Warehouse

log = logging.getLogger("olsf.service")


class SnapshotWorker:
    def __init__(self, store: Store, metrics: Metrics, every: int, is_current: Callable[[Warehouse], bool]):
        """``every``: log entries between snapshots (0: none); ``is_current``: whether a
        warehouse is still the one served under its id (one replaced meanwhile is skipped)."""
        self.store, self.metrics, self.every, self.is_current = store, metrics, every, is_current
        self._due: queue.Queue[Warehouse] = queue.Queue()
        if every:
            threading.Thread(target=self._run, name="olsf-snapshots", daemon=True).start()

    def offer(self, warehouse: Warehouse) -> None:
        """After a commit (the warehouse held): queue its snapshot if one fell due."""
        due = self.every and len(warehouse.tail) >= self.every  # (a synced tail can pass the mark)
        if due and not warehouse.snapshot_queued and warehouse.policies.snapshottable:
            warehouse.snapshot_queued = True
            self._due.put(warehouse)

    def wait(self) -> None:
        """Until the snapshots due have been taken (tests, shutdown)."""
        self._due.join()

    def save(self, warehouse: Warehouse, *, at_least: int = 1) -> bool:
        """Snapshot the warehouse at its log's end and save it, under its lock (the background
        thread's, every ``every`` entries, and the drain's, ``service/ownership.py``). Skipped
        (False) when it was replaced meanwhile, its copy is uncertain, its policies cannot be
        snapshotted, or fewer than ``at_least`` entries came since its newest snapshot; one
        that fails is logged (False): a snapshot saves time, the log stays the truth."""
        try:
            with warehouse.lock:
                if (
                    not self.is_current(warehouse)
                    or warehouse.uncertain
                    or not warehouse.policies.snapshottable
                    or len(warehouse.tail) < max(at_least, 1)
                ):
                    return False
                t = time.perf_counter()  # (the snapshot's own time, not the wait for the lock)
                base = warehouse.take_snapshot()
                self.store.save_snapshot(warehouse.id, base.data, generation=warehouse.generation, length=base.length)
        except Exception as exc:
            log.warning("snapshot of warehouse %s not saved: %s", warehouse.id, exc)
            return False
        self.metrics.snapshots.inc()
        self.metrics.snapshot_seconds.inc(time.perf_counter() - t)
        return True

    def _run(self) -> None:
        while True:
            warehouse = self._due.get()
            try:
                self.save(warehouse, at_least=self.every)
            finally:
                warehouse.snapshot_queued = False
                self._due.task_done()
