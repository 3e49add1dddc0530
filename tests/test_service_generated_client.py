"""A Python client generated from the published openapi.json (by openapi-python-client, as
a WMS team would generate one) drives a whole L-3 shift against a live service: the same
z_final as the in-process policy. (The gRPC side: the committed stubs are checked to be
exactly what protoc generates from the .proto, ``test_service_grpc.py``, and they drive
shifts in the closed-loop tests.)"""

from __future__ import annotations

import importlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from service_helpers import live_service

from olsf.policies.registry import make_policy
from olsf.service.contract import openapi
from olsf.service.remote import RemotePolicy
from olsf.service.settings import Settings
from olsf.simulator.instances import generate
from olsf.simulator.simulation import Simulation

PACKAGE = "olsf_decision_service_client"


@pytest.fixture(scope="module")
def generated(tmp_path_factory):
    exe = shutil.which("openapi-python-client", path=str(Path(sys.executable).parent))
    if exe is None:
        pytest.skip("openapi-python-client is not installed (the test extra has it)")
    where = tmp_path_factory.mktemp("client")
    schema = where / "openapi.json"
    schema.write_text(json.dumps(openapi()))
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}")
    r = subprocess.run(
        [exe, "generate", "--path", str(schema), "--output-path", str(where / "out")],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
        check=False,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    sys.path.insert(0, str(where / "out"))
    try:
        yield importlib.import_module(PACKAGE)
    finally:
        sys.path.remove(str(where / "out"))


class GeneratedTransport:
    """RemotePolicy's transport, written against the generated client only."""

    def __init__(self, package, base_url: str, api_key: str):
        self.register_api = importlib.import_module(f"{PACKAGE}.api.default.register")
        self.assign_api = importlib.import_module(f"{PACKAGE}.api.default.assign")
        self.models = importlib.import_module(f"{PACKAGE}.models")
        self.client = package.AuthenticatedClient(
            base_url=base_url, token=api_key, prefix="", auth_header_name="X-API-Key"
        )

    def register(self, wid, body):
        r = self.register_api.sync_detailed(wid, client=self.client, body=self.models.RegisterRequest.from_dict(body))
        assert r.status_code == 200, r.content

    def assign(self, wid, body):
        r = self.assign_api.sync_detailed(wid, client=self.client, body=self.models.AssignRequest.from_dict(body))
        assert r.status_code == 200, r.content
        data = r.parsed.to_dict()  # the generated response model, back to JSON
        return data["decision"], data

    def close(self):
        self.client.get_httpx_client().close()


def test_a_generated_client_drives_a_shift(generated):
    instance = generate("L-3", "hai", 1)
    reference = Simulation(instance, make_policy("csgh"), seed=1).run()
    with live_service(Settings(policy="csgh", deadline_ms=30_000, api_key="k3y")) as svc:
        policy = RemotePolicy(svc.rest_url, "generated", api_key="k3y")
        policy._client.close()
        policy._client = GeneratedTransport(generated, svc.rest_url, "k3y")
        summary = Simulation(instance, policy, seed=1, observer=policy.observe).run()
        # and the summary model reads what the service says
        summary_api = importlib.import_module(f"{PACKAGE}.api.default.summary")
        got = summary_api.sync("generated", client=generated.Client(base_url=svc.rest_url))
    assert summary.z_final == reference.z_final and summary.orders_done == len(instance.orders)
    assert got.decisions == len(policy.responses) and got.orders.to_dict()["done"] == len(instance.orders)
