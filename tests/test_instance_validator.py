"""One instance validator for a file, a REST registration and a gRPC one: the same bad
instances are refused by all three naming the same field, with nothing registered; the
same good one is taken by all three. And the published schema is the validator's table.

The bad instances are ones protobuf can carry (a string where a number goes cannot be
put into a message; REST and files refuse those, tests/test_service_api.py and
tests/test_bad_instances.py). A field left out of a message reads as its zero, so a
missing count is refused in gRPC as below its bound, in the same field.
"""

from __future__ import annotations

import json

import grpc
import pytest
from fastapi.testclient import TestClient

from olsf.service import schemas
from olsf.service.grpc_server import start_grpc
from olsf.service.protos import instance_message
from olsf.service.rest import create_app
from olsf.service.server import build_service
from olsf.service.settings import Settings
from olsf.simulator import instance_io, instance_schema
from olsf.simulator.instances import generate
from olsf.v1 import decision_pb2 as pb
from olsf.v1 import decision_pb2_grpc as pb_grpc


def good() -> dict:
    return instance_io.to_json(generate("S-1", "hai", 0))


def _set(path: list, value):
    def mutate(d):
        for key in path[:-1]:
            d = d[key]
        d[path[-1]] = value

    return mutate


def _drop(path: list):
    def mutate(d):
        for key in path[:-1]:
            d = d[key]
        del d[path[-1]]

    return mutate


def _duplicate_tote_id(d):
    d["totes"][1]["id"] = d["totes"][0]["id"]


def _two_totes_one_location(d):
    d["totes"][7]["loc"] = list(d["totes"][2]["loc"])


BAD = [
    ("unknown version", _set(["format"], "olsf-instance/9"), "format"),
    ("unknown system", _set(["system"], "kiva"), "system"),
    ("name over its bound", _set(["name"], "n" * 201), "name"),
    ("no bays", _drop(["layout", "bays"]), "layout.bays"),
    ("no slots", _drop(["layout", "stations", 1, "slots"]), "layout.stations[1].slots"),
    ("a speed of zero", _set(["robot_model", "v_floor_mps"], 0.0), "robot_model.v_floor_mps"),
    ("a robot far away", _set(["robots", 2, "x_m"], 2e6), "robots[2].x_m"),
    ("negative units", _set(["totes", 3, "qty"], -4), "totes[3].qty"),
    ("a short loc", _set(["totes", 0, "loc"], [0, 0]), "totes[0].loc"),
    ("a loc outside the grid", _set(["totes", 0, "loc"], [999, 0, 0]), "totes[0].loc"),
    ("a duplicate id", _duplicate_tote_id, "totes[1].id"),
    ("two totes at one location", _two_totes_one_location, "totes[7].loc"),
    ("an unknown SKU", _set(["totes", 4, "sku"], "K-none"), "totes[4].sku"),
    ("a line of no units", _set(["orders", 0, "lines", 0, "qty"], 0), "orders[0].lines[0].qty"),
    ("demand above stock", _set(["orders", 0, "lines", 0, "qty"], 10_000), "orders"),
]


@pytest.fixture(scope="module")
def transports():
    service = build_service(Settings(policy="csgh", deadline_ms=30_000))
    server, port = start_grpc(service, "127.0.0.1", 0)
    channel = grpc.insecure_channel(f"127.0.0.1:{port}")
    try:
        yield TestClient(create_app(service)), pb_grpc.DecisionServiceStub(channel)
    finally:
        channel.close()
        server.stop(grace=0).wait()


def _file_field(data, tmp_path) -> str | None:
    path = tmp_path / "instance.json"
    path.write_text(json.dumps(data))
    try:
        instance_io.read(path)
    except instance_io.InstanceError as exc:
        return exc.field
    return None


def _rest_field(rest: TestClient, data: dict, wid: str) -> str | None:
    r = rest.put(f"/v1/warehouses/{wid}", json={"request_id": "r", "instance": data})
    if r.status_code == 200:
        return None
    assert r.status_code == 422, r.text
    assert rest.get(f"/v1/warehouses/{wid}").status_code == 404  # nothing registered
    return r.json()["error"]["field"].removeprefix("instance.")


def _message(data: dict) -> pb.Instance:
    known = data["system"] in ("hai", "exotec")
    msg = instance_message(dict(data, system=data["system"] if known else "hai"))
    if not known:
        msg.system = pb.SYSTEM_UNSPECIFIED
    return msg


def _grpc_field(stub, data: dict, wid: str) -> str | None:
    request = pb.RegisterWarehouseRequest(warehouse_id=wid, request_id="r", instance=_message(data))
    try:
        stub.RegisterWarehouse(request)
    except grpc.RpcError as exc:
        assert exc.code() == grpc.StatusCode.INVALID_ARGUMENT, exc.details()
        with pytest.raises(grpc.RpcError) as missing:
            stub.GetWarehouse(pb.GetWarehouseRequest(warehouse_id=wid))
        assert missing.value.code() == grpc.StatusCode.NOT_FOUND  # nothing registered
        return dict(exc.trailing_metadata())["olsf-field"].removeprefix("instance.")
    return None


