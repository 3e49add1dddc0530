"""Schemathesis against the service's own OpenAPI schema, in-process: no input gives a server error."""

import schemathesis
from hypothesis import HealthCheck, settings
from schemathesis.checks import not_a_server_error

from olsf.service.rest import create_app
from olsf.service.schemas import RegisterRequest
from olsf.service.server import build_service
from olsf.service.settings import Settings
from olsf.simulator import instance_io
from olsf.simulator.instances import generate

service = build_service(Settings(policy="csgh", deadline_ms=30_000))
app = create_app(service)
# a registered warehouse, so that generated events and assigns for it reach the decision function, not only the 404
_body = {"request_id": "seed", "instance": instance_io.to_json(generate("S-1", "hai", 0))}
service.register("w", RegisterRequest.model_validate(_body))

schema = schemathesis.openapi.from_asgi("/openapi.json", app)


@schema.parametrize()
@settings(max_examples=40, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)
def test_no_server_error(case):
    if "warehouse_id" in (case.path_parameters or {}) and case.method != "PUT":
        case.path_parameters["warehouse_id"] = "w"  # most requests then hit the live warehouse
    case.call_and_validate(checks=[not_a_server_error])
