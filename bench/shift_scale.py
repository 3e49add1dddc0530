"""Wall time and memory of a whole shift with C-SGH against the number of orders.

Each size runs in a fresh process (so its peak memory is its own): L-5, L-15, L-15x4 (L-15
with everything four times) and XL (20,000 orders, 300 robots, 40 stations, 60,000 totes).
Prints generation and simulation seconds, decision epochs, peak RSS, and the slope of
simulation time against orders on a log-log scale (least squares over the sizes).
``--max-minutes`` stops a shift that runs longer and reports how far it got (simulated
time, orders done); such a row is left out of the slope. ``--repeat N`` runs each size N
times (each in a fresh process) and shows the run of median simulate time, with the range.

    python bench/shift_scale.py --sizes L-5,L-15,L-15x4,XL --system hai --max-minutes 10 [--repeat 3]
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys

CHILD = r"""
import json, resource, sys, time
from olsf.policies.registry import make_policy
from olsf.simulator.instances import generate
from olsf.simulator.simulation import Simulation
name, system, cap_s = sys.argv[1], sys.argv[2], float(sys.argv[3])
t = time.perf_counter(); inst = generate(name, system, 0); gen = time.perf_counter() - t
csgh = make_policy("csgh")

class OutOfTime(Exception):
    pass

class Capped:
    name = "csgh"
    def reset(self, instance, seed):
        csgh.reset(instance, seed)
    def decide(self, state, deadline=None):
        if time.perf_counter() - t0 > cap_s:
            self.state = state
            raise OutOfTime
        return csgh.decide(state, deadline)

policy = Capped()
sim = Simulation(inst, policy, seed=0)
t0 = time.perf_counter()
try:
    s = sim.run(progress=True)
    row = {"epochs": s.epochs, "z_final": s.z_final, "orders_done": s.orders_done, "finished": True}
except OutOfTime:
    st = policy.state
    row = {"epochs": None, "z_final": None, "orders_done": st.orders_done, "finished": False, "sim_s": st.now}
run = time.perf_counter() - t0
print(json.dumps({"orders": len(inst.orders), "generate_s": gen, "run_s": run, **row,
    "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default="L-5,L-15,L-15x4,XL")
    ap.add_argument("--system", default="hai", choices=("hai", "exotec"))
    ap.add_argument("--max-minutes", type=float, default=60.0, help="stop a shift after this long (default 60)")
    ap.add_argument("--repeat", type=int, default=1, help="runs per size; the median one is shown (default 1)")
    args = ap.parse_args()
    if args.repeat < 1:
        ap.error("--repeat must be at least 1")
    print("| size | orders | generate s | simulate s | epochs | orders done | z_final | peak memory MB |")
    print("|---|---|---|---|---|---|---|---|")
    points = []
    for name in args.sizes.split(","):
        runs = sorted(
            (shift(name, args.system, args.max_minutes) for _ in range(args.repeat)), key=lambda r: r["run_s"]
        )
        r = runs[len(runs) // 2]  # the median run (the upper one of an even count)
        if r["finished"]:
            points.append((r["orders"], r["run_s"]))
            run = f"{r['run_s']:.1f}"
            if len(runs) > 1:
                run += f" ({runs[0]['run_s']:.1f}-{runs[-1]['run_s']:.1f})"
        else:
            run = f"stopped at {r['run_s']:.0f} (simulated {r['sim_s']:.0f} s of the shift)"
        print(
            f"| {name} | {r['orders']} | {r['generate_s']:.1f} | {run} | {r['epochs'] or '-'} | "
            f"{r['orders_done']} | {r['z_final'] or '-'} | {r['peak_mb']:.0f} |",
            flush=True,
        )
    if len(points) > 1:
        xs = [math.log(o) for o, _ in points]
        ys = [math.log(t) for _, t in points]
        mx, my = sum(xs) / len(xs), sum(ys) / len(ys)
        slope = sum((x - mx) * (y - my) for x, y in zip(xs, ys)) / sum((x - mx) ** 2 for x in xs)
        print(f"\nslope of simulate time against orders (log-log): {slope:.2f} (goal <= 1.1)")


def shift(name: str, system: str, max_minutes: float) -> dict:
    """One shift of ``name`` in a fresh process: its row."""
    out = subprocess.run(
        [sys.executable, "-c", CHILD, name, system, str(60 * max_minutes)], stdout=subprocess.PIPE, text=True
    )
    if out.returncode != 0:
        raise SystemExit(f"{name}: the run failed ({out.returncode})")
    return json.loads(out.stdout.strip().splitlines()[-1])


if __name__ == "__main__":
    main()
