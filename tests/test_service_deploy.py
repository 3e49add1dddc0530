"""The Docker image, compose file, Prometheus and Grafana configs are wired to what the service exports."""

import json
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import yaml
from fastapi.testclient import TestClient

from olsf.service.rest import create_app
from olsf.service.server import build_service
from olsf.service.settings import Settings

ROOT = Path(__file__).resolve().parents[1]


def exported_metrics() -> set[str]:
    c = TestClient(create_app(build_service(Settings(policy="csgh"))))
    names = set()
    for line in c.get("/metrics").text.splitlines():
        if line.startswith("# TYPE "):
            _, _, name, kind = line.split()
            names.add(name)
            if kind == "histogram":
                names |= {f"{name}_bucket", f"{name}_count", f"{name}_sum"}
            if kind == "counter":
                names.add(f"{name}_total")
    return names


def test_dockerfile():
    text = (ROOT / "Dockerfile").read_text()
    assert text.startswith("#") and "FROM python:3.11-slim" in text
    assert re.search(r"^USER (?!root)\w+", text, re.MULTILINE)
    assert "HEALTHCHECK" in text and "/healthz" in text
    assert "-c constraints.txt '.[serve]'" in text and "COPY model_store/ model_store/" in text
    assert "OLSF_MODEL_STORE" not in text  # the heads are the installed package's (tests/test_service_wheel.py)
    code = "\n".join(line for line in text.splitlines() if not line.startswith("#"))
    assert "torch" not in code.replace(
        '! /opt/olsf/bin/python -c "import torch"', ""
    )  # and the build proves it is absent
    assert 'CMD ["olsf", "serve"]' in text


def package_dirs() -> dict[str, str]:
    """``olsf.<part>`` -> the folder it is installed from (pyproject's package-dir)."""
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-dir"]


def test_image_holds_every_package_the_service_imports():
    code = (
        "import sys, olsf.service.server, olsf.service.rest, olsf.service.grpc_server, olsf.service.remote\n"
        "import olsf.policies.learned.bq\n"
        "print(' '.join(sorted(m for m in sys.modules if m.startswith('olsf.'))))"
    )
    imported = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True, timeout=120
    ).stdout.split()
    dirs = package_dirs()
    used = {dirs[".".join(m.split(".")[:2])].split("/")[0] for m in imported}
    copied = set(re.findall(r"^COPY (\w+)/ \1/$", (ROOT / "Dockerfile").read_text(), re.MULTILINE))
    assert {"service", "simulator", "policies", "features", "proto"} <= used, used
    # every mapped folder, since the install needs them all, and so every one the service imports
    assert {d.split("/")[0] for d in dirs.values()} <= copied, {d.split("/")[0] for d in dirs.values()} - copied
    assert "torch" not in " ".join(imported)


def test_compose_wiring():
    compose = yaml.safe_load((ROOT / "docker-compose.yml").read_text())
    services = compose["services"]
    assert {"olsf", "redis", "prometheus", "grafana"} <= set(services)
    assert {"8080:8080", "50051:50051"} <= set(services["olsf"]["ports"])
    assert services["olsf"]["environment"]["OLSF_REDIS_URL"] == "redis://redis:6379/0"
    command = services["redis"]["command"]
    assert command[command.index("--appendonly") + 1] == "yes"
    prom_mount = next(v for v in services["prometheus"]["volumes"] if v.endswith("/etc/prometheus/prometheus.yml:ro"))
    prom = yaml.safe_load((ROOT / prom_mount.split(":")[0]).read_text())
    [job] = prom["scrape_configs"]
    assert job["metrics_path"] == "/metrics" and job["static_configs"][0]["targets"] == ["olsf:8080"]
    for volume in services["grafana"]["volumes"]:
        assert (ROOT / volume.split(":")[0]).exists(), volume


def test_dashboard_uses_exported_metrics():
    dashboard = json.loads((ROOT / "deploy/grafana/dashboards/olsf-service.json").read_text())
    datasource = yaml.safe_load((ROOT / "deploy/grafana/provisioning/datasources/prometheus.yml").read_text())[
        "datasources"
    ][0]
    exported = exported_metrics()
    used = set()
    for panel in dashboard["panels"]:
        assert panel["datasource"]["uid"] == datasource["uid"]
        for target in panel["targets"]:
            used |= set(re.findall(r"\bolsf_[a-z_]+", target["expr"]))
    assert used and used <= exported, used - exported
    assert {"olsf_assign_duration_seconds_bucket", "olsf_fallbacks_total"} <= used
