"""Schemathesis against the live service, as an API team runs it: every check, every phase
(examples, coverage, fuzzing, and the stateful phase, whose links go from a registration to
its events, assigns and summary), a fixed seed and a bounded number of examples; it finds
nothing, with and without an API key.

One check is left out, with its reason: ``positive_data_acceptance`` wants every
schema-valid request accepted, but the instance format has cross-references that JSON
Schema cannot state (a tote of an SKU the instance does not list, an order for more units
than stock holds); the service answers those 422, naming the field and the rule
(docs/problem.md section 7, tests/test_service_api.py).
"""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from service_helpers import live_service

from olsf.service.settings import Settings

pytestmark = pytest.mark.slow  # thousands of generated requests

EXE = shutil.which("schemathesis", path=str(Path(sys.executable).parent))


@pytest.mark.parametrize("api_key", (None, "k3y"))
def test_schemathesis_every_check_and_phase_finds_nothing(api_key, tmp_path):
    if EXE is None:
        pytest.skip("schemathesis is not installed (the test extra has it)")
    with live_service(Settings(policy="csgh", deadline_ms=30_000, api_key=api_key)) as svc:
        auth = ["--header", f"X-API-Key: {api_key}"] if api_key else []
        r = subprocess.run(
            [EXE, "run", f"{svc.rest_url}/openapi.json", "--checks", "all"]
            + ["--exclude-checks", "positive_data_acceptance", "--max-examples", "15", "--seed", "1", "--no-color"]
            + ["--report-dir", str(tmp_path), *auth],
            capture_output=True,
            text=True,
            timeout=600,
            check=False,
            cwd=tmp_path,  # its cache folder (.schemathesis/) goes there, not into the checkout
        )
    assert r.returncode == 0, r.stdout[-6000:] + r.stderr[-2000:]
    assert "Stateful" in r.stdout  # the stateful phase ran
