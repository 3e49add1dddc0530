"""Property tests: random small instances, every policy, checked by the independent trace checker."""

from dataclasses import replace

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from trace_checker import check_trace

from olsf.policies.registry import HEURISTICS, make_policy
from olsf.simulator.defaults import ROBOT_SPECS, STATION_SPEC
from olsf.simulator.domain import Instance, Layout, Order, OrderLine, Robot, Station, Tote
from olsf.simulator.metrics import lb_z
from olsf.simulator.simulation import Simulation


@st.composite
def small_instances(draw) -> Instance:
    system = draw(st.sampled_from(["hai", "exotec"]))
    model = replace(ROBOT_SPECS[system], capacity=draw(st.integers(1, 4)) if system == "hai" else 1)
    bays, aisles, levels = draw(st.integers(2, 4)), draw(st.integers(1, 3)), draw(st.integers(1, 4))
    n_sta = draw(st.integers(1, 3))
    slots, buffer = draw(st.integers(1, 3)), draw(st.integers(1, 4))
    stations = tuple(Station(f"W{i}", 2.4 * i, -3.0, slots, buffer) for i in range(n_sta))
    layout = Layout(bays, aisles, levels, 1.2, 0.45, stations)
    skus = [f"K{i}" for i in range(draw(st.integers(1, 4)))]
    cells = [(x, y, z) for x in range(bays) for y in range(aisles) for z in range(levels)]
    per_sku = [draw(st.integers(1, 3)) for _ in skus]
    locs = draw(st.permutations(cells))[: sum(per_sku)]
    orders = []
    for i in range(draw(st.integers(1, 6))):
        chosen = draw(st.lists(st.sampled_from(skus), min_size=1, max_size=min(3, len(skus)), unique=True))
        arrival = draw(st.sampled_from([0.0, 0.0, 12.5, 40.0, 95.0]))
        orders.append(
            Order(
                f"O{i}", arrival, draw(st.integers(0, 2)), tuple(OrderLine(s, draw(st.integers(1, 3))) for s in chosen)
            )
        )
    totes, k = [], 0
    for s, n in zip(skus, per_sku):
        for _ in range(n):
            if k < len(locs):
                totes.append(Tote(f"T{k}", s, draw(st.integers(1, 6)), locs[k]))
                k += 1
    stocked = {t.sku for t in totes}
    orders = [o for o in orders if all(line.sku in stocked for line in o.lines)]
    for s in stocked:  # stock covers demand: top up the first tote of each SKU
        short = sum(line.qty for o in orders for line in o.lines if line.sku == s) - sum(
            t.qty for t in totes if t.sku == s
        )
        if short > 0:
            first = next(i for i, t in enumerate(totes) if t.sku == s)
            totes[first] = replace(totes[first], qty=totes[first].qty + short)
    robots = tuple(
        Robot(f"R{i}", 1.2 * draw(st.integers(0, bays - 1)), 1.2 * draw(st.integers(0, aisles - 1)))
        for i in range(draw(st.integers(1, 3)))
    )
    return Instance("random", system, 0, layout, model, STATION_SPEC, robots, tuple(skus), tuple(totes), tuple(orders))


@pytest.mark.parametrize("policy", HEURISTICS)
@settings(
    max_examples=int(__import__("os").environ.get("OLSF_PROPERTY_EXAMPLES", "40")),
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(instance=small_instances())
def test_every_policy_finishes_feasibly(tmp_path_factory, policy, instance):
    sim = Simulation(instance, make_policy(policy), trace=True, max_epochs=5000)  # a livelock fails, not hangs
    summary = sim.run()
    state = sim.state
    assert all(o.status == "done" for o in state.orders.values())
    assert all(t.where == "storage" and t.move is None for t in state.totes.values())
    assert summary.z_final >= summary.lb_z == lb_z(instance)
    path = tmp_path_factory.mktemp("trace") / "t.jsonl"
    sim.write_trace(path)
    counts = check_trace(path)
    assert counts["z_final"] == summary.z_final
    assert counts["orders_done"] == len(instance.orders)
