"""Smoke: what a new user does. Start ``olsf serve``, drive it with ``olsf simulate --policy
remote`` over REST and gRPC, watch the metrics, stop it with Ctrl-C; bad flags exit 2."""

import json
import os
import signal
import subprocess
import sys
import urllib.request
from pathlib import Path

import pytest
from redis_fixture import redis_url  # noqa: F401  (the fixture)
from service_helpers import free_port, free_ports_in_a_row
from waiting import wait_until

from olsf.cli.main import main

pytestmark = pytest.mark.slow  # each test starts `olsf serve` processes

ROOT = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, PYTHONPATH=str(ROOT), OLSF_LOG_LEVEL="warning")


def _nice():
    os.nice(10)  # the processes these tests start yield the cores to the suite's wall-clock tests (CP-SAT time limits)


def olsf(*args, **kw):
    return subprocess.run(
        [sys.executable, "-m", "olsf.cli", *args],
        cwd=ROOT,
        env=ENV,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
        preexec_fn=_nice,
        **kw,
    )


def _get(url: str) -> str:
    with urllib.request.urlopen(url, timeout=2) as r:
        return r.read().decode()


def _wait_ready(server: subprocess.Popen, port: int) -> None:
    """Until the server answers ready (tests/waiting.py); a server that exits fails at once, with its stderr."""

    def ready() -> bool:
        try:
            return json.loads(_get(f"http://127.0.0.1:{port}/readyz"))["status"] == "ready"
        except OSError:
            return False

    try:
        wait_until(ready, "olsf serve answers ready", alive=lambda: server.poll() is None, poll_s=0.1)
    except AssertionError as exc:
        if server.poll() is not None:
            raise AssertionError(f"olsf serve exited with {server.returncode}: {server.stderr.read()}") from None
        raise exc


def test_serve_simulate_metrics_stop(capsys):
    port, grpc_port = free_port(), free_port()
    server = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "olsf.cli",
            "serve",
            "--port",
            str(port),
            "--grpc-port",
            str(grpc_port),
            "--policy",
            "csgh",
        ],
        cwd=ROOT,
        env=ENV,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_nice,
    )
    try:
        _wait_ready(server, port)
        remote = olsf("simulate", "S-1", "--policy", "remote", "--url", f"http://127.0.0.1:{port}", "--json")
        assert remote.returncode == 0, remote.stderr
        assert main(["simulate", "S-1", "--policy", "remote", "--url", f"grpc://127.0.0.1:{grpc_port}", "--json"]) == 0
        over_grpc = json.loads(capsys.readouterr().out)
        assert main(["simulate", "S-1", "--policy", "csgh", "--json"]) == 0
        local = json.loads(capsys.readouterr().out)
        assert json.loads(remote.stdout)["z_final"] == over_grpc["z_final"] == local["z_final"]
        metrics = _get(f"http://127.0.0.1:{port}/metrics")
        assert 'olsf_assign_duration_seconds_count{policy="csgh",transport="rest"}' in metrics
        assert 'olsf_assign_duration_seconds_count{policy="csgh",transport="grpc"}' in metrics
    finally:
        server.send_signal(signal.SIGINT)
        _, err = server.communicate(timeout=30)
    assert server.returncode == 0, err
    assert "Traceback" not in err
    assert "not durable" in err  # the in-process store says so


def test_serve_bad_flags_exit_2(capsys):
    r = olsf("serve", "--port", "70000")
    assert r.returncode == 2 and "port" in r.stderr and "Traceback" not in r.stderr
    assert main(["serve", "--policy", "nope", "--port", str(free_port()), "--grpc-port", str(free_port())]) == 2
    assert "unknown policy (OLSF_POLICY) 'nope'" in capsys.readouterr().err


def test_service_never_imports_torch():
    """The service's image has no torch: serving, the bq policy included, must not import it."""
    code = (
        "import sys\n"
        "from olsf.service.server import build_service\n"
        "from olsf.service.settings import Settings\n"
        "from olsf.service import rest, grpc_server, remote\n"
        "from olsf.service.schemas import RegisterRequest\n"
        "from olsf.simulator import instance_io\n"
        "from olsf.simulator.instances import generate\n"
        "svc = build_service(Settings(policy='bq'))\n"
        "svc.register('w', RegisterRequest.model_validate("
        "{'request_id': 'r', 'instance': instance_io.to_json(generate('S-1', 'hai', 0))}))\n"
        "assert svc.warehouses['w'].policies.primary is not None, svc.warehouses['w'].policies.missing\n"
        "assert 'torch' not in sys.modules, 'torch was imported'\n"
    )
    r = subprocess.run(
        [sys.executable, "-c", code],
        cwd=ROOT,
        env=ENV,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
        preexec_fn=_nice,
    )
    assert r.returncode == 0, r.stderr


def test_serve_unreachable_store_or_bad_url(capsys):
    ports = ["--port", str(free_port()), "--grpc-port", str(free_port())]
    assert main(["serve", "--policy", "csgh", "--redis-url", f"redis://127.0.0.1:{free_port()}/0", *ports]) == 1
    assert "Redis store cannot be reached" in capsys.readouterr().err
    assert main(["serve", "--redis-url", "localhost:6379", *ports]) == 2
    assert "redis_url" in capsys.readouterr().err


