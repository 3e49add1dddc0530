"""Wall time and memory of a whole shift with C-SGH against the number of orders.

Each size runs in a fresh process (so its peak memory is its own): L-5, L-15, L-15x4 (L-15
with everything four times) and XL (20,000 orders, 300 robots, 40 stations, 60,000 totes).
Prints generation and simulation seconds, decision epochs, peak RSS, and the slope of
simulation time against orders on a log-log scale (least squares over the sizes).

    python bench/shift_scale.py --sizes L-5,L-15,L-15x4,XL --system hai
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
name, system = sys.argv[1], sys.argv[2]
t = time.perf_counter(); inst = generate(name, system, 0); gen = time.perf_counter() - t
sim = Simulation(inst, make_policy("csgh"), seed=0)
t = time.perf_counter(); s = sim.run(progress=True); run = time.perf_counter() - t
print(json.dumps({"orders": len(inst.orders), "generate_s": gen, "run_s": run, "epochs": s["epochs"],
    "z_final": s["z_final"], "orders_done": s["orders_done"],
    "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default="L-5,L-15,L-15x4,XL")
    ap.add_argument("--system", default="hai", choices=("hai", "exotec"))
    args = ap.parse_args()
    print("| size | orders | generate s | simulate s | epochs | orders done | z_final | peak memory MB |")
    print("|---|---|---|---|---|---|---|---|")
    points = []
    for name in args.sizes.split(","):
        out = subprocess.run(
            [sys.executable, "-c", CHILD, name, args.system], capture_output=False, stdout=subprocess.PIPE, text=True
        )
        if out.returncode != 0:
            raise SystemExit(f"{name}: the run failed ({out.returncode})")
        r = json.loads(out.stdout.strip().splitlines()[-1])
        points.append((r["orders"], r["run_s"]))
        print(
            f"| {name} | {r['orders']} | {r['generate_s']:.1f} | {r['run_s']:.1f} | {r['epochs']} | "
            f"{r['orders_done']} | {r['z_final']} | {r['peak_mb']:.0f} |",
            flush=True,
        )
    if len(points) > 1:
        xs = [math.log(o) for o, _ in points]
        ys = [math.log(t) for _, t in points]
        mx, my = sum(xs) / len(xs), sum(ys) / len(ys)
        slope = sum((x - mx) * (y - my) for x, y in zip(xs, ys)) / sum((x - mx) ** 2 for x in xs)
        print(f"\nslope of simulate time against orders (log-log): {slope:.2f} (goal <= 1.2)")


if __name__ == "__main__":
    main()
