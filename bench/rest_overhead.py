"""What the REST path adds to an assign, in-process: the same recorded requests answered by
``DecisionService.assign`` called directly, and by the ASGI app (routing, middleware,
dependencies, parsing, serialising, metrics), without a socket or an HTTP parser.

Each warehouse's requests are recorded from an in-process run of the policy
(``record_shift``, as ``bench/service_load.py`` does), then replayed in order against a
fresh registration, once per mode; the process's CPU time per assign is reported for each
mode, with the event loop's own thread's (the app's work, the worker threads' not), and
the difference, the app's cost. uvicorn's HTTP parsing (h11) is in neither:
``bench/service_load.py`` measures the whole server. ``--profile FILE`` writes cProfile's
statistics of the ASGI mode's event loop (``python -m pstats FILE``).

``--http N``: the whole REST path of a server process alone (uvicorn and h11, the app, the
hand-over to a worker thread) without the decision: ``olsf``'s app under uvicorn in a
process of its own, its service's assign answering one canned response, N assigns sent one
after the other over one kept-alive connection; the server process's CPU per assign.

    python bench/rest_overhead.py --policy bq-order --instance L-15 --warehouses 4 --per-warehouse 80 --repeat 3
    python bench/rest_overhead.py --http 2000 --repeat 3
"""

from __future__ import annotations

import argparse
import asyncio
import cProfile
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

from olsf.service import schemas
from olsf.service.remote import record_shift
from olsf.service.rest import create_app
from olsf.service.server import build_service
from olsf.service.settings import Settings
from olsf.service.state_store import MemoryStore
from olsf.simulator.instances import generate

sys.path.insert(0, str(Path(__file__).resolve().parent))
from procs import cpu_s, free_port


async def _call(app, method: str, path: str, body: bytes) -> tuple[int, bytes]:
    """One request through the ASGI app, as uvicorn would hand it over."""
    scope = {
        "type": "http",
        "asgi": {"version": "3.0", "spec_version": "2.4"},
        "http_version": "1.1",
        "method": method,
        "scheme": "http",
        "path": path,
        "raw_path": path.encode(),
        "query_string": b"",
        "root_path": "",
        "headers": [
            (b"host", b"127.0.0.1"),
            (b"content-type", b"application/json"),
            (b"content-length", str(len(body)).encode()),
        ],
        "client": ("127.0.0.1", 50000),
        "server": ("127.0.0.1", 8080),
        "state": {},
    }
    sent = False
    status, chunks = 0, []

    async def receive():
        nonlocal sent
        if sent:
            await asyncio.Event().wait()  # the client stays connected
        sent = True
        return {"type": "http.request", "body": body, "more_body": False}

    async def send(message):
        nonlocal status
        if message["type"] == "http.response.start":
            status = message["status"]
        elif message["type"] == "http.response.body":
            chunks.append(message.get("body", b""))

    await app(scope, receive, send)
    return status, b"".join(chunks)


def _service(policy: str):
    return build_service(Settings(policy=policy, deadline_ms=10_000), store=MemoryStore())


def direct(policy: str, recorded: list[tuple[dict, list[bytes]]]) -> tuple[float, int]:
    """CPU seconds of the assigns called on the service (parsed once, as the app would), and their count."""
    service = _service(policy)
    cpu, n = 0.0, 0
    for k, (registration, bodies) in enumerate(recorded):
        wid = f"w{k}"
        service.register(wid, schemas.RegisterRequest.model_validate(registration))
        service.assign(wid, schemas.AssignRequest.model_validate_json(bodies[0]))  # warm-up, as service_load
        t = time.process_time()
        for raw in bodies[1:]:
            response = service.assign(wid, schemas.AssignRequest.model_validate_json(raw))
            response.model_dump_json()
        cpu += time.process_time() - t
        n += len(bodies) - 1
    return cpu, n


def threaded(policy: str, recorded: list[tuple[dict, list[bytes]]]) -> tuple[float, int]:
    """CPU seconds of the same assigns, parsed and decided in worker threads of an event loop
    (as the app runs them), without the app."""
    from anyio import to_thread

    service = _service(policy)

    async def run() -> tuple[float, int]:
        cpu, n = 0.0, 0
        for k, (registration, bodies) in enumerate(recorded):
            wid = f"w{k}"
            service.register(wid, schemas.RegisterRequest.model_validate(registration))
            service.assign(wid, schemas.AssignRequest.model_validate_json(bodies[0]))
            t = time.process_time()
            for raw in bodies[1:]:
                body = await to_thread.run_sync(schemas.AssignRequest.model_validate_json, raw)
                response = await to_thread.run_sync(service.assign, wid, body)
                response.model_dump_json()
            cpu += time.process_time() - t
            n += len(bodies) - 1
        return cpu, n

    return asyncio.run(run())


