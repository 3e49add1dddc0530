"""Closed loop: the simulator as the WMS of a running service reaches the same z_final as the
same policy in-process with the same seed, over REST and over gRPC."""

import dataclasses
import json

import httpx
import pytest
from service_helpers import Recording, live_service

from olsf.cli.main import main
from olsf.policies.registry import make_policy
from olsf.service import codec
from olsf.service.remote import RemotePolicy, simulate_remote
from olsf.service.settings import Settings
from olsf.simulator import instance_io
from olsf.simulator.instances import generate
from olsf.simulator.simulation import Simulation

CASES = [("S-3", "hai", 0), ("L-1", "exotec", 3), ("L-2", "hai", 1)]


@pytest.fixture(scope="module")
def svc():
    # csgh in the service as in-process; a deadline no loaded CI machine reaches, so no fallback blurs the comparison
    with live_service(Settings(policy="csgh", deadline_ms=30_000)) as s:
        yield s


@pytest.mark.parametrize("name,system,seed", CASES, ids=lambda v: str(v))
@pytest.mark.parametrize("transport", ["rest", "grpc"])
def test_remote_matches_in_process(svc, name, system, seed, transport):
    instance = generate(name, system, seed)
    expected = Simulation(instance, make_policy("csgh"), seed=seed).run()
    url = svc.rest_url if transport == "rest" else svc.grpc_url
    got = simulate_remote(instance, url, seed=seed, warehouse_id=f"loop-{transport}-{name}-{system}")
    assert got.summary.z_final == expected.z_final
    assert got.summary.makespan_s == expected.makespan_s
    assert got.fallbacks == 0 and got.policy == "remote:csgh"


def test_every_decision_matches(svc):
    """Stronger than z_final: the service's decision equals the in-process one at every epoch."""
    instance = generate("L-1", "hai", 5)
    local = Recording(make_policy("csgh"))
    Simulation(instance, local).run()
    remote = RemotePolicy(svc.rest_url, "loop-every")
    seen = Recording(remote)
    Simulation(instance, seen, observer=remote.observe).run()
    assert seen.decisions == local.decisions


def test_cli_simulate_remote(svc, tmp_path, capsys):
    assert main(["simulate", "S-2", "--policy", "remote", "--url", svc.rest_url, "--json"]) == 0
    remote = json.loads(capsys.readouterr().out)
    assert main(["simulate", "S-2", "--policy", "csgh", "--json"]) == 0
    local = json.loads(capsys.readouterr().out)
    assert remote["z_final"] == local["z_final"] and remote["policy"] == "remote:csgh"


def test_cli_remote_bad_input(capsys):
    assert main(["simulate", "S-2", "--policy", "remote"]) == 2
    assert "--url" in capsys.readouterr().err
    assert main(["simulate", "S-2", "--policy", "remote", "--url", "ftp://x"]) == 2
    assert main(["simulate", "S-2", "--policy", "csgh", "--url", "http://x"]) == 2


def test_events_reported_apart_from_the_assign(svc):
    """A WMS may report events as they happen (POST .../events) and ask for decisions apart."""
    instance = generate("S-4", "exotec", 2)
    expected = Simulation(instance, make_policy("csgh")).run()
    pending = []
    with httpx.Client(base_url=svc.rest_url, timeout=30) as c:
        bare = instance_io.to_json(dataclasses.replace(instance, orders=()))
        assert c.put("/v1/warehouses/apart", json={"request_id": "reg", "instance": bare}).status_code == 200

        arrived = []

        def observe(event):
            pending.append(codec.event_to_json(event))
            if event.type == "order_arrived":
                arrived.append(event.order.id)
                if len(arrived) == len(instance.orders):  # the WMS closes the order book after the last one
                    pending.append({"type": "order_book_closed", "t": event.t})

        class Apart:
            name = "apart"
            calls = 0

            def reset(self, inst, seed):
                pass

            def decide(self, state, deadline=None):
                Apart.calls += 1
                if pending:
                    r = c.post("/v1/warehouses/apart/events", json={"request_id": f"e{Apart.calls}", "events": pending})
                    assert r.status_code == 200, r.text
                    pending.clear()
                r = c.post("/v1/warehouses/apart:assign", json={"request_id": f"a{Apart.calls}", "now_s": state.now})
                assert r.status_code == 200, r.text
                return codec.decision_from_json(r.json()["decision"])

        got = Simulation(instance, Apart(), observer=observe).run()
    assert got.z_final == expected.z_final and got.makespan_s == expected.makespan_s


def test_bq_remote_matches_in_process():
    """The learned policy over the service, where its models are in model_store/ (deadline out of the way)."""
    heads = pytest.importorskip("olsf.policies.learned.bq")
    try:
        local = heads.bq("hai")
    except ValueError as exc:  # heads.store.ModelStoreError: no trained heads for hai yet
        pytest.skip(f"no bq models: {exc}")
    instance = generate("S-3", "hai", 0)
    expected = Simulation(instance, local).run()
    with live_service(Settings(policy="bq", deadline_ms=30_000)) as bq:
        for url in (bq.rest_url, bq.grpc_url):
            got = simulate_remote(instance, url, warehouse_id="loop-bq")
            assert got.summary.z_final == expected.z_final and got.policy == "remote:bq" and got.fallbacks == 0
