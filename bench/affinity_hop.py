"""The CPU of the hop between processes (``--workers N``, issue 25): a request served by its
warehouse's owner against the same request reaching the other process, which forwards it.

Two ``olsf serve`` processes over one Redis (the same owner proxy, link and gRPC forwarder
as the workers of one ``olsf serve --workers 2``, but each process's CPU read on its own):
the first registers a warehouse and so owns it; then ``--requests`` summary reads go to the
owner, then as many to the other process, over REST (one kept-alive connection) and over
gRPC (one channel). Reported per round: each process's CPU ms per request, and the hop's
cost, the difference of the totals. Closed loop, one request at a time: CPU time is what is
read, so a loaded machine slows it down but moves the figures little.

    python bench/affinity_hop.py --requests 2000 --rounds 3
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import grpc
import httpx

from olsf.simulator import instance_io
from olsf.simulator.instances import generate
from olsf.v1 import decision_pb2 as pb
from olsf.v1 import decision_pb2_grpc as pb_grpc

sys.path.insert(0, str(Path(__file__).resolve().parent))
from procs import cpu_s, free_port


def _ready(url: str) -> None:
    for _ in range(600):
        try:
            if httpx.get(f"{url}/readyz", timeout=1).status_code == 200:
                return
        except httpx.HTTPError:
            pass
        time.sleep(0.1)
    raise SystemExit(f"{url} did not get ready")


def _asker(transport: str, url: str, target: str) -> tuple[Callable[[], object], Callable[[], None]]:
    """One summary read of the warehouse over ``transport``, and what closes its connection."""
    if transport == "REST":
        client = httpx.Client(base_url=url)
        return lambda: client.get("/v1/warehouses/w").raise_for_status(), client.close
    channel = grpc.insecure_channel(target)
    stub = pb_grpc.DecisionServiceStub(channel)
    return lambda: stub.GetWarehouse(pb.GetWarehouseRequest(warehouse_id="w")), channel.close


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--requests", type=int, default=2000, help="requests per measurement (default 2000)")
    ap.add_argument("--rounds", type=int, default=3, help="measurements of each kind (default 3)")
    args = ap.parse_args()
    if shutil.which("redis-server") is None:
        raise SystemExit("redis-server is needed (apt-get install redis-server)")
    workdir = tempfile.mkdtemp()
    redis_port = free_port()
    redis = subprocess.Popen(
        ["redis-server", "--port", str(redis_port), "--bind", "127.0.0.1", "--save", "", "--dir", workdir],
        stdout=subprocess.DEVNULL,
    )
    env = dict(os.environ, OLSF_LOG_LEVEL="warning")
    services, rest, grpc_targets = [], [], []
    try:
        for _ in range(2):
            port, grpc_port = free_port(), free_port()
            services.append(
                subprocess.Popen(
                    [sys.executable, "-m", "olsf.cli", "serve", "--redis-url", f"redis://127.0.0.1:{redis_port}/0"]
                    + ["--policy", "csgh", "--port", str(port), "--grpc-port", str(grpc_port)],
                    env=env,
                )
            )
            rest.append(f"http://127.0.0.1:{port}")
            grpc_targets.append(f"127.0.0.1:{grpc_port}")
        for url in rest:
            _ready(url)
        body = {
            "request_id": "reg",
            "instance": instance_io.to_json(generate("S-2", "hai", 0)),
            "order_book_closed": True,
        }
        httpx.put(f"{rest[0]}/v1/warehouses/w", json=body, timeout=60).raise_for_status()  # the first owns it
        print("| transport | reaching | owner ms | other ms | total ms / request |")
        print("|---|---|---|---|---|")
        totals: dict[tuple[str, str], list[float]] = {}
        for _ in range(args.rounds):
            for transport in ("REST", "gRPC"):
                for k, reaching in enumerate(("the owner", "the other")):
                    ask, close = _asker(transport, rest[k], grpc_targets[k])
                    for _ in range(50):  # connections open, caches warm
                        ask()
                    before = [cpu_s(s.pid) for s in services]
                    for _ in range(args.requests):
                        ask()
                    used = [1000 * (cpu_s(s.pid) - b) / args.requests for s, b in zip(services, before, strict=True)]
                    close()
                    totals.setdefault((transport, reaching), []).append(sum(used))
                    print(f"| {transport} | {reaching} | {used[0]:.3f} | {used[1]:.3f} | {sum(used):.3f} |", flush=True)
        print()
        for transport in ("REST", "gRPC"):
            direct, hop = (sum(totals[(transport, r)]) / args.rounds for r in ("the owner", "the other"))
            print(
                f"{transport}: the hop costs {hop - direct:.3f} ms CPU per request ({direct:.3f} served by the owner)"
            )
    finally:
        for s in services:
            s.terminate()
            s.wait(timeout=30)
        redis.terminate()
        redis.wait(timeout=10)
        shutil.rmtree(workdir, ignore_errors=True)


if __name__ == "__main__":
    main()
