"""Latency of the decision service's assign at L-15 scale, over REST and gRPC, 1 and 32 clients.

Starts ``olsf serve`` on loopback in its own process, then runs closed loops: each client is
a process that simulates its own L-15 warehouse with the service deciding (the simulator as
the WMS, ``service.remote.RemotePolicy``) and times every assign round trip, events included.
Prints p50/p99 of the round trip and of the time inside the decision function
(``timing_ms.total``), the service process's CPU time per request, and the fallback rate.
Bounded by ``--assigns`` per client and ``--seconds`` per configuration.

    python bench/service_latency.py --policy csgh --instance L-15 --clients 1,32 --transports rest,grpc
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from olsf.service.remote import RemotePolicy
from olsf.simulator.instances import generate
from olsf.simulator.simulation import Simulation

sys.path.insert(0, str(Path(__file__).resolve().parent))
from procs import cpu_s, free_port

ROOT = Path(__file__).resolve().parents[1]


class _Enough(Exception):
    pass


def _client(job) -> dict:
    url, instance_name, system, k, assigns, seconds, warmup, nice, barrier = job
    os.nice(nice)
    instance = generate(instance_name, system, k)
    remote = RemotePolicy(url, f"bench-{os.getpid()}-{k}")
    rtt: list[float] = []

    class Timed:
        name = "remote"

        def reset(self, inst, seed):
            remote.reset(inst, seed)

        def decide(self, state, deadline=None):
            if len(rtt) >= assigns or time.monotonic() > until:
                raise _Enough
            t0 = time.perf_counter()
            decision = remote.decide(state)
            rtt.append(time.perf_counter() - t0)
            return decision

    sim = Simulation(instance, Timed(), seed=k, observer=remote.observe)  # registers the warehouse
    barrier.wait()  # every client registered: the timed part starts together
    until = time.monotonic() + seconds
    try:
        sim.run()
    except _Enough:
        pass
    finally:
        remote.close()
    responses = remote.responses[warmup:]
    server = [r["timing_ms"]["total"] / 1000.0 for r in responses]
    fallbacks = sum(1 for r in responses if r.get("fallback_reason") not in (None, "", "FALLBACK_REASON_UNSPECIFIED"))
    first_server = remote.responses[0]["timing_ms"]["total"] if remote.responses else 0.0
    return {
        "rtt": rtt[warmup:],
        "server": server,
        "fallbacks": fallbacks,
        "first_ms": rtt[0] * 1000 if rtt else 0.0,
        "first_server_ms": first_server,
    }


def _wait_ready(url: str, proc: subprocess.Popen, timeout_s: float = 60) -> None:
    import httpx

    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise SystemExit(f"the service exited with {proc.returncode}")
        try:
            if httpx.get(url + "/readyz", timeout=1).status_code == 200:
                return
        except httpx.HTTPError:
            pass
        time.sleep(0.1)
    raise SystemExit("the service did not become ready")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--policy", default="bq", help="the service's policy (OLSF_POLICY): bq, csgh, ...")
    ap.add_argument("--instance", default="L-15")
    ap.add_argument("--system", default="hai", choices=("hai", "exotec"))
    ap.add_argument("--clients", default="1,32", help="comma list of concurrent client counts")
    ap.add_argument("--transports", default="rest,grpc")
    ap.add_argument(
        "--assigns",
        type=int,
        default=0,
        help="assigns per client (default: the whole episode for one client, 80 each for more)",
    )
    ap.add_argument(
        "--nice", type=int, default=0, help="niceness of the client processes (19: the service gets the cores first)"
    )
    ap.add_argument("--seconds", type=float, default=120.0, help="time cap per configuration")
    ap.add_argument(
        "--warmup",
        type=int,
        default=1,
        help="first assigns of each shift left out of the figures (the t=0 one opens every "
        "order present at the start; its round trip is shown as 'first')",
    )
    args = ap.parse_args()

    port, grpc_port = free_port(), free_port()
    env = dict(os.environ, PYTHONPATH=str(ROOT), OLSF_POLICY=args.policy, OLSF_LOG_LEVEL="warning")
    env.pop("OLSF_REDIS_URL", None)
    server = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "olsf.cli",
            "serve",
            "--host",
            "127.0.0.1",
            "--port",
            str(port),
            "--grpc-port",
            str(grpc_port),
        ],
        cwd=ROOT,
        env=env,
    )
    try:
        rest_url, grpc_url = f"http://127.0.0.1:{port}", f"grpc://127.0.0.1:{grpc_port}"
        _wait_ready(rest_url, server)
        load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
        print(
            f"policy {args.policy}, {args.instance} {args.system}, {os.cpu_count()} cores,"
            f" load average before the run {load}\n"
        )
        print(
            "| transport | clients | assigns | round trip p50 ms | p99 ms | in server p50 ms | p99 ms | max ms"
            " | server CPU ms / request | fallbacks | first assign ms (max): round trip / in server |"
        )
        print("|---|---|---|---|---|---|---|---|---|---|---|")
        ctx = mp.get_context("spawn")
        for transport in args.transports.split(","):
            url = rest_url if transport == "rest" else grpc_url
            for n in (int(c) for c in args.clients.split(",")):
                assigns = args.assigns or (10**6 if n == 1 else 80)
                cpu0 = cpu_s(server.pid)
                with ctx.Manager() as manager, ctx.Pool(n) as pool:
                    barrier = manager.Barrier(n)
                    jobs = [
                        (
                            url,
                            args.instance,
                            args.system,
                            k,
                            assigns + args.warmup,
                            args.seconds,
                            args.warmup,
                            args.nice,
                            barrier,
                        )
                        for k in range(n)
                    ]
                    results = pool.map(_client, jobs)
                rtt = np.array([x for r in results for x in r["rtt"]]) * 1000
                srv = np.array([x for r in results for x in r["server"]]) * 1000
                fallbacks = sum(r["fallbacks"] for r in results)
                cpu_ms = (
                    1000 * (cpu_s(server.pid) - cpu0) / max(len(rtt) + n * (args.warmup + 1), 1)
                )  # registrations included
                print(
                    f"| {transport} | {n} | {len(rtt)} | {np.percentile(rtt, 50):.2f} | {np.percentile(rtt, 99):.2f} | "
                    f"{np.percentile(srv, 50):.2f} | {np.percentile(srv, 99):.2f} | {srv.max():.2f} | {cpu_ms:.2f} | "
                    f"{fallbacks} ({100 * fallbacks / max(len(srv), 1):.2f}%) | "
                    f"{max(r['first_ms'] for r in results):.1f} / {max(r['first_server_ms'] for r in results):.1f} |",
                    flush=True,
                )
    finally:
        server.terminate()
        server.wait(timeout=10)


if __name__ == "__main__":
    main()
