"""A warehouse's summary, as a register, an events report and a GET answer it."""

from __future__ import annotations

from olsf.service import schemas
from olsf.service.fallback import FALLBACK
from olsf.service.warehouse_log import Warehouse


def summarize(warehouse: Warehouse, new_events: int = 0) -> schemas.WarehouseSummary:
    """The counts of ``warehouse`` now; ``new_events``: events applied by the request being answered, not logged yet."""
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
