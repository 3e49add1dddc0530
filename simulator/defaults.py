"""Every default figure of both robot systems, in one place.

Starting values from the project contract (docs/problem.md section 2). They are typical of
published vendor material for multi-tote ACRs (Hai Robotics HaiPick: about 1.5 m/s on the
floor, 4-8 totes on board, ~8 m racks) and rack-climbing robots (Exotec Skypod: about
4 m/s on the floor, climbing at ~1 m/s to ~12 m); see docs/simulator.md.
"""

from __future__ import annotations

from olsf.simulator.domain import RobotSpec, StationSpec, System

ROBOT_SPECS: dict[System, RobotSpec] = {
    "hai": RobotSpec(capacity=6, v_floor_mps=1.5, v_vertical_mps=0.6, t_handle_s=5.0),
    "exotec": RobotSpec(capacity=1, v_floor_mps=4.0, v_vertical_mps=1.0, t_handle_s=3.0),
}

RACK_LEVELS: dict[System, int] = {"hai": 8, "exotec": 20}
LEVEL_HEIGHT_M = 0.45
PITCH_M = 1.2  # rack module footprint 1.2 m x 1.2 m (paper, "Data for learning")

STATION_SPEC = StationSpec(t_present_s=3.0, t_pick_unit_s=2.0)

#: Fraction of storage locations that hold a tote.
STORAGE_FILL = 0.7
#: Stations stand in a row this far in front of the first aisle (negative y).
STATION_SETBACK_M = 3.0
