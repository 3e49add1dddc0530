"""Prometheus metrics of the service, in a registry of its own (one per service object).

One process serves both transports, so one registry sees everything (no multiprocess mode
needed). Label values are bounded: transports, policy names, error codes, fallback
reasons; never a warehouse, order or request id.
"""

from __future__ import annotations

from collections.abc import Callable

from prometheus_client import (
    CollectorRegistry,
    Counter,
    Gauge,
    Histogram,
    generate_latest,
)
from prometheus_client.exposition import CONTENT_TYPE_LATEST

#: 0.5 ms to 250 ms; 50 ms is the default deadline.
ASSIGN_BUCKETS = (0.0005, 0.001, 0.002, 0.005, 0.01, 0.02, 0.03, 0.05, 0.1, 0.25)
CONTENT_TYPE = CONTENT_TYPE_LATEST


class Metrics:
    def __init__(self) -> None:
        self.registry = CollectorRegistry()
        r = self.registry
        self.assign_duration = Histogram(
            "olsf_assign_duration_seconds",
            "Time to answer one assign request, in the server, end to end",
            ["transport", "policy"],
            buckets=ASSIGN_BUCKETS,
            registry=r,
        )
        self.requests = Counter("olsf_requests", "Requests handled", ["transport", "operation"], registry=r)
        self.errors = Counter(
            "olsf_errors", "Requests answered with an error, by error code", ["transport", "code"], registry=r
        )
        self.fallbacks = Counter(
            "olsf_fallbacks", "Decisions answered by C-SGH instead of the configured policy", ["reason"], registry=r
        )
        self.late = Counter(
            "olsf_late_decisions", "Decisions of the configured policy that finished after their deadline", registry=r
        )
        self.decided_ahead = Counter(
            "olsf_decided_ahead",
            "First decisions made at registration: used by the first assign, or dropped (the state changed first)",
            ["outcome"],
            registry=r,
        )
        self.snapshots = Counter("olsf_snapshots", "Snapshots of a warehouse's state taken", registry=r)
        self.snapshot_seconds = Counter(
            "olsf_snapshot_seconds", "Time spent taking and saving snapshots (in the background)", registry=r
        )
        self.open_orders = Gauge("olsf_open_orders", "Orders open at stations, all warehouses", registry=r)
        self.busy_robots = Gauge("olsf_busy_robots", "Robots carrying out a plan, all warehouses", registry=r)
        self.warehouses = Gauge("olsf_warehouses", "Registered warehouses", registry=r)

    def watch(
        self, open_orders: Callable[[], float], busy_robots: Callable[[], float], warehouses: Callable[[], float]
    ) -> None:
        """Gauges read the live state when scraped."""
        self.open_orders.set_function(open_orders)
        self.busy_robots.set_function(busy_robots)
        self.warehouses.set_function(warehouses)

    def exposition(self) -> bytes:
        return generate_latest(self.registry)
