"""Open-loop load on the decision service: many warehouses, a fixed offered load, 1 or N processes.

The load is the simulator's: each warehouse's requests (its WMS events since the last
decision, and the assign) are recorded first from an in-process run of the same policy, so
that replaying them against the service is a real shift (the service decides exactly as
the in-process policy does; its deadline is set high, so no fallback changes a decision).
Then an asyncio driver sends them at a fixed rate (arrivals every 1/rate seconds, round
robin over the warehouses, each warehouse's requests in order): latency is measured from
the scheduled send, so a service that falls behind shows it (open loop). Bounded in count
(``--requests``) and time (``--seconds``) per load point; loopback only.

The service runs on its own cores (``--service-cpus``, by ``taskset``) with Redis, the
driver on the others (``--driver-cpus``). Reported per (processes, offered rate): the
throughput reached, latency p50/p99/max (at the driver, from the scheduled send), the p99
of the decision function's time in the server (``timing_ms.total`` of each answer: from its
start to the decision applied, without the store's append, HTTP, parsing or serialising),
the share of assigns answered within 5 ms in the server (one process: its
``olsf_assign_duration_seconds`` histogram, from the body parsed to the answer serialised,
the append included), server CPU ms per assign; then per process count
the highest rate with p99 <= ``--p99-ms``, and the ratio of N processes to one.

    python bench/service_load.py --policy bq-order --instance L-15 --processes 1,2 --rates 50,100,200,400

``--profile DIR`` runs each service under ``py-spy record --subprocesses`` (CPU samples only,
no idle threads) and writes ``DIR/serve-{processes}-{row}.txt``, the folded stacks of each row's
service with each frame's process: where the CPU of N processes goes that one process does
not spend (its CPU column then includes nothing of py-spy's, which is another process, but
sampling slows the service a little: compare profiled rows with profiled rows only).
"""

from __future__ import annotations

import argparse
import asyncio
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from olsf.service.remote import record_shift
from olsf.simulator.instances import generate

sys.path.insert(0, str(Path(__file__).resolve().parent))
from procs import cpu_s, free_port

ROOT = Path(__file__).resolve().parents[1]


def record(policy_name: str, instance_name: str, system: str, seed: int, limit: int) -> tuple[dict, list[dict]]:
    """A warehouse's registration and its first ``limit`` assign bodies, from an in-process run."""
    return record_shift(policy_name, generate(instance_name, system, seed), seed, limit)


def _within(url: str, le: str = "0.005") -> tuple[float, float]:
    """(assigns within ``le`` seconds, assigns) in the service's assign histogram, all policies."""
    import httpx

    within = total = 0.0
    for line in httpx.get(url + "/metrics", timeout=10).text.splitlines():
        if line.startswith("olsf_assign_duration_seconds_bucket{") and f'le="{le}"' in line:
            within += float(line.rsplit(" ", 1)[1])
        elif line.startswith("olsf_assign_duration_seconds_count{"):
            total += float(line.rsplit(" ", 1)[1])
    return within, total


def _children(pid: int) -> list[int]:
    out = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True, check=False).stdout.split()
    return [int(p) for p in out]


