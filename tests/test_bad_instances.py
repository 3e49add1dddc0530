"""Bad instance files: a clear error naming the field, exit code 2, never a traceback."""

import json
import subprocess
import sys

import pytest

from olsf.simulator import instance_io
from olsf.simulator.instances import generate


def good() -> dict:
    return instance_io.to_json(generate("S-1", "hai", 0))


def drop_station_slots(d):
    del d["layout"]["stations"][1]["slots"]


def negative_qty(d):
    d["totes"][3]["qty"] = -4


def sku_without_tote(d):
    d["skus"].append({"id": "K9999"})
    d["orders"][0]["lines"].append({"sku": "K9999", "qty": 1})


def two_totes_one_location(d):
    d["totes"][7]["loc"] = list(d["totes"][2]["loc"])


def demand_above_stock(d):
    d["orders"][0]["lines"][0]["qty"] = 10_000


def unknown_version(d):
    d["format"] = "olsf-instance/9"


def wrong_type(d):
    d["robot_model"]["capacity"] = "six"


CASES = [
    (drop_station_slots, "layout.stations[1].slots", "missing"),
    (negative_qty, "totes[3].qty", "negative"),
    (sku_without_tote, "orders[0].lines", "stored in no tote"),
    (two_totes_one_location, "totes[7].loc", "already holds"),
    (demand_above_stock, "orders", "exceeds its stock"),
    (unknown_version, "format", "unknown format version"),
    (wrong_type, "robot_model.capacity", "integer"),
]


@pytest.mark.parametrize("mutate, field, words", CASES, ids=[c[0].__name__ for c in CASES])
def test_reader_names_the_field(mutate, field, words):
    data = good()
    mutate(data)
    with pytest.raises(instance_io.InstanceError) as err:
        instance_io.from_json(data)
    assert str(err.value).startswith(field) and words in str(err.value)


@pytest.mark.slow
@pytest.mark.parametrize("mutate, field, words", CASES[:5], ids=[c[0].__name__ for c in CASES[:5]])
def test_cli_exits_2_with_the_field_and_no_traceback(tmp_path, mutate, field, words):
    data = good()
    mutate(data)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    proc = subprocess.run(
        [sys.executable, "-m", "olsf.cli", "simulate", str(path), "--json"], capture_output=True, text=True
    )
    assert proc.returncode == 2
    assert field in proc.stderr and words in proc.stderr
    assert "Traceback" not in proc.stderr and proc.stdout == ""


@pytest.mark.slow
def test_cli_rejects_a_file_that_is_not_json(tmp_path):
    path = tmp_path / "bad.json"
    path.write_text("{not json")
    proc = subprocess.run([sys.executable, "-m", "olsf.cli", "simulate", str(path)], capture_output=True, text=True)
    assert proc.returncode == 2 and "not valid JSON" in proc.stderr and "Traceback" not in proc.stderr