def test_a_taken_port_exits_1_and_names_it(capsys):
    """A REST port in use is exit 1 (not uvicorn's 3); a gRPC port another gRPC server
    holds is refused too (gRPC's default SO_REUSEPORT would have shared it)."""
    import socket

    from olsf.service.grpc_server import start_grpc
    from olsf.service.server import build_service
    from olsf.service.settings import Settings

    taken = socket.socket()
    taken.bind(("127.0.0.1", 0))
    taken.listen()
    try:
        rest = taken.getsockname()[1]
        code = main(["serve", "--policy", "csgh", "--port", str(rest), "--grpc-port", str(free_port())])
        assert code == 1 and f"REST on 127.0.0.1:{rest}" in capsys.readouterr().err
    finally:
        taken.close()
    first, grpc_port = start_grpc(build_service(Settings(policy="csgh")), "127.0.0.1", 0)
    try:
        code = main(["serve", "--policy", "csgh", "--port", str(free_port()), "--grpc-port", str(grpc_port)])
        assert code == 1 and f"gRPC on 127.0.0.1:{grpc_port}" in capsys.readouterr().err
    finally:
        first.stop(grace=0).wait()


def test_models_are_found_from_any_directory_and_missing_ones_stop_the_start(tmp_path, monkeypatch, capsys):
    """The default store is the installed package's, not ./model_store; a store without the
    policy's models is refused at start (exit 1, naming it), not served as all-C-SGH."""
    from olsf.policies.learned.model_store import DEFAULT_STORE
    from olsf.service.server import check_policy
    from olsf.service.settings import Settings

    monkeypatch.chdir(tmp_path)
    settings = Settings(policy="bq-order")
    assert settings.model_store == str(DEFAULT_STORE) and Path(settings.model_store).is_absolute()
    check_policy(settings)  # builds for both systems from here
    empty = tmp_path / "empty"
    monkeypatch.setenv("OLSF_MODEL_STORE", str(empty))
    assert main(["serve", "--policy", "bq", "--port", str(free_port()), "--grpc-port", str(free_port())]) == 1
    err = capsys.readouterr().err
    assert "policy bq cannot be built" in err and str(empty) in err and "Traceback" not in err


def test_serve_with_two_workers_over_redis(redis_url):  # noqa: F811
    """``--workers 2``: two processes share the REST port, worker i answers gRPC on
    grpc-port + i; shifts through REST and through each worker's gRPC port give the
    one-process z_final, and either worker reads the other's warehouse; SIGTERM stops
    them all; without Redis the flag is refused."""
    import redis

    redis.Redis.from_url(redis_url).flushdb()
    refused = olsf("serve", "--workers", "2")
    assert refused.returncode == 2 and "OLSF_REDIS_URL" in refused.stderr
    port, grpc_port = free_port(), free_ports_in_a_row(2)  # (worker 1's gRPC port is grpc_port + 1)
    server = subprocess.Popen(
        [sys.executable, "-m", "olsf.cli", "serve", "--workers", "2", "--redis-url", redis_url]
        + ["--port", str(port), "--grpc-port", str(grpc_port), "--policy", "csgh"],
        cwd=ROOT,
        env=ENV,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_nice,
    )
    local = json.loads(olsf("simulate", "S-2", "--policy", "csgh", "--json").stdout)["z_final"]
    try:
        _wait_ready(server, port)
        for i, url in enumerate(
            (f"http://127.0.0.1:{port}", f"grpc://127.0.0.1:{grpc_port}", f"grpc://127.0.0.1:{grpc_port + 1}")
        ):
            remote = olsf("simulate", "S-2", "--policy", "remote", "--url", url, "--warehouse", f"w{i}", "--json")
            assert remote.returncode == 0, remote.stderr
            assert json.loads(remote.stdout)["z_final"] == local
        for i in range(3):  # each shift is readable from whichever worker takes the connection
            assert json.loads(_get(f"http://127.0.0.1:{port}/v1/warehouses/w{i}"))["decisions"] > 0
    finally:
        server.send_signal(signal.SIGTERM)
        _, err = server.communicate(timeout=60)
    assert server.returncode == 0 and "Traceback" not in err, err


def test_production_refuses_a_redis_without_persistence(redis_url, tmp_path):  # noqa: F811
    """``OLSF_ENV=production`` on a Redis without AOF started with no word: a restart of
    that Redis loses every warehouse. It is refused at start (exit 1, naming the setting)."""
    env = dict(
        os.environ,
        OLSF_ENV="production",
        OLSF_API_KEY="k",
        OLSF_REDIS_URL=redis_url,
        OLSF_PORT=str(free_port()),
        OLSF_GRPC_PORT=str(free_port()),
        OLSF_POLICY="csgh",
    )
    try:
        r = subprocess.run(
            [sys.executable, "-m", "olsf.cli", "serve"],
            capture_output=True,
            text=True,
            timeout=60,
            check=False,
            env=env,
            cwd=tmp_path,
            preexec_fn=_nice,
        )
    except subprocess.TimeoutExpired:
        raise AssertionError("olsf serve started in production on a Redis without persistence") from None
    assert r.returncode == 1, r.stderr
    assert "OLSF_ENV=production" in r.stderr and "appendonly" in r.stderr and "Traceback" not in r.stderr


def test_the_supervisor_polls_every_worker_each_pass():
    """An exited worker left unpolled stays unreaped, and the supervisor's wait for an exit
    would return at once for it, again and again (a spin through the whole drain)."""
    from olsf.service.server import _running

    class Worker:
        def __init__(self, code):
            self.code, self.polled = code, 0

        def poll(self):
            self.polled += 1
            return self.code

    workers = [Worker(None), Worker(0), Worker(-9)]
    assert _running(workers) and [w.polled for w in workers] == [1, 1, 1]
    assert not _running(workers[1:])
