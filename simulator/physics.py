"""Travel and handling times of both systems (docs/problem.md section 2)."""

from __future__ import annotations

from olsf.simulator.domain import Layout, Loc, Point, RobotSpec


def manhattan_m(a: Point, b: Point) -> float:
    return abs(a[0] - b[0]) + abs(a[1] - b[1])


def travel_s(model: RobotSpec, a: Point, b: Point, others_in_aisle: int = 0) -> float:
    """Floor travel along a Manhattan path, lengthened (never shortened) by congestion."""
    return manhattan_m(a, b) / model.v_floor_mps * (1.0 + model.congestion_kappa * others_in_aisle)


def handle_storage_s(model: RobotSpec, layout: Layout, loc: Loc) -> float:
    """Load or unload at a storage location: handling plus the vertical trip up and down."""
    return model.t_handle_s + 2.0 * loc[2] * layout.level_height_m / model.v_vertical_mps


def handle_station_s(model: RobotSpec) -> float:
    return model.t_handle_s


def round_trip_s(model: RobotSpec, layout: Layout, loc: Loc, station_point: Point) -> float:
    """Robot seconds to bring a stored tote to a station and back, handling included
    (the tote stage's travel cost, offline and online alike)."""
    travel = 2 * manhattan_m(layout.floor_point(loc), station_point) / model.v_floor_mps
    return travel + 2 * handle_storage_s(model, layout, loc) + 2 * handle_station_s(model)