async def drive(url: str, warehouses: list[tuple[str, list[dict]]], rate: float, limit: int, seconds: float):
    """Send the recorded requests at ``rate`` per second; returns (latencies s, the server's
    own times ms as its answers report them, errors, wall s)."""
    import httpx

    queues = [list(bodies) for _, bodies in warehouses]
    busy = [asyncio.Lock() for _ in warehouses]
    latencies: list[float] = []
    in_server: list[float] = []  # timing_ms.total: from the request's arrival at the service to its answer
    errors = 0
    limits = httpx.Limits(max_connections=len(warehouses), max_keepalive_connections=len(warehouses))
    async with httpx.AsyncClient(base_url=url, timeout=60, limits=limits) as client:

        async def one(w: int, body: dict, scheduled: float):
            nonlocal errors
            async with busy[w]:  # a warehouse's requests go in order
                r = await client.post(f"/v1/warehouses/{warehouses[w][0]}:assign", json=body)
            latencies.append(time.perf_counter() - scheduled)
            errors += r.status_code != 200
            if r.status_code == 200:
                in_server.append(r.json()["timing_ms"]["total"])

        start = time.perf_counter()
        tasks, k, w = [], 0, 0
        while k < limit and time.perf_counter() - start < seconds:
            if not any(queues):
                break
            while not queues[w]:
                w = (w + 1) % len(queues)
            scheduled = start + k / rate
            delay = scheduled - time.perf_counter()
            if delay > 0:
                await asyncio.sleep(delay)
            tasks.append(asyncio.create_task(one(w, queues[w].pop(0), scheduled)))
            k += 1
            w = (w + 1) % len(queues)
        await asyncio.gather(*tasks)
        return np.array(latencies), np.array(in_server), errors, time.perf_counter() - start


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--policy", default="bq-order")
    ap.add_argument("--instance", default="L-15")
    ap.add_argument("--system", default="hai", choices=("hai", "exotec"))
    ap.add_argument("--warehouses", type=int, default=8, help="warehouses, one seed each (default 8)")
    ap.add_argument("--per-warehouse", type=int, default=300, help="recorded assigns per warehouse (default 300)")
    ap.add_argument("--processes", default="1,2", help="service process counts (default 1,2)")
    ap.add_argument("--rates", default="25,50,100,200", help="offered loads, assigns per second")
    ap.add_argument("--requests", type=int, default=600, help="assigns per load point at most (default 600)")
    ap.add_argument("--seconds", type=float, default=30.0, help="time cap per load point (default 30)")
    ap.add_argument("--p99-ms", type=float, default=20.0, help="the latency goal for throughput (default 20)")
    ap.add_argument("--service-cpus", default="0", help="taskset CPU list of the service (default 0)")
    ap.add_argument("--driver-cpus", default="1", help="taskset CPU list of this driver (default 1)")
    ap.add_argument("--profile", type=Path, help="folder for py-spy profiles of each service run (see above)")
    args = ap.parse_args()
    if args.profile is not None:
        if shutil.which("py-spy") is None:
            raise SystemExit("--profile needs py-spy (pip install py-spy)")
        args.profile.mkdir(parents=True, exist_ok=True)
    if shutil.which("redis-server") is None:
        raise SystemExit("redis-server is needed (apt-get install redis-server)")
    os.sched_setaffinity(0, {int(c) for c in args.driver_cpus.split(",")})

    print(
        f"recording {args.warehouses} x {args.per_warehouse} assigns of {args.policy} on {args.instance} {args.system}"
    )
    recorded = [record(args.policy, args.instance, args.system, s, args.per_warehouse) for s in range(args.warehouses)]

    workdir = tempfile.mkdtemp()
    redis_port = free_port()
    redis = subprocess.Popen(
        ["taskset", "-c", args.service_cpus, "redis-server", "--port", str(redis_port), "--bind", "127.0.0.1"]
        + ["--save", "", "--appendonly", "yes", "--dir", workdir],
        stdout=subprocess.DEVNULL,
    )
    redis_url = f"redis://127.0.0.1:{redis_port}/0"
    print(f"{os.cpu_count()} cores; service and Redis on CPUs {args.service_cpus}, driver on {args.driver_cpus}\n")
    print(
        "| processes | offered /s | reached /s | assigns | errors | p50 ms | p99 ms | max ms | in server p99 ms "
        "| within 5 ms in server | server CPU ms / assign |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    best: dict[int, float] = {}
    try:
        for row, n in enumerate(int(x) for x in args.processes.split(",")):
            import httpx

            port = free_port()
            env = dict(os.environ, PYTHONPATH=str(ROOT), OLSF_LOG_LEVEL="warning", OLSF_DEADLINE_MS="10000")
            command = [sys.executable, "-m", "olsf.cli", "serve", "--workers", str(n)]
            command += ["--redis-url", redis_url, "--policy", args.policy, "--port", str(port)]
            command += ["--grpc-port", str(free_port() if n == 1 else 0)]
            if args.profile is not None:
                out = args.profile / f"serve-{n}-{row}.txt"
                spy = ["py-spy", "record", "--subprocesses", "--format", "raw", "--rate", "250", "-o", str(out)]
                command = [*spy, "--", *command]
            server = subprocess.Popen(["taskset", "-c", args.service_cpus, *command], env=env)
            url = f"http://127.0.0.1:{port}"
            try:
                for _ in range(600):
                    try:
                        if httpx.get(url + "/readyz", timeout=1).status_code == 200:
                            break
                    except httpx.HTTPError:
                        time.sleep(0.1)
                top = server.pid if args.profile is None else _children(server.pid)[0]  # (py-spy's child)
                pids = [top, *_children(top)] if n > 1 else [top]
                for rate in (float(r) for r in args.rates.split(",")):
                    names = []
                    for w, (registration, bodies) in enumerate(recorded):
                        # fresh ids each row: a row that reused an earlier row's ids (one Redis serves
                        # them all) would be answered from that row's idempotency records, not decided
                        wid = f"load-{row}-{int(rate)}-{w}"
                        httpx.put(f"{url}/v1/warehouses/{wid}", json=registration, timeout=60).raise_for_status()
                        first = dict(bodies[0])  # the t=0 assign (every order present at the start) is warm-up
                        httpx.post(f"{url}/v1/warehouses/{wid}:assign", json=first, timeout=60).raise_for_status()
                        names.append((wid, bodies[1:]))
                    within0 = _within(url) if n == 1 else None
                    cpu0 = cpu_s(*pids)
                    lat, in_server, errors, wall = asyncio.run(drive(url, names, rate, args.requests, args.seconds))
                    cpu_ms = 1000 * (cpu_s(*pids) - cpu0) / max(len(lat), 1)
                    share = "-"  # (with N processes each has its own histogram: not read)
                    if within0 is not None:
                        within1 = _within(url)
                        share = f"{100 * (within1[0] - within0[0]) / max(within1[1] - within0[1], 1):.1f}%"
                    lat_ms = lat * 1000
                    p99 = float(np.percentile(lat_ms, 99))
                    print(
                        f"| {n} | {rate:g} | {len(lat) / wall:.1f} | {len(lat)} | {errors} | "
                        f"{np.percentile(lat_ms, 50):.2f} | {p99:.2f} | {lat_ms.max():.2f} | "
                        f"{np.percentile(in_server, 99) if len(in_server) else float('nan'):.2f} | {share} | "
                        f"{cpu_ms:.2f} |",
                        flush=True,
                    )
                    if p99 <= args.p99_ms and errors == 0:
                        best[n] = max(best.get(n, 0.0), len(lat) / wall)
            finally:
                # under py-spy, its child (the service) is stopped, and py-spy writes the profile as it ends
                for pid in [server.pid] if args.profile is None else _children(server.pid):
                    os.kill(pid, signal.SIGTERM)
                server.wait(timeout=60)
    finally:
        redis.terminate()
        redis.wait(timeout=10)
        shutil.rmtree(workdir, ignore_errors=True)
    print()
    for n, rate in best.items():
        print(f"{n} process(es): {rate:.1f} assigns/s with p99 <= {args.p99_ms:g} ms")
    if 1 in best and len(best) > 1:
        for n, rate in best.items():
            if n > 1:
                print(f"throughput ratio {n} processes / 1: {rate / best[1]:.2f}")


if __name__ == "__main__":
    main()
