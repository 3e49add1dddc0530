"""Stage subproblems built from a live decision draft (the online policy and the env).

The same subproblem classes as for static stage inputs, filled from what the simulator
knows at a decision epoch, so a head trained offline sees the same features online:

* a station's free slots are the current bin, its SKUs those on totes at or bound for
  the station plus those its open orders need (a tote comes for them anyway);
* a (station, SKU) demand's candidates are the stored totes of the SKU with units left,
  trips priced as in the static tote stage, and the totes of the SKU leaving other
  stations (transfers); the waiting orders' demand is "later";
* a leaving tote's hold question sees the demand for its SKU: the pool's, the waiting
  orders', the other stations' and the share of orders seen so far;
* the tasks are tote moves waiting for a robot, the robots the idle ones.
"""

from __future__ import annotations

from olsf.features.hold import HoldSubproblem
from olsf.features.order import OrderSubproblem
from olsf.features.robot import RobotSubproblem
from olsf.features.tote import ToteSubproblem
from olsf.simulator.domain import STORAGE
from olsf.simulator.draft import DecisionDraft
from olsf.simulator.physics import handle_station_s, handle_storage_s, manhattan_m, round_trip_s
from olsf.simulator.state import OrderState, StationState, ToteState, WarehouseState
from olsf.stages.problems import lines_per_tote


def order_subproblem(draft: DecisionDraft, pool: list[OrderState]) -> OrderSubproblem:
    """Open ``pool``'s orders (first in line first) at the stations with free slots."""
    orders = [(o.id, frozenset(sku for sku, units in o.remaining.items() if units > 0)) for o in pool]
    free = [s for s in sorted(draft.state.stations.values(), key=lambda s: s.id) if draft.free_slots(s) > 0]
    return OrderSubproblem(
        orders,
        [(s.id, [s.spec.slots]) for s in free],
        bin_skus={s.id: draft.station_skus(s) for s in free},
        filled={s.id: s.spec.slots - draft.free_slots(s) for s in free},
        close_allowed=False,
        lines_per_tote=lines_per_tote(draft.state.mean_tote_units, [line for o in pool for line in o.order.lines]),
    )


def waiting_demand(draft: DecisionDraft) -> dict[str, int]:
    """SKU -> units the orders still waiting for a slot need."""
    units: dict[str, int] = {}
    for order in draft.pending_orders():
        for sku, qty in order.remaining.items():
            units[sku] = units.get(sku, 0) + qty
    return units


def tote_subproblem(
    draft: DecisionDraft,
    station: StationState,
    sku: str,
    gap: int,
    stored: list[str],
    transfers: list[ToteState],
    later_units: int,
) -> ToteSubproblem:
    """``station``'s demand for ``sku``: the ``stored`` tote ids and the ``transfers`` (totes
    leaving other stations) as candidates."""
    state = draft.state
    model, layout = state.instance.robot_model, state.instance.layout
    # rounded as in the static tote stage the heads were trained on (olsf.stages.problems)
    trip = {
        tid: {station.id: round(round_trip_s(model, layout, state.totes[tid].home, station.spec.point), 3)}
        for tid in stored
    }
    totes = {tid: (sku, state.totes[tid].qty) for tid in stored}
    for tote in transfers:
        assert tote.station is not None  # a transfer leaves a station
        origin = state.stations[tote.station].spec.point
        one_way = manhattan_m(origin, station.spec.point) / model.v_floor_mps + 2 * handle_station_s(model)
        trip[tote.id] = {station.id: round(one_way, 3)}
        totes[tote.id] = (sku, tote.qty)
    return ToteSubproblem(
        [(station.id, station.id, sku, gap)],
        totes,
        trip,
        later={sku: later_units},
        transfers=frozenset(t.id for t in transfers),
    )


def hold_subproblem(
    draft: DecisionDraft,
    station: StationState,
    tote: ToteState,
    *,
    pool_orders: int,
    seen_share: float,
    waiting: dict[str, int],
    lacking: dict[str, int],
) -> HoldSubproblem:
    """Whether ``tote`` (needed by no open order) stays at ``station``. ``pool_orders``:
    active-pool orders needing its SKU; ``seen_share``: share of the orders seen so far that
    needed it; ``waiting`` / ``lacking``: SKU -> units the waiting orders need / the
    stations still lack."""
    state = draft.state
    return HoldSubproblem(
        units=tote.qty,
        pool_orders=pool_orders,
        waiting_units=waiting.get(tote.sku, 0),
        seen_share=seen_share,
        buffer_room=station.buffer_room,
        buffer=station.spec.buffer,
        all_arrived=state.all_arrived,
        lacking_elsewhere=lacking.get(tote.sku, 0),
        waiting_orders=len(state.pending),
    )


def lacking_units(draft: DecisionDraft) -> dict[str, int]:
    """SKU -> units the stations' open orders need and no tote covers yet."""
    units: dict[str, int] = {}
    for station in draft.state.stations.values():
        for sku, gap in draft.uncovered(station).items():
            units[sku] = units.get(sku, 0) + gap
    return units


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
