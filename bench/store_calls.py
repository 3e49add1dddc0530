"""The Redis store's share of an assign: the client CPU of the store calls one assign makes.

An assign takes the warehouse's lease, levels its copy with the store's version, reads the
request's idempotency record, appends its entry and releases the lease. ``three`` is how
the service makes them (the lease's script returns the version, the append's releases the
lease); ``five`` makes the same calls one round trip each, as before commit 2c27154 (the
lease, the version, the record, the append, the release), on today's scripts (its lease
still reads the version too, a few bytes more than the old script's). Each sequence runs ``--assigns``
times against a ``redis-server`` started here on loopback (AOF on, as the service runs
it), with an entry and a record of an L-15 assign's size; the rounds alternate the two.
Reported: this process's CPU per assign (the server's own CPU is Redis's, not counted).

    python bench/store_calls.py --assigns 1500 --rounds 4
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from redis_fixture import start_redis

from olsf.service.state_store import RedisStore, RequestKey

ENTRY = {"events": [{"type": "tote_arrived", "t": 1.0, "tote": f"T{i}"} for i in range(8)], "decision": [0] * 200}
RECORD = {"digest": "d" * 64, "response": {"decisions": [{"robot": f"R{i}", "stops": [1, 2]} for i in range(40)]}}


def assigns(store: RedisStore, sequence: str, n: int) -> float:
    """CPU ms per assign of ``n`` assigns' store calls on a fresh warehouse."""
    store.register("w", {"generation": "g", "instance": {}}, "r0", {"digest": "x", "response": {}})
    started = time.process_time()
    for i in range(n):
        key = RequestKey("g", f"a{i}")
        lease = store.lease("w")
        if sequence == "five":
            store.version("w")
        store.request("w", key)
        if sequence == "five":
            store.append("w", ENTRY, key, RECORD, generation="g", length=i)
            store.release("w", lease)
        else:
            store.append("w", ENTRY, key, RECORD, generation="g", length=i, release=lease)
    return 1000 * (time.process_time() - started) / n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--assigns", type=int, default=1500, help="assigns a round (default 1500)")
    ap.add_argument("--rounds", type=int, default=4, help="rounds of each sequence, alternated (default 4)")
    args = ap.parse_args()
    if shutil.which("redis-server") is None:
        raise SystemExit("redis-server is needed (apt-get install redis-server)")
    workdir = tempfile.mkdtemp()
    redis, url = start_redis(workdir, appendonly=True)
    try:
        ms: dict[str, list[float]] = {"five": [], "three": []}
        for r in range(args.rounds):
            for sequence in ms:
                ms[sequence].append(assigns(RedisStore(url, prefix=f"b{r}{sequence}:"), sequence, args.assigns))
        print("| round trips an assign | client CPU ms per assign, by round | median |\n|---|---|---|")
        for sequence, values in ms.items():
            rounds = ", ".join(f"{v:.3f}" for v in values)
            print(f"| {sequence} | {rounds} | {statistics.median(values):.3f} |")
    finally:
        redis.terminate()
        redis.wait()
        shutil.rmtree(workdir, ignore_errors=True)


if __name__ == "__main__":
    main()
