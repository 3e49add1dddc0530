"""What the REST path adds to an assign, in-process: the same recorded requests answered by
``DecisionService.assign`` called directly, and by the ASGI app (routing, middleware,
dependencies, parsing, serialising, metrics), without a socket or an HTTP parser.

Each warehouse's requests are recorded from an in-process run of the policy
(``record_shift``, as ``bench/service_load.py`` does), then replayed in order against a
fresh registration, once per mode; the process's CPU time per assign is reported for each
mode, and their difference is the app's own cost. uvicorn's HTTP parsing (h11) is not in
either: ``bench/service_load.py`` measures the whole server. ``--profile FILE`` writes
cProfile's statistics of the ASGI mode (``python -m pstats FILE``).

    python bench/rest_overhead.py --policy bq-order --instance L-15 --warehouses 4 --per-warehouse 80 --repeat 3
"""

from __future__ import annotations

import argparse
import asyncio
import cProfile
import json
import statistics
import time
from pathlib import Path

from olsf.service import schemas
from olsf.service.remote import record_shift
from olsf.service.rest import create_app
from olsf.service.server import build_service
from olsf.service.settings import Settings
from olsf.service.state_store import MemoryStore
from olsf.simulator.instances import generate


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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--policy", default="bq-order")
    ap.add_argument("--instance", default="L-15")
    ap.add_argument("--system", default="hai", choices=("hai", "exotec"))
    ap.add_argument("--warehouses", type=int, default=4)
    ap.add_argument("--per-warehouse", type=int, default=80)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--profile", type=Path, help="cProfile statistics of the ASGI mode, to this file")
    args = ap.parse_args()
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
