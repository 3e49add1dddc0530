import json

import pytest

from olsf.simulator import instance_io
from olsf.simulator.instance_io import InstanceError
from olsf.simulator.instances import SIZES, TABLE_1, UnknownInstanceSet, expand_names, generate

# Table 1 of the paper, typed in again here so the generator is checked against it.
PAPER_TABLE_1 = """
S-1 20 10 3 3 100 | S-2 25 12 4 3 125 | S-3 30 14 4 4 150 | S-4 35 15 5 4 175 | S-5 40 15 5 5 200
S-6 45 16 5 5 225 | S-7 50 18 6 5 250 | S-8 55 18 6 6 275 | S-9 60 20 6 6 300
L-1 60 50 10 5 500 | L-2 80 60 15 5 650 | L-3 100 70 20 5 800 | L-4 120 80 25 10 1000
L-5 140 90 30 10 1200 | L-6 160 100 35 10 1400 | L-7 180 110 40 15 1600 | L-8 200 120 45 15 1800
L-9 220 130 50 15 2000 | L-10 250 150 55 15 2200 | L-11 300 180 60 20 2500 | L-12 350 210 60 20 3000
L-13 400 250 65 20 3500 | L-14 500 300 65 20 4000 | L-15 600 350 70 25 5000
"""
ROWS = [row.split() for row in PAPER_TABLE_1.replace("\n", "|").split("|") if row.strip()]


def test_table_1_has_the_24_sets():
    assert [s.name for s in TABLE_1] == [r[0] for r in ROWS]


@pytest.mark.parametrize("system", ["hai", "exotec"])
@pytest.mark.parametrize("row", ROWS, ids=[r[0] for r in ROWS])
def test_generated_sizes_equal_table_1(row, system):
    name, skus, orders, robots, stations, totes = row[0], *map(int, row[1:])
    inst = generate(name, system, seed=3)
    assert (len(inst.skus), len(inst.orders), len(inst.robots), len(inst.layout.stations), len(inst.totes)) == (
        skus,
        orders,
        robots,
        stations,
        totes,
    )
    assert len({t.loc for t in inst.totes}) == totes  # one tote per location
    assert inst.layout.bays * inst.layout.aisles * inst.layout.levels >= totes
    demand, stock = {}, {}
    for o in inst.orders:
        for line in o.lines:
            demand[line.sku] = demand.get(line.sku, 0) + line.qty
    for t in inst.totes:
        stock[t.sku] = stock.get(t.sku, 0) + t.qty
    assert all(stock[sku] >= units for sku, units in demand.items())
    assert all(n >= 2 for n in _count(t.sku for t in inst.totes).values())
    if name.startswith("S"):
        assert all(o.arrival_s == 0.0 for o in inst.orders)
    else:
        assert 0 < sum(o.arrival_s == 0.0 for o in inst.orders) < len(inst.orders)


def _count(items):
    out = {}
    for x in items:
        out[x] = out.get(x, 0) + 1
    return out


def test_generator_is_seeded_and_systems_differ():
    a, b = generate("L-2", "hai", 5), generate("L-2", "hai", 5)
    assert a == b
    assert generate("L-2", "hai", 6) != a
    assert generate("L-2", "exotec", 5).layout.levels == 20 and a.layout.levels == 8


def test_popularity_is_skewed_about_80_20():
    inst = generate("L-15", "hai", 0)
    lines = _count(line.sku for o in inst.orders for line in o.lines)
    top = sorted(lines.values(), reverse=True)[: len(inst.skus) // 5]
    assert 0.65 < sum(top) / sum(lines.values()) < 0.95
    mean_lines = sum(len(o.lines) for o in inst.orders) / len(inst.orders)
    assert 2.3 < mean_lines < 3.7


def test_expand_names():
    assert expand_names("L-1..L-3,S-2") == ["L-1", "L-2", "L-3", "S-2"]
    with pytest.raises(UnknownInstanceSet, match="L-16"):
        expand_names("L-15..L-16")
    with pytest.raises(UnknownInstanceSet, match="mixes"):
        expand_names("S-1..L-2")


@pytest.mark.parametrize("name", ["S-4", "L-3"])
def test_json_round_trip(tmp_path, name):
    inst = generate(name, "exotec", 11)
    path = tmp_path / "inst.json"
    instance_io.write(inst, path)
    assert instance_io.read(path) == inst
    data = json.loads(path.read_text())
    assert data["format"] == "olsf-instance/1"
    data["extra_field"] = {"ignored": True}
    assert instance_io.from_json(data) == inst


def test_unknown_format_version_is_rejected():
    data = instance_io.to_json(generate("S-1", "hai", 0))
    data["format"] = "olsf-instance/2"
    with pytest.raises(InstanceError) as err:
        instance_io.from_json(data)
    assert err.value.field == "format" and "olsf-instance/2" in str(err.value)
    assert set(SIZES) >= {"S-1", "L-15"}
