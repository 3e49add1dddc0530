"""A user's own warehouse from WMS files: ``olsf instance --orders orders.csv [--stock stock.csv]``.
Every problem in the files is exit 2 with a message naming the file, line and column."""

from __future__ import annotations

from pathlib import Path

import pytest

from olsf.cli.main import main
from olsf.policies.registry import make_policy
from olsf.simulator import instance_io
from olsf.simulator.simulation import Simulation

ROOT = Path(__file__).resolve().parents[1]
ORDERS = (
    "order_id,sku,qty,arrival,priority\n"
    "A,s1,2,2026-12-01T06:00:00,0\nA,s2,1,2026-12-01T06:00:00,0\nB,s1,1,2026-12-01T06:05:30,1\n"
)
STOCK = "tote_id,sku,qty\nt1,s1,5\nt2,s2,4\nt3,s2,1\n"


def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def build(tmp_path, orders=ORDERS, stock=STOCK, *extra):
    args = ["instance", "--orders", write(tmp_path, "orders.csv", orders), "--system", "hai"]
    args += ["--robots", "3", "--stations", "2", "--out", str(tmp_path / "site.json"), *extra]
    if stock is not None:
        args += ["--stock", write(tmp_path, "stock.csv", stock)]
    return main(args)


def test_orders_and_stock_become_an_instance_that_runs(tmp_path):
    assert build(tmp_path) == 0
    site = instance_io.read(tmp_path / "site.json")
    assert [o.id for o in site.orders] == ["A", "B"] and [o.arrival_s for o in site.orders] == [0.0, 330.0]
    assert site.orders[1].priority == 1 and {t.id for t in site.totes} == {"t1", "t2", "t3"}
    assert len(site.robots) == 3 and len(site.layout.stations) == 2
    summary = Simulation(site, make_policy("csgh")).run()
    assert summary.orders_done == 2
    first = (tmp_path / "site.json").read_bytes()
    assert build(tmp_path) == 0 and (tmp_path / "site.json").read_bytes() == first  # the same files, the same bytes


def test_without_stock_the_demand_is_covered(tmp_path):
    assert build(tmp_path, stock=None) == 0
    site = instance_io.read(tmp_path / "site.json")
    held = {}
    for tote in site.totes:
        held[tote.sku] = held.get(tote.sku, 0) + tote.qty
    assert held["s1"] >= 3 and held["s2"] >= 1
    assert Simulation(site, make_policy("csgh")).run().orders_done == 2


@pytest.mark.parametrize(
    "orders, stock, expected",
    [
        ("order_id,sku\nA,s1\n", STOCK, ("orders.csv:1", "column qty", "missing column")),
        (ORDERS.replace("A,s2,1", "A,s9,1"), STOCK, ("orders.csv:3", "column sku", "unknown SKU 's9'")),
        (ORDERS.replace("B,s1,1", "B,s1,-1"), STOCK, ("orders.csv:4", "column qty", "below 1")),
        (ORDERS, STOCK.replace("t3,s2,1", "t1,s2,1"), ("stock.csv:4", "column tote_id", "duplicate tote 't1'")),
        (ORDERS.replace("B,s1,1", "B,s1,4"), STOCK, ("orders.csv:4", "column qty", "above its stock")),
        (ORDERS.replace("2026-12-01T06:05:30", "yesterday"), STOCK, ("orders.csv:4", "column arrival", "ISO 8601")),
        (ORDERS.replace("A,s1,2,", "A,s1,2.5,"), STOCK, ("orders.csv:2", "column qty", "whole number")),
    ],
    ids=[
        "missing column",
        "unknown sku",
        "negative qty",
        "duplicate tote",
        "demand above stock",
        "bad timestamp",
        "fraction",
    ],
)
def test_every_problem_names_file_line_and_column(tmp_path, capsys, orders, stock, expected):
    assert build(tmp_path, orders, stock) == 2
    err = capsys.readouterr().err
    assert all(part in err for part in expected), err
    assert "Traceback" not in err and not (tmp_path / "site.json").exists()


def test_the_shipped_example_builds_and_flags_are_checked(tmp_path, capsys):
    out = tmp_path / "site.json"
    args = ["instance", "--orders", str(ROOT / "examples/orders.csv"), "--stock", str(ROOT / "examples/stock.csv")]
    assert main([*args, "--system", "exotec", "--robots", "12", "--stations", "4", "--out", str(out)]) == 0
    assert len(instance_io.read(out).orders) == 70
    assert main([*args, "--system", "hai", "--robots", "12", "--out", str(out)]) == 2
    assert "--stations" in capsys.readouterr().err
    assert main(["instance", "L-1", "--robots", "3", "--out", str(out)]) == 2
    assert "--robots goes with --orders" in capsys.readouterr().err
