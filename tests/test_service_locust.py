"""locustfile.py, headless for 10 s against a live service on loopback: WMS users replaying
simulator shifts, every request answered, none by the fallback (the figures: BENCHMARKS.md)."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import pytest
from service_helpers import live_service

from olsf.service.settings import Settings

pytestmark = pytest.mark.slow  # a 10 s Locust run

ROOT = Path(__file__).resolve().parents[1]


def test_locust_drives_registered_warehouses_with_recorded_shifts(tmp_path):
    with live_service(Settings(policy="csgh", deadline_ms=30_000, api_key="k3y")) as svc:
        r = subprocess.run(
            [sys.executable, "-m", "locust", "-f", str(ROOT / "locustfile.py"), "--headless"]
            + ["-u", "4", "-r", "4", "-t", "10s", "--host", svc.rest_url, "--only-summary"]
            + ["--csv", str(tmp_path / "run"), "--olsf-instance", "L-2", "--olsf-shifts", "2"]
            + ["--olsf-decisions", "40", "--olsf-api-key", "k3y"],
            capture_output=True,
            text=True,
            timeout=180,
            check=False,
            cwd=tmp_path,
        )
        registered = [w for w in svc.service.warehouses if w.startswith("locust-")]
    assert r.returncode == 0, r.stderr[-3000:]  # Locust exits 1 when a request failed
    with open(tmp_path / "run_stats.csv") as f:
        rows = {row["Name"]: row for row in csv.DictReader(f)}
    assert int(rows["assign"]["Request Count"]) > 0 and int(rows["register"]["Request Count"]) >= 4
    assert int(rows["Aggregated"]["Failure Count"]) == 0
    assert len(registered) == 4  # a warehouse per user
