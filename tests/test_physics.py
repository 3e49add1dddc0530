import pytest

from olsf.simulator import defaults, physics
from olsf.simulator.domain import Layout, RobotSpec


def layout(level_height=0.45):
    return Layout(bays=10, aisles=4, levels=20, pitch_m=1.2, level_height_m=level_height, stations=())


@pytest.mark.parametrize(
    "system, v_floor, v_vertical, t_handle, capacity",
    [("hai", 1.5, 0.6, 5.0, 6), ("exotec", 4.0, 1.0, 3.0, 1)],
)
def test_system_defaults_are_the_contract_values(system, v_floor, v_vertical, t_handle, capacity):
    model = defaults.ROBOT_SPECS[system]
    assert (model.v_floor_mps, model.v_vertical_mps, model.t_handle_s, model.capacity) == (
        v_floor,
        v_vertical,
        t_handle,
        capacity,
    )


@pytest.mark.parametrize("system", ["hai", "exotec"])
def test_travel_is_manhattan_over_floor_speed(system):
    model = defaults.ROBOT_SPECS[system]
    assert physics.travel_s(model, (0.0, 0.0), (3.0, 4.0)) == pytest.approx(7.0 / model.v_floor_mps)
    assert physics.travel_s(model, (1.0, 1.0), (1.0, 1.0)) == 0.0


def test_congestion_only_lengthens_travel():
    model = RobotSpec(capacity=1, v_floor_mps=2.0, v_vertical_mps=1.0, t_handle_s=1.0, congestion_kappa=0.25)
    free = physics.travel_s(model, (0, 0), (10, 0), 0)
    assert free == pytest.approx(5.0)
    assert physics.travel_s(model, (0, 0), (10, 0), 2) == pytest.approx(5.0 * 1.5)


@pytest.mark.parametrize("system", ["hai", "exotec"])
def test_storage_handling_adds_the_vertical_round_trip(system):
    model = defaults.ROBOT_SPECS[system]
    lay = layout()
    assert physics.handle_storage_s(model, lay, (3, 1, 0)) == pytest.approx(model.t_handle_s)
    expected = model.t_handle_s + 2 * 7 * 0.45 / model.v_vertical_mps
    assert physics.handle_storage_s(model, lay, (3, 1, 7)) == pytest.approx(expected)
    assert physics.handle_station_s(model) == model.t_handle_s


def test_exotec_climbs_faster_but_carries_one_tote():
    hai, exo = defaults.ROBOT_SPECS["hai"], defaults.ROBOT_SPECS["exotec"]
    lay = layout()
    assert physics.handle_storage_s(exo, lay, (0, 0, 7)) < physics.handle_storage_s(hai, lay, (0, 0, 7))
    assert exo.capacity == 1 < hai.capacity
