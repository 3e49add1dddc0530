"""The typed domain model shared by simulator, solvers, training and service.

Units, stated once: time in seconds, distances in metres, speeds in metres per second,
quantities in units (pieces). Storage locations are integer indices ``(x, y, z)`` = (bay
along the aisle, aisle, level); their floor point is ``(x * pitch_m, y * pitch_m)`` and
their height ``z * level_height_m``. All ids are strings.

Input side (the instance) and output side (the decision) are frozen, slotted dataclasses.
The mutable run-time state lives in :mod:`olsf.simulator.state`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

System = Literal["hai", "exotec"]
SYSTEMS: tuple[System, ...] = ("hai", "exotec")

Point = tuple[float, float]
Loc = tuple[int, int, int]

#: Destination of a tote move that sends the tote back to its home storage location.
STORAGE = "storage"


# ---------------------------------------------------------------- input side


@dataclass(frozen=True, slots=True)
class Station:
    id: str
    x_m: float
    y_m: float
    slots: int  # put-wall slots: orders open at once
    buffer: int  # totes that may be at the station at once

    @property
    def point(self) -> Point:
        return (self.x_m, self.y_m)


@dataclass(frozen=True, slots=True)
class Layout:
    bays: int
    aisles: int
    levels: int
    pitch_m: float
    level_height_m: float
    stations: tuple[Station, ...]

    def floor_point(self, loc: Loc) -> Point:
        return (loc[0] * self.pitch_m, loc[1] * self.pitch_m)


@dataclass(frozen=True, slots=True)
class RobotSpec:
    capacity: int
    v_floor_mps: float
    v_vertical_mps: float
    t_handle_s: float
    congestion_kappa: float = 0.0  # floor travel x (1 + kappa * other robots in the aisle)


@dataclass(frozen=True, slots=True)
class StationSpec:
    t_present_s: float
    t_pick_unit_s: float


@dataclass(frozen=True, slots=True)
class Robot:
    id: str
    x_m: float
    y_m: float

    @property
    def point(self) -> Point:
        return (self.x_m, self.y_m)


@dataclass(frozen=True, slots=True)
class Tote:
    id: str
    sku: str
    qty: int
    loc: Loc  # home storage location


@dataclass(frozen=True, slots=True)
class OrderLine:
    sku: str
    qty: int


@dataclass(frozen=True, slots=True)
class Order:
    id: str
    arrival_s: float
    priority: int  # higher first
    lines: tuple[OrderLine, ...]


@dataclass(frozen=True, slots=True)
class Instance:
    name: str
    system: System
    seed: int
    layout: Layout
    robot_model: RobotSpec
    station_model: StationSpec
    robots: tuple[Robot, ...]
    skus: tuple[str, ...]
    totes: tuple[Tote, ...]
    orders: tuple[Order, ...]


# --------------------------------------------------------------- output side


@dataclass(frozen=True, slots=True)
class OrderOpen:
    """Open a pending order in a free slot of a station."""

    order: str
    station: str


@dataclass(frozen=True, slots=True)
class ToteMove:
    """Send a tote to a station (retrieval or transfer) or back to ``STORAGE`` (return).

    The move reserves the tote; a robot plan carries it out later or in the same decision.
    """

    tote: str
    dest: str  # a station id or STORAGE


@dataclass(frozen=True, slots=True)
class Stop:
    """One robot stop: load or unload one tote at a storage location or a station."""

    action: Literal["load", "unload"]
    tote: str
    place: str | Loc  # station id, or the storage location (x, y, z)


@dataclass(frozen=True, slots=True)
class RobotPlan:
    robot: str
    stops: tuple[Stop, ...]


@dataclass(frozen=True, slots=True)
class Decision:
    """What a policy returns at a decision epoch: the order, tote and robot parts."""

    open_orders: tuple[OrderOpen, ...] = ()
    tote_moves: tuple[ToteMove, ...] = ()
    robot_plans: tuple[RobotPlan, ...] = ()

    @property
    def empty(self) -> bool:
        return not (self.open_orders or self.tote_moves or self.robot_plans)


@dataclass(frozen=True, slots=True)
class InstanceSize:
    """One row of the paper's Table 1."""

    name: str
    skus: int
    orders: int
    robots: int
    stations: int
    totes: int
    static: bool = field(default=True)
