"""The decision service under load, driven by Locust: WMS users replaying simulator shifts.

Each Locust user is one WMS with a warehouse of its own: it registers it, then sends the
shift's requests in order (each assign carries the events since the last decision), and
registers it again for a new shift when the recorded one ends. The shifts are recorded
first by an in-process run of ``--olsf-policy`` (``olsf.service.remote.record_shift``), one
per seed, users taking them in turn; against a service with the same policy and a deadline
that leaves no fallback, every decision is the recorded one. A request that is not a 200 is
a failure, and so is an assign answered by the fallback (``--olsf-allow-fallback`` to count
those as successes). Loopback only: point ``--host`` at the service.

    olsf serve --policy csgh &
    locust -f locustfile.py --headless -u 8 -r 8 -t 30s --host http://127.0.0.1:8080 \\
        --olsf-policy csgh --olsf-instance L-15 --olsf-shifts 8 --olsf-decisions 120

Locust's own statistics (requests per second, latency percentiles by request name, the
failures) are printed at the end and with ``--csv PREFIX`` written to files.
"""

from __future__ import annotations

import itertools
import logging
import os

from locust import HttpUser, constant, events, task

from olsf.service.remote import record_shift
from olsf.simulator.instances import generate

log = logging.getLogger("olsf.locust")
SHIFTS: list[tuple[dict, list[dict]]] = []  # (registration, assign bodies) per recorded shift
_users = itertools.count()


@events.init_command_line_parser.add_listener
def _options(parser):
    parser.add_argument("--olsf-policy", default="csgh", help="the policy the shifts are recorded with")
    parser.add_argument("--olsf-instance", default="L-3", help="the instance of every shift")
    parser.add_argument("--olsf-system", default="hai", choices=("hai", "exotec"))
    parser.add_argument("--olsf-shifts", type=int, default=4, help="shifts recorded (seeds 0..N-1)")
    parser.add_argument("--olsf-decisions", type=int, default=100, help="assigns recorded per shift, at most")
    parser.add_argument("--olsf-api-key", default=os.environ.get("OLSF_API_KEY", ""), help="the service's key")
    parser.add_argument("--olsf-allow-fallback", action="store_true", help="an assign answered by C-SGH succeeds")


@events.init.add_listener
def _record(environment, **kwargs):
    """Record the shifts once, before any user starts (in each process that runs users)."""
    if SHIFTS:
        return
    o = environment.parsed_options
    for seed in range(o.olsf_shifts):
        instance = generate(o.olsf_instance, o.olsf_system, seed)
        SHIFTS.append(record_shift(o.olsf_policy, instance, seed, o.olsf_decisions))
    log.info("recorded %d %s shifts of %s (%s)", len(SHIFTS), o.olsf_instance, o.olsf_policy, o.olsf_system)


class Wms(HttpUser):
    """One WMS and its warehouse: register, then the shift's assigns in order, then again."""

    wait_time = constant(0)  # closed loop: the next request once the last one is answered

    def on_start(self):
        self.number = next(_users)
        self.warehouse = f"locust-{os.getpid()}-{self.number}"
        self.shifts = 0
        key = self.environment.parsed_options.olsf_api_key
        self.headers = {"X-API-Key": key} if key else {}
        self._register()

    def _register(self):
        registration, self.bodies = SHIFTS[(self.number + self.shifts) % len(SHIFTS)]
        self.shifts += 1
        self.step = 0
        body = dict(registration, request_id=f"reg-{self.shifts}")
        path = f"/v1/warehouses/{self.warehouse}"
        with self.client.put(path, json=body, headers=self.headers, name="register", catch_response=True) as r:
            if r.status_code != 200:
                r.failure(f"register: {r.status_code} {r.text[:200]}")

    @task
    def assign(self):
        if self.step >= len(self.bodies):
            self._register()
            return
        body = self.bodies[self.step]
        self.step += 1
        path = f"/v1/warehouses/{self.warehouse}:assign"
        with self.client.post(path, json=body, headers=self.headers, name="assign", catch_response=True) as r:
            if r.status_code != 200:
                r.failure(f"assign: {r.status_code} {r.text[:200]}")
            elif r.json()["fallback_reason"] and not self.environment.parsed_options.olsf_allow_fallback:
                r.failure(f"assign answered by the fallback: {r.json()['fallback_reason']}")
