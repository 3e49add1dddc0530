"""What happens in a warehouse between two decisions, as a WMS reports it.

The simulator emits these events to an observer as they happen (``Simulation(observer=...)``),
and the decision service applies the same events to its own copy of the state
(``service/live_state.py``), both through :mod:`olsf.simulator.transitions`. So a simulator driving
the service as its WMS and the service see one and the same state at every decision epoch.

Times ``t`` are seconds of simulated (or wall) time; points are floor points in metres.
Decision effects (orders opened, totes reserved, plans given) are not events: the one who
decided applies them.
"""

from __future__ import annotations

from dataclasses import dataclass

from olsf.simulator.domain import Order, Point


@dataclass(frozen=True, slots=True)
class OrderArrived:
    t: float
    order: Order
    type: str = "order_arrived"


@dataclass(frozen=True, slots=True)
class OrderBookClosed:
    """No more orders will arrive this shift (``state.all_arrived`` from now on)."""

    t: float
    type: str = "order_book_closed"


@dataclass(frozen=True, slots=True)
class RobotDeparted:
    """The robot set off for the place of its next stop (its position is that place from now)."""

    t: float
    robot: str
    to: Point
    type: str = "robot_departed"


@dataclass(frozen=True, slots=True)
class LoadStarted:
    t: float
    robot: str
    tote: str
    type: str = "load_started"


@dataclass(frozen=True, slots=True)
class RobotWaiting:
    """The robot is at a station to load a tote the picker still has; it loads when the picker is done."""

    t: float
    robot: str
    tote: str
    type: str = "robot_waiting"


@dataclass(frozen=True, slots=True)
class ToteLoaded:
    t: float
    robot: str
    tote: str
    type: str = "tote_loaded"


@dataclass(frozen=True, slots=True)
class ToteArrived:
    """A robot unloaded the tote at a station; it joins the picker's queue."""

    t: float
    robot: str
    tote: str
    station: str
    type: str = "tote_arrived"


@dataclass(frozen=True, slots=True)
class ToteStored:
    """A robot unloaded the tote at its home location."""

    t: float
    robot: str
    tote: str
    type: str = "tote_stored"


@dataclass(frozen=True, slots=True)
class Pick:
    order: str
    qty: int


@dataclass(frozen=True, slots=True)
class PickStarted:
    """The picker took the head tote of its queue; ``picks`` are the units it takes, per order."""

    t: float
    station: str
    tote: str
    picks: tuple[Pick, ...]
    type: str = "pick_started"


@dataclass(frozen=True, slots=True)
class PicksDone:
    """The picker is done with the tote; orders it completed are done and free their slots."""

    t: float
    station: str
    tote: str
    type: str = "picks_done"


@dataclass(frozen=True, slots=True)
class RobotIdle:
    """The robot finished its plan and stands at ``at``."""

    t: float
    robot: str
    at: Point
    type: str = "robot_idle"


WmsEvent = (
    OrderArrived
    | OrderBookClosed
    | RobotDeparted
    | LoadStarted
    | RobotWaiting
    | ToteLoaded
    | ToteArrived
    | ToteStored
    | PickStarted
    | PicksDone
    | RobotIdle
)
