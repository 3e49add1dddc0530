"""gRPC through the generated stubs: the same operations and errors as REST, health, reflection,
and stubs that regenerating from the proto reproduces byte for byte."""

import filecmp
import shutil
import subprocess
import sys
from pathlib import Path

import grpc
import pytest
from grpc_health.v1 import health_pb2, health_pb2_grpc
from grpc_reflection.v1alpha import reflection_pb2, reflection_pb2_grpc
from service_helpers import live_service

from olsf.service.protos import instance_message
from olsf.service.settings import Settings
from olsf.simulator import instance_io
from olsf.simulator.instances import generate
from olsf.v1 import decision_pb2 as pb
from olsf.v1 import decision_pb2_grpc as pb_grpc

ROOT = Path(__file__).resolve().parents[1]


def test_stubs_regenerate_identically(tmp_path):
    subprocess.run(
        [
            sys.executable,
            "-m",
            "grpc_tools.protoc",
            "-Iproto",
            f"--python_out={tmp_path}",
            f"--pyi_out={tmp_path}",
            f"--grpc_python_out={tmp_path}",
            "proto/olsf/v1/decision.proto",
        ],
        cwd=ROOT,
        check=True,
    )
    for name in ("decision_pb2.py", "decision_pb2.pyi", "decision_pb2_grpc.py"):
        assert filecmp.cmp(tmp_path / "olsf/v1" / name, ROOT / "proto/olsf/v1" / name, shallow=False), (
            f"proto/olsf/v1/{name} is stale"
        )


def test_proto_conventions():
    text = (ROOT / "proto/olsf/v1/decision.proto").read_text()
    assert "package olsf.v1;" in text
    for enum in pb.DESCRIPTOR.enum_types_by_name.values():
        assert enum.values[0].number == 0 and enum.values[0].name.endswith("_UNSPECIFIED")
    assert all(name.endswith("Service") for name in pb.DESCRIPTOR.services_by_name)


@pytest.fixture(scope="module")
def svc():
    with live_service(Settings(policy="csgh", api_key="k3y", deadline_ms=30_000)) as s:
        yield s


@pytest.fixture(scope="module")
def channel(svc):
    ch = grpc.insecure_channel(svc.grpc_url.removeprefix("grpc://"))
    yield ch
    ch.close()


KEY = (("x-api-key", "k3y"),)


def _register(stub, wid="g1", rid="reg"):
    inst = instance_io.to_json(generate("S-1", "exotec", 0))
    return stub.RegisterWarehouse(
        pb.RegisterWarehouseRequest(
            warehouse_id=wid, request_id=rid, instance=instance_message(inst), order_book_closed=True
        ),
        metadata=KEY,
    )


def test_register_assign_get(channel):
    stub = pb_grpc.DecisionServiceStub(channel)
    out = _register(stub)
    assert out.summary.system == pb.SYSTEM_EXOTEC and out.summary.orders["pending"] == 10
    a = stub.Assign(pb.AssignRequest(warehouse_id="g1", request_id="a1"), metadata=KEY)
    assert a.policy.robot == a.policy.hold == "csgh-rule" and a.fallback_reason == pb.FALLBACK_REASON_UNSPECIFIED
    assert a.decision.robot_plans and a.decision.robot_plans[0].stops[0].action == pb.STOP_ACTION_LOAD
    assert "total" in a.timing_ms
    again = stub.Assign(pb.AssignRequest(warehouse_id="g1", request_id="a1"), metadata=KEY)
    assert again == a  # a retry returns the first response
    summary = stub.GetWarehouse(pb.GetWarehouseRequest(warehouse_id="g1"))
    assert summary.decisions == 1 and summary.robots["busy"] == len(a.decision.robot_plans)


def test_errors_map_to_codes(channel):
    stub = pb_grpc.DecisionServiceStub(channel)
    _register(stub, "g2")
    with pytest.raises(grpc.RpcError) as e:
        stub.Assign(pb.AssignRequest(warehouse_id="g2", request_id="a1"))
    assert e.value.code() == grpc.StatusCode.UNAUTHENTICATED
    with pytest.raises(grpc.RpcError) as e:
        stub.Assign(pb.AssignRequest(warehouse_id="none", request_id="a1"), metadata=KEY)
    assert e.value.code() == grpc.StatusCode.NOT_FOUND
    with pytest.raises(grpc.RpcError) as e:
        stub.Assign(pb.AssignRequest(warehouse_id="g2", request_id=""), metadata=KEY)
    assert e.value.code() == grpc.StatusCode.INVALID_ARGUMENT and "request_id" in e.value.details()
    bad = pb.Event(tote_stored=pb.ToteStored(t=1.0, robot="R0", tote="T0"))
    with pytest.raises(grpc.RpcError) as e:
        stub.ReportEvents(pb.ReportEventsRequest(warehouse_id="g2", request_id="e1", events=[bad]), metadata=KEY)
    assert e.value.code() == grpc.StatusCode.FAILED_PRECONDITION
    assert dict(e.value.trailing_metadata())["olsf-field"] == "events[0].robot"
    with pytest.raises(grpc.RpcError) as e:
        stub.ReportEvents(pb.ReportEventsRequest(warehouse_id="g2", request_id="e2", events=[pb.Event()]), metadata=KEY)
    assert e.value.code() == grpc.StatusCode.INVALID_ARGUMENT
    no_time = pb.Event(order_book_closed=pb.OrderBookClosed())  # t absent: an error as in REST, not t=0
    with pytest.raises(grpc.RpcError) as e:
        stub.ReportEvents(pb.ReportEventsRequest(warehouse_id="g2", request_id="e3", events=[no_time]), metadata=KEY)
    assert e.value.code() == grpc.StatusCode.INVALID_ARGUMENT and dict(e.value.trailing_metadata())["olsf-field"] == (
        "events[0].t"
    )


