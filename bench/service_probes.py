"""The probes of issue 24, rerun: what one client, or a store in trouble, costs the others.

Each probe runs a service of its own on loopback and prints one line of figures:

- ``freeze``: a Redis (AOF) frozen with SIGSTOP for ``--freeze-s`` while a client keeps
  asking for decisions of one warehouse; the outage is the time from the first failed
  request to the first answered one after the resume (the goal: at most the freeze plus 1 s).
- ``registration``: a registration of ``--instance`` (XL: 7.0 MB) and one of 16 MB, while
  another client asks ``/healthz`` every 5 ms: the slowest health answer meanwhile, the
  registration's status and time.
- ``grpc-unauth``: an unauthenticated gRPC RegisterWarehouse of 60 MB, and the service
  process's peak RSS before and after (``VmHWM``).
- ``queue``: five first decisions of five L-15 warehouses asked at once (one decision slot):
  per decision its wait in the queue, its own time (the deadline's, from the slot on) and
  whether C-SGH answered.
- ``view``: an L-15 shift with ``--policy`` decided in-process, with and without a thread
  that asks for the warehouse's live view every 0.5 s: max and p99 of the decisions' server
  time, and how long a view took.
- ``view-cost``: the same shift played first, then two views of its whole log: the first
  turns every entry, the second only draws what is kept.

    python bench/service_probes.py freeze registration grpc-unauth queue view
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from redis_fixture import start_redis  # noqa: E402  (the tests' loopback redis-server)
from service_helpers import free_port, live_service  # noqa: E402

from olsf.service.remote import WmsOutbox  # noqa: E402
from olsf.service.settings import Settings  # noqa: E402
from olsf.simulator import instance_io  # noqa: E402
from olsf.simulator.instances import generate  # noqa: E402


def _request(method: str, url: str, body=None, headers=None, timeout=30.0) -> int:
    """The status of one request (0: no answer); a refusal sent before the whole body was
    (a 413 on a large upload) is read even though the upload was cut off."""
    import http.client
    from urllib.parse import urlparse

    data = None if body is None else (body if isinstance(body, bytes) else json.dumps(body).encode())
    parts = urlparse(url)
    conn = http.client.HTTPConnection(parts.hostname, parts.port, timeout=timeout)
    try:
        conn.putrequest(method, parts.path)
        for k, v in {"content-type": "application/json", **(headers or {})}.items():
            conn.putheader(k, v)
        conn.putheader("content-length", str(len(data or b"")))
        conn.endheaders()
        try:
            if data:
                conn.send(data)
        except OSError:
            pass  # cut off: the answer may be there already
        response = conn.getresponse()
        response.read()
        return response.status
    except OSError:
        return 0
    finally:
        conn.close()


def freeze(args) -> None:
    with tempfile.TemporaryDirectory() as where:
        proc, url = start_redis(where, appendonly=True)
        try:
            settings = Settings(policy="csgh", deadline_ms=30_000, redis_url=url)
            with live_service(settings) as svc:
                outbox = WmsOutbox(generate("S-2", "hai", 0))
                assert _request("PUT", f"{svc.rest_url}/v1/warehouses/f", outbox.registration("reg")) == 200
                stop, log = threading.Event(), []

                def client():
                    n = 0
                    while not stop.is_set():
                        n += 1
                        t = time.monotonic()
                        body = {"request_id": f"a{n}", "now_s": float(n)}
                        status = _request("POST", f"{svc.rest_url}/v1/warehouses/f:assign", body, timeout=60)
                        log.append((t, time.monotonic(), status))
                        time.sleep(0.05)

                thread = threading.Thread(target=client)
                thread.start()
                time.sleep(1.0)
                frozen = time.monotonic()
                proc.send_signal(signal.SIGSTOP)
                time.sleep(args.freeze_s)
                proc.send_signal(signal.SIGCONT)
                resumed = time.monotonic()
                time.sleep(args.freeze_s + 3)
                stop.set()
                thread.join()
            failed = [e for e in log if e[2] != 200]
            first_ok_after = min((e[1] for e in log if e[2] == 200 and e[0] >= frozen), default=float("nan"))
            print(
                f"freeze: Redis stopped {resumed - frozen:.1f} s; {len(failed)} of {len(log)} requests failed; "
                f"outage (freeze to first answer after it) {first_ok_after - frozen:.1f} s"
            )
        finally:
            proc.kill()
            proc.wait()


def registration(args) -> None:
    with live_service(Settings(policy="csgh", deadline_ms=30_000)) as svc:
        body = json.dumps(WmsOutbox(generate(args.instance, "hai", 0)).registration("reg")).encode()
        big = {"request_id": "big", "instance": instance_io.to_json(generate("L-15", "hai", 0))}
        big["instance"]["padding"] = "x" * (16 * 2**20)
        big = json.dumps(big).encode()
        for name, payload in ((args.instance, body), ("16 MB", big)):
            stop, health = threading.Event(), []

            def ping(stop=stop, health=health):
                while not stop.is_set():
                    t = time.perf_counter()
                    _request("GET", f"{svc.rest_url}/healthz")
                    health.append(time.perf_counter() - t)
                    time.sleep(0.005)

            thread = threading.Thread(target=ping)
            thread.start()
            time.sleep(0.3)
            t = time.perf_counter()
            status = _request("PUT", f"{svc.rest_url}/v1/warehouses/r", payload, timeout=120)
            took = time.perf_counter() - t
            time.sleep(0.2)
            stop.set()
            thread.join()
            print(
                f"registration {name} ({len(payload) / 1e6:.1f} MB): {status} in {took * 1000:.0f} ms; "
                f"/healthz meanwhile: {len(health)} answers, max {max(health) * 1000:.1f} ms"
            )


def _rss_peak_kb(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1])
    return -1


def grpc_unauth(args) -> None:
    import grpc

    from olsf.v1 import decision_pb2 as pb

    port, grpc_port = free_port(), free_port()
    env = dict(os.environ, OLSF_API_KEY="k3y", OLSF_PORT=str(port), OLSF_GRPC_PORT=str(grpc_port), OLSF_POLICY="csgh")
    proc = subprocess.Popen([sys.executable, "-m", "olsf.cli", "serve"], env=env, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        while _request("GET", f"http://127.0.0.1:{port}/healthz") != 200:
            if time.monotonic() > deadline:
                raise SystemExit("the service did not start")
            time.sleep(0.1)
        before = _rss_peak_kb(proc.pid)
        big = pb.RegisterWarehouseRequest(warehouse_id="g", request_id="r" * (60 * 2**20)).SerializeToString()
        options = [("grpc.max_send_message_length", 128 * 2**20)]
        with grpc.insecure_channel(f"127.0.0.1:{grpc_port}", options=options) as channel:
            raw = channel.unary_unary("/olsf.v1.DecisionService/RegisterWarehouse")
            t = time.perf_counter()
            try:
                raw(big, timeout=60)
                code = "OK"
            except grpc.RpcError as exc:
                code = exc.code().name
            took = time.perf_counter() - t
        after = _rss_peak_kb(proc.pid)
        print(
            f"grpc-unauth: 60 MB without the key: {code} in {took * 1000:.0f} ms; "
            f"service peak RSS {before / 1024:.0f} -> {after / 1024:.0f} MB"
        )
    finally:
        proc.terminate()
        proc.wait(timeout=30)


def view(args) -> None:
    from olsf.service.remote import InProcessPolicy
    from olsf.service.server import build_service
    from olsf.service.state_store import MemoryStore
    from olsf.simulator.simulation import Simulation

    for with_view in (False, True):
        service = build_service(Settings(policy=args.policy), store=MemoryStore())
        wms = InProcessPolicy(service)
        stop, views = threading.Event(), []

        def watch(stop=stop, service=service, views=views):
            while not stop.wait(0.5):
                if "w" in service.warehouses:
                    t = time.perf_counter()
                    service.view("w")
                    views.append(time.perf_counter() - t)

        thread = threading.Thread(target=watch)
        if with_view:
            thread.start()
        Simulation(generate("L-15", "hai", 0), wms, observer=wms.observe).run()
        stop.set()
        if with_view:
            thread.join()
        total = sorted(r.timing_ms["total"] for r in wms.responses)
        fallbacks = sum(1 for r in wms.responses if r.fallback_reason)
        seen = f"{len(views)} views, median {statistics.median(views) * 1000:.0f} ms" if views else "no view"
        print(
            f"view {'open' if with_view else 'closed'}: {len(total)} assigns, server max {total[-1]:.1f} ms, "
            f"p99 {total[int(0.99 * (len(total) - 1))]:.1f} ms, {fallbacks} fallbacks; {seen}"
        )


def queue(args) -> None:
    from olsf.service import schemas
    from olsf.service.remote import record_shift
    from olsf.service.server import build_service
    from olsf.service.state_store import MemoryStore

    service = build_service(Settings(policy=args.policy), store=MemoryStore())
    firsts = []
    for seed in range(5):
        registration, bodies = record_shift(args.policy, generate("L-15", "hai", seed), seed, 1)
        service.register(f"q{seed}", schemas.RegisterRequest.model_validate(registration))
        firsts.append(schemas.AssignRequest.model_validate(bodies[0]))
    start, answers = threading.Barrier(5), {}

    def ask(k):
        start.wait()
        answers[k] = service.assign(f"q{k}", firsts[k])

    threads = [threading.Thread(target=ask, args=(k,)) for k in range(5)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for k in range(5):
        ms = answers[k].timing_ms
        own = ms["total"] - ms["lock_wait"] - ms["events"] - ms["queue"]
        print(
            f"queue {args.policy} q{k}: queued {ms['queue']:.1f} ms, own {own:.1f} ms, total {ms['total']:.1f} ms, "
            f"fallback {answers[k].fallback_reason}, order part {answers[k].policy.order}"
        )


def view_cost(args) -> None:
    from olsf.service.remote import InProcessPolicy
    from olsf.service.server import build_service
    from olsf.service.state_store import MemoryStore
    from olsf.simulator.simulation import Simulation

    service = build_service(Settings(policy=args.policy), store=MemoryStore())
    wms = InProcessPolicy(service)
    Simulation(generate("L-15", "hai", 0), wms, observer=wms.observe).run()
    times = []
    for _ in range(2):
        t = time.perf_counter()
        page = service.view("w")
        times.append((time.perf_counter() - t) * 1000)
    print(
        f"view-cost: {len(wms.responses)} assigns logged; first view {times[0]:.0f} ms, the next {times[1]:.1f} ms; "
        f"page {len(page) / 1e6:.2f} MB"
    )


PROBES = {
    "freeze": freeze,
    "queue": queue,
    "registration": registration,
    "grpc-unauth": grpc_unauth,
    "view": view,
    "view-cost": view_cost,
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("probes", nargs="+", choices=sorted(PROBES))
    ap.add_argument("--freeze-s", type=float, default=10.0)
    ap.add_argument("--instance", default="XL", help="the registration probe's instance")
    ap.add_argument("--policy", default="bq-order", help="the view probe's policy")
    args = ap.parse_args()
    for name in args.probes:
        PROBES[name](args)


if __name__ == "__main__":
    main()
