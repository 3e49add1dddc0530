"""A wheel install (``pip install .``, not editable) serves ``bq-order`` from any directory:
the served versions of the model store are package data (``olsf/model_store/``).

Builds the wheel from a copy of the sources (no network: ``--no-build-isolation``; the
copy keeps setuptools' build folder out of the clone), unpacks it as an installer would,
and runs the package from it with the interpreter's site hooks off (``python -S``), so the
editable install of this clone cannot answer any import."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

from olsf.policies.learned import model_store

pytestmark = pytest.mark.slow  # builds and installs a wheel

ROOT = Path(__file__).resolve().parents[1]
CHANNELS = (*model_store.CHANNELS, "default-profile")  # the shipped ones; a site's own channel stays in its store
MAX_WHEEL_BYTES = 40 * 2**20

PROBE = """
import olsf.policies.learned.model_store as m
from olsf.cli.main import main
from olsf.service.server import check_policy
from olsf.service.settings import Settings

print("store", m.DEFAULT_STORE)
check_policy(Settings(policy="bq-order"))  # the service's start check, for both systems
raise SystemExit(main(["simulate", "S-1", "--policy", "bq-order"]))
"""


#: what the build does not read (caches, outputs, and the folders no package maps)
SKIP = shutil.ignore_patterns(
    ".git",
    ".venv",
    "build",
    "*.egg-info",
    "__pycache__",
    ".*_cache",
    ".hypothesis",
    "node_modules",
    "runs",
    "out",
    "data",
    "docs",
    "tests",
)


def test_a_wheel_install_serves_bq_order_outside_the_clone(tmp_path):
    source, dist = tmp_path / "source", tmp_path / "dist"
    shutil.copytree(ROOT, source, ignore=SKIP)
    r = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(dist), str(source)],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    [wheel] = dist.glob("olsf-*.whl")
    assert wheel.stat().st_size < MAX_WHEEL_BYTES  # the served versions only, not every trained one
    with zipfile.ZipFile(wheel) as z:
        names = set(z.namelist())
        site = tmp_path / "site"
        z.extractall(site)
    for pointer in sorted(p for c in CHANNELS for p in (ROOT / "model_store").glob(f"*/*/{c}")):
        folder = pointer.parent.relative_to(ROOT)
        version = pointer.read_text().strip()
        assert f"olsf/{folder}/{pointer.name}" in names
        for part in ("model.onnx", "manifest.json"):
            assert f"olsf/{folder}/{version}/{part}" in names, f"{folder}/{version}/{part} is not in the wheel"
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("OLSF_MODEL_STORE", "PYTHONPATH")}
    env["PYTHONPATH"] = os.pathsep.join([str(site), sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]])
    r = subprocess.run(
        [sys.executable, "-S", "-c", PROBE],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
        cwd=elsewhere,
        env=env,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    store = next(line.split(" ", 1)[1] for line in r.stdout.splitlines() if line.startswith("store "))
    assert Path(store).is_relative_to(site) and not Path(store).is_relative_to(ROOT)
