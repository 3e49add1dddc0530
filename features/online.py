"""Stage subproblems built from a live decision draft (the online policy and the env).

The same subproblem classes as for static stage inputs, filled from what the simulator
knows at a decision epoch, so a head trained offline sees the same features online:

* a station's free slots are the current bin, its SKUs those on totes at or bound for
  the station plus those its open orders need (a tote comes for them anyway);
* a (station, SKU) demand's candidates are the stored totes of the SKU with units left,
  trips priced as in the static tote stage, and the waiting orders' demand as "later";
* the tasks are tote moves waiting for a robot, the robots the idle ones.
"""

from __future__ import annotations

from olsf.features.order import OrderSubproblem
from olsf.features.robot import RobotSubproblem
from olsf.features.tote import ToteSubproblem
from olsf.simulator.domain import STORAGE
from olsf.simulator.draft import DecisionDraft
from olsf.simulator.physics import handle_station_s, handle_storage_s, round_trip_s
from olsf.simulator.state import OrderState, StationState, ToteState, WarehouseState


def order_subproblem(
    draft: DecisionDraft,
    station: StationState,
    pool: list[OrderState],
    later_free: list[int],
    *,
    close_allowed: bool = False,
) -> OrderSubproblem:
    """Fill ``station``'s free slots from ``pool`` (first in line first); ``later_free``: the
    free slots of the stations that come after it this epoch."""
    orders = [(o.id, frozenset(sku for sku, units in o.remaining.items() if units > 0)) for o in pool]
    return OrderSubproblem(
        orders,
        [station.spec.slots, *later_free],
        bin_skus=draft.station_skus(station),
        filled=station.spec.slots - draft.free_slots(station),
        close_allowed=close_allowed,
    )


def waiting_demand(draft: DecisionDraft) -> dict[str, int]:
    """SKU -> units the orders still waiting for a slot need."""
    units: dict[str, int] = {}
    for order in draft.pending_orders():
        for sku, qty in order.remaining.items():
            units[sku] = units.get(sku, 0) + qty
    return units


def tote_subproblem(
    draft: DecisionDraft, station: StationState, sku: str, gap: int, candidates: list[str], later_units: int
) -> ToteSubproblem:
    state = draft.state
    model, layout = state.instance.robot_model, state.instance.layout
    # rounded as in the static tote stage the heads were trained on (olsf.stages.problems)
    trip = {
        tid: {station.id: round(round_trip_s(model, layout, state.totes[tid].home, station.spec.point), 3)}
        for tid in candidates
    }
    totes = {tid: (sku, state.totes[tid].qty) for tid in candidates}
    return ToteSubproblem([(station.id, station.id, sku, gap)], totes, trip, later={sku: later_units})


class LiveMove:
    """A tote move as a robot-stage task: where it is loaded and unloaded, and the handling."""

    __slots__ = ("dest", "dest_place", "dropoff", "dropoff_s", "existing", "origin_place", "pickup", "pickup_s", "tote")

    def __init__(self, state: WarehouseState, tote: ToteState, dest: str, *, existing: bool = False):
        model, layout = state.instance.robot_model, state.instance.layout
        self.tote, self.dest, self.existing = tote, dest, existing
        self.origin_place = state.place_of(tote)
        self.dest_place = tote.home if dest == STORAGE else dest

        def handling(place) -> float:
            return handle_station_s(model) if isinstance(place, str) else handle_storage_s(model, layout, place)

        self.pickup, self.pickup_s = state.point_of(self.origin_place), handling(self.origin_place)
        self.dropoff, self.dropoff_s = state.point_of(self.dest_place), handling(self.dest_place)


def robot_subproblem(
    draft: DecisionDraft, robots: list[str], tasks: list[LiveMove], *, trip_limit: int | None = None
) -> RobotSubproblem:
    """The idle ``robots`` (by id) over ``tasks``; one trip each by default."""
    state = draft.state
    model = state.instance.robot_model
    return RobotSubproblem(
        tasks,
        [(r, state.robots[r].pos) for r in sorted(robots)],
        model.capacity,
        model.v_floor_mps,
        trip_limit=trip_limit or model.capacity,
    )
