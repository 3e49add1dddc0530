"""A real redis-server on a free loopback port for the session's tests (no persistence).

Missing redis-server skips the Redis tests on a workstation, and fails them in CI (CI=true),
where ``.ci/run`` installs it.
"""

from __future__ import annotations

import os
import shutil
import subprocess

import pytest
import redis
from service_helpers import free_port
from waiting import wait_until


def redis_exe() -> str:
    exe = shutil.which("redis-server")
    if exe is None:
        if os.environ.get("CI") == "true":
            pytest.fail("redis-server is missing; .ci/run installs it (apt-get install redis-server)")
        pytest.skip("redis-server is not installed")
    return exe


def start_redis(workdir, port: int | None = None, *, appendonly: bool = False) -> tuple[subprocess.Popen, str]:
    """A redis-server on loopback (``port``: again on a port used before, as after a restart)."""
    port = port or free_port()
    proc = subprocess.Popen(
        [redis_exe(), "--port", str(port), "--bind", "127.0.0.1", "--save", "", "--dir", str(workdir)]
        + ["--appendonly", "yes" if appendonly else "no"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    url = f"redis://127.0.0.1:{port}/0"
    client = redis.Redis.from_url(url)

    def answers() -> bool:
        try:
            return bool(client.ping())
        except redis.ConnectionError:
            return False

    try:
        wait_until(answers, "redis-server starts", alive=lambda: proc.poll() is None, poll_s=0.02)
    except AssertionError as exc:
        proc.kill()
        pytest.fail(str(exc))
    client.close()
    return proc, url


@pytest.fixture(scope="session")
def redis_url(tmp_path_factory):
    proc, url = start_redis(tmp_path_factory.mktemp("redis"))
    yield url
    proc.terminate()
    proc.wait(timeout=10)