def through_app(policy: str, recorded: list[tuple[dict, list[bytes]]], profile: cProfile.Profile | None):
    """CPU seconds of the same assigns through the ASGI app, those of the event loop's
    thread among them (the app's own work, the worker threads' excluded), and their count."""
    service = _service(policy)
    app = create_app(service)

    async def run() -> tuple[float, float, int]:
        cpu, loop, n = 0.0, 0.0, 0
        for k, (registration, bodies) in enumerate(recorded):
            path = f"/v1/warehouses/w{k}"
            status, out = await _call(app, "PUT", path, json.dumps(registration).encode())
            assert status == 200, out
            status, out = await _call(app, "POST", path + ":assign", bodies[0])
            assert status == 200, out
            t, t_loop = time.process_time(), time.thread_time()
            if profile is not None:
                profile.enable()
            for raw in bodies[1:]:
                status, out = await _call(app, "POST", path + ":assign", raw)
                assert status == 200, out
            if profile is not None:
                profile.disable()
            cpu += time.process_time() - t
            loop += time.thread_time() - t_loop
            n += len(bodies) - 1
        return cpu, loop, n

    return asyncio.run(run())


def serve_stubbed(port: int) -> None:
    """The app under uvicorn, its service's assign answering one canned response (``--http``)."""
    import uvicorn

    from olsf.simulator import instance_io

    service = build_service(Settings(policy="csgh"), store=MemoryStore())
    instance = instance_io.to_json(generate("S-1", "hai", 0))
    service.register("w1", schemas.RegisterRequest.model_validate({"request_id": "r", "instance": instance}))
    canned = service.assign("w1", schemas.AssignRequest.model_validate({"request_id": "a0"}))
    service.assign = lambda warehouse_id, request: canned  # type: ignore[method-assign]
    uvicorn.run(create_app(service), host="127.0.0.1", port=port, log_level="warning", access_log=False)


def over_http(n: int) -> float:
    """Server CPU ms per assign of the stubbed server (``--http``)."""
    import httpx

    port = free_port()
    server = subprocess.Popen([sys.executable, __file__, "--serve-stubbed", str(port)])
    try:
        url = f"http://127.0.0.1:{port}"
        for _ in range(600):
            try:
                httpx.get(url + "/healthz", timeout=1)
                break
            except httpx.HTTPError:
                time.sleep(0.1)
        body = {"request_id": "a1", "events": [{"type": "order_book_closed", "t": 1.0}] * 5, "now_s": 3.0}
        with httpx.Client(base_url=url) as client:
            for _ in range(200):  # warm-up
                client.post("/v1/warehouses/w1:assign", json=body).raise_for_status()
            cpu = cpu_s(server.pid)
            for _ in range(n):
                client.post("/v1/warehouses/w1:assign", json=body).raise_for_status()
            return 1000 * (cpu_s(server.pid) - cpu) / n
    finally:
        server.terminate()
        server.wait(timeout=30)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--policy", default="bq-order")
    ap.add_argument("--instance", default="L-15")
    ap.add_argument("--system", default="hai", choices=("hai", "exotec"))
    ap.add_argument("--warehouses", type=int, default=4)
    ap.add_argument("--per-warehouse", type=int, default=80)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--profile", type=Path, help="cProfile statistics of the ASGI mode, to this file")
    ap.add_argument("--http", type=int, metavar="N", help="N stubbed assigns over HTTP instead (see above)")
    ap.add_argument("--serve-stubbed", type=int, metavar="PORT", help=argparse.SUPPRESS)  # (--http's server)
    args = ap.parse_args()
    if args.serve_stubbed is not None:
        return serve_stubbed(args.serve_stubbed)
    if args.http is not None:
        print("| run | stubbed assigns | server CPU ms / assign |\n|---|---|---|")
        for run in range(args.repeat):
            print(f"| {run} | {args.http} | {over_http(args.http):.3f} |", flush=True)
        return None
    recorded = []
    for seed in range(args.warehouses):
        registration, bodies = record_shift(
            args.policy, generate(args.instance, args.system, seed), seed, args.per_warehouse
        )
        recorded.append((registration, [json.dumps(b).encode() for b in bodies]))
    profile = cProfile.Profile() if args.profile is not None else None
    print("| run | assigns | direct CPU ms / assign | in threads | ASGI app | its event loop | app - direct |")
    print("|---|---|---|---|---|---|---|")
    added = []
    for run in range(args.repeat):
        cpu_d, n = direct(args.policy, recorded)
        cpu_t, _ = threaded(args.policy, recorded)
        cpu_a, cpu_loop, _ = through_app(args.policy, recorded, profile)
        added.append(1000 * (cpu_a - cpu_d) / n)
        print(
            f"| {run} | {n} | {1000 * cpu_d / n:.3f} | {1000 * cpu_t / n:.3f} | {1000 * cpu_a / n:.3f} | "
            f"{1000 * cpu_loop / n:.3f} | {added[-1]:.3f} |",
            flush=True,
        )
    print(f"\nASGI app less direct, median: {statistics.median(added):.3f} ms per assign")
    if profile is not None:
        profile.dump_stats(args.profile)


if __name__ == "__main__":
    main()
