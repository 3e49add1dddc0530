"""What recovery, a rejected request and a snapshot cost at the end of a whole shift.

A shift runs through the decision service in-process (``bench/deadline_inprocess.py``'s
driver, no deadline), then, on its final log: recovery from the whole log with a policy
asked to decide every logged decision again (as before ``Replayable``), recovery from the
whole log remembering the decisions, recovery from the newest snapshot and its tail; the
state rebuilt after a rejected request from the whole log and from the snapshot; taking
and reading one snapshot, and its size. Medians of ``--repeat``.

    python bench/snapshot_costs.py --policy csgh --instance L-15 --system hai
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from olsf.policies.registry import make_policy
from olsf.service import snapshot
from olsf.service.remote import InProcessPolicy
from olsf.service.server import build_service
from olsf.service.settings import Settings
from olsf.service.state_store import MemoryStore
from olsf.service.warehouse_log import Entry, replay
from olsf.simulator.instances import generate
from olsf.simulator.simulation import Simulation


class AskedAgain:
    """The policy without ``replay``: recovery must ask it to decide every logged decision again."""

    def __init__(self, name: str, system: str):
        self.inner, self.name = make_policy(name, system=system), name

    def reset(self, instance, seed):
        self.inner.reset(instance, seed)

    def decide(self, state, deadline=None):
        return self.inner.decide(state, deadline)


def _ms(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(1000 * (time.perf_counter() - t))
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--policy", default="csgh")
    ap.add_argument("--instance", default="L-15")
    ap.add_argument("--system", default="hai", choices=("hai", "exotec"))
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    store = MemoryStore()
    settings = Settings(policy=args.policy, deadline_ms=60_000, snapshot_every=500)
    service = build_service(settings, store=store)
    wms = InProcessPolicy(service)
    Simulation(generate(args.instance, args.system, 0), wms, observer=wms.observe).run()
    service.wait_for_snapshots()
    warehouse = service.warehouses["w"]
    whole = store.load("w", snapshot=False)
    newest = store.load("w")
    asking = build_service(
        settings, store=store, recover=False, policy_factory=lambda i: AskedAgain(args.policy, i.system)
    )

    entries = [Entry.from_json(raw) for raw in whole.log]

    def rebuild_whole():  # what a rejected request cost before snapshots
        state = warehouse.fresh_state()
        for entry in entries:
            replay(state, entry)

    taken = snapshot.take(warehouse.state, warehouse.policies, warehouse.length, 0, 0)
    rows = [
        ("recovery, whole log, the policy asked again", _ms(lambda: asking.directory.restore(whole), 1)),
        (
            "recovery, whole log, decisions remembered (`replay`)",
            _ms(lambda: service.directory.restore(whole), args.repeat),
        ),
        (
            f"recovery, snapshot + {len(newest.log)} entries",
            _ms(lambda: service.directory.restore(newest), args.repeat),
        ),
        ("rebuild after a rejected request, whole log", _ms(rebuild_whole, args.repeat)),
        ("rebuild after a rejected request, from the snapshot", _ms(warehouse.rebuild, args.repeat)),
        ("take a snapshot", _ms(lambda: snapshot.take(warehouse.state, warehouse.policies, 0, 0, 0), args.repeat)),
        ("read a snapshot", _ms(lambda: snapshot.load(taken, warehouse.instance), args.repeat)),
    ]
    print(
        f"{args.policy}, {args.instance} {args.system}: {len(whole.log)} log entries, "
        f"snapshot {len(taken.data) // 1024} KiB"
    )
    print("\n| what | ms |\n|---|---|")
    for what, ms in rows:
        print(f"| {what} | {ms:.1f} |")


if __name__ == "__main__":
    main()
