"""Small readable fixtures, built through the public constructors of the domain model."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from olsf.simulator.defaults import ROBOT_SPECS, STATION_SPEC
from olsf.simulator.domain import Instance, Layout, Order, OrderLine, Robot, Station, Tote

sys.path.insert(0, str(Path(__file__).parent))  # trace_checker, written apart from the simulator


def tiny_instance(system: str = "hai", *, slots: int = 2, buffer: int = 4, orders=None, arrivals=None) -> Instance:
    """Two stations, two robots, three SKUs in six totes on a 4 x 2 x 3 rack."""
    layout = Layout(
        bays=4,
        aisles=2,
        levels=3,
        pitch_m=1.2,
        level_height_m=0.45,
        stations=(Station("W0", 0.0, -3.0, slots, buffer), Station("W1", 3.6, -3.0, slots, buffer)),
    )
    totes = (
        Tote("T0", "A", 5, (0, 0, 0)),
        Tote("T1", "A", 3, (1, 0, 2)),
        Tote("T2", "B", 4, (2, 1, 1)),
        Tote("T3", "B", 4, (3, 1, 0)),
        Tote("T4", "C", 6, (0, 1, 2)),
        Tote("T5", "C", 2, (3, 0, 1)),
    )
    lines = orders or [[("A", 2), ("B", 1)], [("A", 1)], [("C", 3), ("B", 2)]]
    arrivals = arrivals or [0.0] * len(lines)
    return Instance(
        name="tiny",
        system=system,
        seed=0,
        layout=layout,
        robot_model=ROBOT_SPECS[system],
        station_model=STATION_SPEC,
        robots=(Robot("R0", 0.0, 0.0), Robot("R1", 2.4, 1.2)),
        skus=("A", "B", "C"),
        totes=totes,
        orders=tuple(
            Order(f"O{i}", arrivals[i], 0, tuple(OrderLine(sku, qty) for sku, qty in ls)) for i, ls in enumerate(lines)
        ),
    )


@pytest.fixture
def tiny():
    return tiny_instance()
