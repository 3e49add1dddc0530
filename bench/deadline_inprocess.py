"""The deadline without HTTP: a whole shift through the decision service, called in-process.

The simulator plays the WMS (its events since the last decision, then the assign), as
``bench/service_latency.py`` does over REST, so the figures are the decision function's
own: server time p99 and max, fallbacks by reason, and the slowest assigns with their
timing breakdown (lock wait, policy, fallback); and the process's CPU time per assign
(the simulator's own share included: an upper bound of the service's). ``--snapshot-every`` sets how often the
background snapshot runs (its lock shows as ``lock_wait``).

    python bench/deadline_inprocess.py --policy bq --instance L-15 --system hai --runs 3
"""

from __future__ import annotations

import argparse
import collections
import statistics
import time

from olsf.service.remote import InProcessPolicy
from olsf.service.server import build_service
from olsf.service.settings import Settings
from olsf.service.state_store import MemoryStore
from olsf.simulator.instances import generate
from olsf.simulator.simulation import Simulation


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--policy", default="bq")
    ap.add_argument("--instance", default="L-15")
    ap.add_argument("--system", default="hai", choices=("hai", "exotec"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--deadline-ms", type=float, default=50.0)
    ap.add_argument("--snapshot-every", type=int, default=500)
    ap.add_argument("--runs", type=int, default=1)
    ap.add_argument("--slowest", type=int, default=3)
    args = ap.parse_args()
    print("| run | assigns | z_final | in server mean ms | p99 ms | max ms | process CPU ms / assign | fallbacks |")
    print("|---|---|---|---|---|---|---|---|")
    slow = []
    for run in range(args.runs):
        settings = Settings(policy=args.policy, deadline_ms=args.deadline_ms, snapshot_every=args.snapshot_every)
        wms = InProcessPolicy(build_service(settings, store=MemoryStore()))
        instance = generate(args.instance, args.system, args.seed)
        cpu = time.process_time()
        summary = Simulation(instance, wms, observer=wms.observe).run()
        cpu = time.process_time() - cpu  # the service's and the simulator's (the WMS's) together
        total = sorted(r.timing_ms["total"] for r in wms.responses)
        reasons = collections.Counter(r.fallback_reason for r in wms.responses if r.fallback_reason)
        print(
            f"| {run} | {len(total)} | {summary.z_final} | {statistics.mean(total):.2f} | "
            f"{total[int(0.99 * (len(total) - 1))]:.2f} | {total[-1]:.2f} | {1000 * cpu / len(total):.2f} | "
            f"{sum(reasons.values())} {dict(reasons)} |",
            flush=True,
        )
        slow += [(r.timing_ms["total"], run, r.epoch, r.timing_ms) for r in wms.responses]
    print("\nslowest assigns (ms):")
    for _, run, epoch, timing in sorted(slow, key=lambda x: -x[0])[: args.slowest]:
        parts = ", ".join(f"{k} {v:.1f}" for k, v in timing.items() if v >= 0.05)
        print(f"- run {run}, epoch {epoch}: {parts}")


if __name__ == "__main__":
    main()
