"""A warehouse's own policy, chosen at registration (``policy``): a site's model for its site.

The service decides with ``OLSF_POLICY`` unless a registration names one of
``OLSF_WAREHOUSE_POLICIES`` (a learned one also on a model-store channel); the choice is
stored with the registration, so recovery builds the same. A name the service does not
offer, or one whose model is missing, is a 422 naming ``policy``, and nothing is registered.
"""

import grpc
import pytest
from service_helpers import client, instance_json, live_service

from olsf.policies.registry import UnknownPolicy
from olsf.service.protos import instance_message
from olsf.service.server import build_service
from olsf.service.settings import Settings
from olsf.service.state_store import MemoryStore
from olsf.v1 import decision_pb2 as pb
from olsf.v1 import decision_pb2_grpc as pb_grpc

SETTINGS = Settings(policy="csgh", deadline_ms=30_000)


def _register(c, wid, policy=None, rid="reg"):
    body = {"request_id": rid, "instance": instance_json("S-2"), "order_book_closed": True}
    if policy is not None:
        body["policy"] = policy
    return c.put(f"/v1/warehouses/{wid}", json=body)


def test_a_registration_chooses_its_warehouse_policy():
    c = client(SETTINGS)
    assert _register(c, "mine", "g3").json()["summary"]["policy"] == "g3"
    assert _register(c, "theirs").json()["summary"]["policy"] == "csgh"  # the service's
    mine = c.post("/v1/warehouses/mine:assign", json={"request_id": "a1"}).json()
    theirs = c.post("/v1/warehouses/theirs:assign", json={"request_id": "a1"}).json()
    assert mine["policy"] == dict.fromkeys(("order", "tote", "hold", "robot"), "g3")
    assert theirs["policy"]["order"] == "csgh-rule"
    g3_service = client(Settings(policy="g3", deadline_ms=30_000))  # what g3 decides when it is the service's
    assert _register(g3_service, "w").status_code == 200
    assert mine["decision"] == g3_service.post("/v1/warehouses/w:assign", json={"request_id": "a1"}).json()["decision"]
    assert mine["decision"] != theirs["decision"]
    metrics = c.get("/metrics").text  # each assign counted under its warehouse's policy
    assert 'olsf_assign_duration_seconds_count{policy="g3",transport="rest"} 1.0' in metrics
    assert 'olsf_assign_duration_seconds_count{policy="csgh",transport="rest"} 1.0' in metrics


@pytest.mark.parametrize(
    "policy,says",
    [
        ("cpsat-rh", "not a policy this service lets a warehouse choose"),  # registered, but not offered
        ("nope", "not a policy this service lets a warehouse choose"),
        ("g3@site", "take a model-store channel"),
        ("bq-order@no-such-site", "cannot be built"),  # offered, its model is not in the store
    ],
)
def test_a_policy_not_offered_or_missing_is_refused_and_registers_nothing(policy, says):
    c = client(SETTINGS)
    r = _register(c, "w", policy)
    assert r.status_code == 422, r.text
    assert r.json()["error"]["field"] == "policy" and says in r.json()["error"]["message"]
    assert c.get("/v1/warehouses/w").status_code == 404


def test_a_malformed_name_is_refused_by_the_schema():
    r = _register(client(SETTINGS), "w", "G3; rm -rf")
    assert r.status_code == 422 and r.json()["error"]["field"] == "policy"


def test_a_service_that_offers_none_refuses_every_choice():
    c = client(Settings(policy="csgh", deadline_ms=30_000, warehouse_policies=""))
    r = _register(c, "w", "csgh")
    assert r.status_code == 422 and "none (OLSF_WAREHOUSE_POLICIES is empty)" in r.json()["error"]["message"]


@pytest.mark.parametrize("offered,says", [("bq-order,bq-ordr", "bq-ordr"), ("bq-order@site", "name the policy alone")])
def test_a_service_offering_an_unknown_policy_does_not_start(offered, says):
    with pytest.raises(UnknownPolicy, match=says):
        build_service(Settings(policy="csgh", warehouse_policies=offered))


def test_recovery_builds_the_policy_the_registration_chose():
    store = MemoryStore()
    first = client(SETTINGS, store=store)
    assert _register(first, "mine", "g3").status_code == 200
    first.post("/v1/warehouses/mine:assign", json={"request_id": "a1"})
    again = build_service(SETTINGS, store=store)  # a restart on the same store
    assert again.warehouses["mine"].policies.primary_name == "g3"


def test_grpc_registration_chooses_too():
    with live_service(SETTINGS) as svc, grpc.insecure_channel(svc.grpc_url.removeprefix("grpc://")) as ch:
        stub = pb_grpc.DecisionServiceStub(ch)
        request = pb.RegisterWarehouseRequest(
            warehouse_id="g", request_id="reg", instance=instance_message(instance_json("S-2")), policy="g3"
        )
        assert stub.RegisterWarehouse(request).summary.policy == "g3"
        with pytest.raises(grpc.RpcError) as refused:
            stub.RegisterWarehouse(
                pb.RegisterWarehouseRequest(
                    warehouse_id="h", request_id="reg", instance=instance_message(instance_json("S-2")), policy="nope"
                )
            )
        assert refused.value.code() == grpc.StatusCode.INVALID_ARGUMENT and "policy" in refused.value.details()