def test_bytes_that_are_not_protobuf_are_invalid_and_counted(channel, svc):
    raw = channel.unary_unary("/olsf.v1.DecisionService/Assign")  # no serializers: the bytes as they are
    with pytest.raises(grpc.RpcError) as e:
        raw(b"\xff\xff\xff not protobuf", metadata=KEY)
    assert e.value.code() == grpc.StatusCode.INVALID_ARGUMENT and "olsf.v1.AssignRequest" in e.value.details()
    assert 'olsf_errors_total{code="validation_error",transport="grpc"}' in svc.service.metrics.exposition().decode()


def test_health_and_reflection(channel):
    health = health_pb2_grpc.HealthStub(channel)
    assert (
        health.Check(health_pb2.HealthCheckRequest(service="olsf.v1.DecisionService")).status
        == health_pb2.HealthCheckResponse.SERVING
    )
    refl = reflection_pb2_grpc.ServerReflectionStub(channel)
    answers = list(refl.ServerReflectionInfo(iter([reflection_pb2.ServerReflectionRequest(list_services="")])))
    names = {s.name for s in answers[0].list_services_response.service}
    assert "olsf.v1.DecisionService" in names and "grpc.health.v1.Health" in names


def test_buf_breaking_catches_a_removed_field(tmp_path):
    """The breaking check of ``make contracts`` can fail: a copy of proto/ without a field
    of olsf.v1 is refused against the committed baseline (needs the npm tools installed)."""
    buf = ROOT / "contracts" / "node_modules" / ".bin" / "buf"
    if not buf.exists():
        pytest.skip("buf is not installed (make contracts installs it from contracts/package.json)")
    copy = tmp_path / "proto"
    shutil.copytree(ROOT / "proto", copy, ignore=shutil.ignore_patterns("*.py", "*.pyi", "__pycache__"))
    against = ["breaking", "--against", "baseline/olsf-v1.binpb"]
    assert subprocess.run([str(buf), *against], cwd=copy, capture_output=True, check=False).returncode == 0
    proto = copy / "olsf" / "v1" / "decision.proto"
    proto.write_text(proto.read_text().replace("  string station = 4;\n", "", 1))
    r = subprocess.run([str(buf), *against], cwd=copy, capture_output=True, text=True, check=False)
    assert r.returncode != 0 and "deleted" in r.stdout + r.stderr


def test_without_the_key_no_message_is_parsed(channel, svc, monkeypatch):
    """With a key set, a keyless mutating call is UNAUTHENTICATED before its message is
    parsed (an interceptor reads the metadata first), and one larger than the service's
    request limit is refused before it is even held in full: no unauthenticated caller makes
    the service build a message. It registers its own warehouse: under xdist it may run
    without the tests above."""
    stub = pb_grpc.DecisionServiceStub(channel)
    _register(stub, "g-key", "reg-key")
    parsed = []
    for cls in (pb.RegisterWarehouseRequest, pb.AssignRequest):
        original = cls.FromString
        monkeypatch.setattr(cls, "FromString", staticmethod(lambda raw, f=original: parsed.append(len(raw)) or f(raw)))
    with pytest.raises(grpc.RpcError) as e:
        stub.Assign(pb.AssignRequest(warehouse_id="g-key", request_id="a-nokey"))
    assert e.value.code() == grpc.StatusCode.UNAUTHENTICATED
    assert dict(e.value.trailing_metadata())["olsf-code"] == "unauthenticated"
    big = pb.RegisterWarehouseRequest(warehouse_id="g-key", request_id="r" * (20 * 2**20)).SerializeToString()
    raw = channel.unary_unary("/olsf.v1.DecisionService/RegisterWarehouse")
    with pytest.raises(grpc.RpcError) as e:
        raw(big)
    assert e.value.code() in (grpc.StatusCode.RESOURCE_EXHAUSTED, grpc.StatusCode.UNAUTHENTICATED)
    assert parsed == []  # neither message was parsed
    assert stub.Assign(pb.AssignRequest(warehouse_id="g-key", request_id="a-key"), metadata=KEY).epoch >= 1
    assert parsed  # with the key, it is
