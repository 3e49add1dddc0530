"""What an instance's orders and stock measure: the figures that tell order profiles apart.

``olsf instance --describe`` prints them beside the drawn profile's parameters, and the
site workflow compares a site's history with the family through them.
"""

from __future__ import annotations

from collections import Counter

import numpy as np

from olsf.simulator.domain import Instance


def mean_tote_units(instance: Instance) -> float:
    """Mean units per tote of the stock at the start (0 without totes)."""
    return sum(t.qty for t in instance.totes) / len(instance.totes) if instance.totes else 0.0


def measure(instance: Instance) -> dict[str, float]:
    """Mean lines and units per order, SKU concentration, stock depth and arrivals."""
    orders = instance.orders
    lines = [line for o in orders for line in o.lines]
    per_sku = Counter(line.sku for line in lines)
    counts = sorted(per_sku.values(), reverse=True)
    top = counts[: max(1, len(instance.skus) // 5)]
    totes_per_sku = Counter(t.sku for t in instance.totes)
    return {
        "orders": len(orders),
        "skus": len(instance.skus),
        "totes": len(instance.totes),
        "mean_lines_per_order": round(len(lines) / max(len(orders), 1), 3),
        "max_lines_per_order": max((len(o.lines) for o in orders), default=0),
        "mean_units_per_line": round(float(np.mean([line.qty for line in lines])) if lines else 0.0, 3),
        # the share of order lines on the fifth of the assortment asked most (0.2 is flat)
        "top_fifth_sku_share": round(sum(top) / max(len(lines), 1), 3),
        "skus_ordered_share": round(len(per_sku) / max(len(instance.skus), 1), 3),
        "mean_units_per_tote": round(mean_tote_units(instance), 3),
        "mean_totes_per_sku": round(len(instance.totes) / max(len(totes_per_sku), 1), 3),
        "orders_at_start_share": round(sum(o.arrival_s == 0 for o in orders) / max(len(orders), 1), 3),
        "last_arrival_s": max((o.arrival_s for o in orders), default=0.0),
    }
