"""A real Prometheus server scrapes the service and evaluates every query of the Grafana
dashboard; each returns data. Debian's ``prometheus`` package (``.ci/run`` installs it);
missing, the test is skipped on a workstation and fails in CI."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import subprocess
import time
import urllib.parse
import urllib.request
from pathlib import Path

import pytest
from service_helpers import free_port, live_service, register

from olsf.policies.registry import make_policy
from olsf.service.settings import Settings

ROOT = Path(__file__).resolve().parents[1]


def dashboard_queries() -> list[str]:
    dashboard = json.loads((ROOT / "deploy/grafana/dashboards/olsf-service.json").read_text())
    return [target["expr"] for panel in dashboard["panels"] for target in panel["targets"]]


class SometimesLate:
    """C-SGH that gives up on every other decision, as a primary past its deadline: the
    fallback series then has data too."""

    name = "csgh"

    def __init__(self):
        self.inner, self.calls = make_policy("csgh"), 0

    def reset(self, instance, seed):
        self.inner.reset(instance, seed)

    def decide(self, state, deadline=None):
        self.calls += 1
        if deadline is not None and self.calls % 2 == 0:
            raise TimeoutError("past the deadline")
        return self.inner.decide(state)


def _get(url: str) -> dict:
    with urllib.request.urlopen(url, timeout=5) as r:
        return json.loads(r.read())


def _post(url: str, body: dict) -> None:
    request = urllib.request.Request(
        url, data=json.dumps(body).encode(), headers={"content-type": "application/json"}, method="POST"
    )
    with contextlib.suppress(urllib.error.HTTPError):  # the 404s are wanted: the error series
        urllib.request.urlopen(request, timeout=30).read()


def test_prometheus_scrapes_and_every_dashboard_query_has_data(tmp_path):
    exe = shutil.which("prometheus")
    if exe is None:
        if os.environ.get("CI") == "true":
            pytest.fail("prometheus is missing; .ci/run installs it (apt-get install prometheus)")
        pytest.skip("prometheus is not installed (apt-get install prometheus)")
    with live_service(Settings(policy="csgh", deadline_ms=30_000), policy_factory=lambda inst: SometimesLate()) as svc:
        target = svc.rest_url.removeprefix("http://")
        config = tmp_path / "prometheus.yml"
        config.write_text(
            "global:\n  scrape_interval: 1s\n  evaluation_interval: 1s\n"
            f"scrape_configs:\n  - job_name: olsf\n    static_configs:\n      - targets: ['{target}']\n"
        )
        port = free_port()
        proc = subprocess.Popen(
            [exe, f"--config.file={config}", f"--storage.tsdb.path={tmp_path / 'data'}"]
            + [f"--web.listen-address=127.0.0.1:{port}"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        api = f"http://127.0.0.1:{port}/api/v1/query?query="
        try:
            import httpx

            with httpx.Client(base_url=svc.rest_url, timeout=30) as c:
                register(c, "prom", rid="r-prom")
            missing = dashboard_queries()
            deadline = time.monotonic() + 60  # bounded: traffic and scrapes for at most a minute
            epoch = 0
            while missing and time.monotonic() < deadline:
                epoch += 1
                _post(f"{svc.rest_url}/v1/warehouses/prom:assign", {"request_id": f"a{epoch}", "now_s": float(epoch)})
                _post(f"{svc.rest_url}/v1/warehouses/none:assign", {"request_id": f"n{epoch}"})
                time.sleep(0.5)
                still = []
                for query in missing:
                    try:
                        answer = _get(api + urllib.parse.quote(query))
                    except OSError:
                        still.append(query)  # Prometheus still starting
                        continue
                    assert answer["status"] == "success", (query, answer)
                    if not answer["data"]["result"]:
                        still.append(query)
                missing = still
            assert not missing, f"dashboard queries without data after a minute: {missing}"
            up = _get(api + "up")["data"]["result"]
            assert up and up[0]["value"][1] == "1"  # the scrape itself succeeded
        finally:
            proc.terminate()
            proc.wait(timeout=10)