@pytest.mark.parametrize("what, mutate, field", BAD, ids=[b[0] for b in BAD])
def test_file_rest_and_grpc_refuse_a_bad_instance_naming_the_same_field(transports, tmp_path, what, mutate, field):
    rest, stub = transports
    data = good()
    mutate(data)
    wid = "w-" + what.replace(" ", "-")
    assert (_file_field(data, tmp_path), _rest_field(rest, data, wid), _grpc_field(stub, data, wid)) == (
        field,
        field,
        field,
    )


def test_file_rest_and_grpc_take_a_good_instance(transports, tmp_path):
    rest, stub = transports
    data = good()
    assert _file_field(data, tmp_path) is None
    assert _rest_field(rest, data, "w-good-rest") is None
    assert _grpc_field(stub, data, "w-good-grpc") is None
    assert rest.get("/v1/warehouses/w-good-rest").json()["orders"]["pending"] == len(data["orders"])
    assert stub.GetWarehouse(pb.GetWarehouseRequest(warehouse_id="w-good-grpc")).orders["pending"] == len(
        data["orders"]
    )


def test_an_instance_that_is_no_object_is_refused_as_the_instance(transports, tmp_path):
    rest, stub = transports
    assert _file_field([], tmp_path) == "instance"
    r = rest.put("/v1/warehouses/w-list", json={"request_id": "r", "instance": []})
    assert r.status_code == 422 and r.json()["error"]["field"] == "instance"
    with pytest.raises(grpc.RpcError) as err:
        stub.RegisterWarehouse(pb.RegisterWarehouseRequest(warehouse_id="w-none", request_id="r"))
    assert dict(err.value.trailing_metadata())["olsf-field"] == "instance"


def test_a_file_names_its_version_and_a_request_may_leave_it_out(transports, tmp_path):
    rest, _ = transports
    data = good()
    del data["format"]
    assert _file_field(data, tmp_path) == "format"
    assert _rest_field(rest, data, "w-unversioned") is None


def test_the_published_instance_schema_is_the_validators_table():
    """The OpenAPI document's instance is ``instance_schema.json_schemas``: every field the
    validator requires is required there, every default is there, and no other field."""
    from olsf.service.contract import openapi

    components = openapi()["components"]["schemas"]
    assert components["RegisterRequest"]["properties"]["instance"]["$ref"] == "#/components/schemas/InstanceBody"
    published = instance_schema.json_schemas(schemas.INSTANCE_REF)
    for name, schema in published.items():
        assert components[f"{name}Body"] == schema
    instance = components["InstanceBody"]
    assert set(instance["properties"]) == set(instance_schema.INSTANCE.fields)
    assert set(instance["required"]) == {
        k for k, s in instance_schema.INSTANCE.fields.items() if s.default is instance_schema.REQUIRED
    }
    assert "seed" not in instance["required"] and "name" in instance["required"]
    data = good()
    del data["seed"]
    assert instance_io.from_json(data).seed == 0  # the published default is the validator's


BOUNDS = ("type", "minimum", "exclusiveMinimum", "maximum", "minLength", "maxLength", "minItems", "maxItems", "default")


def _bounds(prop: dict) -> dict:
    return {k: prop[k] for k in BOUNDS if k in prop}


@pytest.mark.parametrize(
    "model, spec",
    [(schemas.ArrivedOrderBody, instance_schema.ORDER), (schemas.ArrivedLineBody, instance_schema.LINE)],
    ids=["order", "line"],
)
def test_an_order_reported_arriving_has_the_fields_and_bounds_of_an_instances_order(model, spec):
    """The events' order body (pydantic, its arrival defaulting to the event's time) is held
    to the instance format's order: the same fields, required the same, with the same bounds."""
    mine = model.model_json_schema()
    theirs = instance_schema.json_schemas()[spec.name]
    assert set(mine["properties"]) == set(theirs["properties"])
    assert set(mine.get("required", ())) == set(theirs["required"])
    for key, prop in theirs["properties"].items():
        assert _bounds(mine["properties"][key]) == _bounds(prop), key


def test_a_list_past_its_bound_is_refused_before_one_item_is_read():
    """The cost bound of a hostile instance: a list longer than the format allows is refused
    for its length alone (its items here are not even totes)."""
    data = good()
    data["totes"] = [None] * (instance_schema.MAX_ENTITIES + 1)
    with pytest.raises(instance_io.InstanceError) as err:
        instance_io.from_json(data)
    assert err.value.field == "totes" and f"at most {instance_schema.MAX_ENTITIES}" in str(err.value)
