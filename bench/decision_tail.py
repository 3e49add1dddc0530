"""Where a policy's slowest decisions go: the time of each epoch's decision over a shift,
and for the slowest 1% the seconds its learned heads took per stage and the idle robots.

    python bench/decision_tail.py --instance L-15 --system hai --policy mappo
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from olsf.policies.registry import make_policy
from olsf.simulator.instances import generate
from olsf.simulator.simulation import Simulation


class Timed:
    """The policy, with the time, the heads' stage times and the idle robots of each decision."""

    def __init__(self, policy):
        self.policy, self.name, self.epochs = policy, policy.name, []

    def reset(self, instance, seed):
        self.policy.reset(instance, seed)

    def decide(self, state, deadline=None):
        started = time.perf_counter()
        decision = self.policy.decide(state, deadline)
        took = time.perf_counter() - started
        self.epochs.append((took, dict(getattr(self.policy, "last_timing", {})), len(state.idle_robots)))
        return decision


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--instance", default="L-15")
    ap.add_argument("--system", default="hai", choices=("hai", "exotec"))
    ap.add_argument("--policy", default="mappo")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    timed = Timed(make_policy(args.policy, system=args.system))
    summary = Simulation(generate(args.instance, args.system, args.seed), timed, seed=args.seed).run()
    ms = np.array([e[0] for e in timed.epochs]) * 1000
    run = f"{args.policy} {args.instance} {args.system} seed {args.seed}"
    print(f"{run}: z_final {summary['z_final']}, {len(ms)} decisions")
    print(f"decision ms: p50 {np.percentile(ms, 50):.2f}, p99 {np.percentile(ms, 99):.2f}, max {ms.max():.2f}")
    slow = np.argsort(ms)[-max(1, len(ms) // 100) :]
    stages: dict[str, float] = {}
    for i in slow:
        for stage, seconds in timed.epochs[i][1].items():
            stages[stage] = stages.get(stage, 0.0) + 1000 * seconds / len(slow)
    heads = ", ".join(f"{stage} {v:.2f}" for stage, v in stages.items()) or "none"
    idle = np.mean([timed.epochs[i][2] for i in slow])
    print(f"slowest 1% ({len(slow)}): mean {ms[slow].mean():.2f} ms; in model runs per stage (ms): {heads}")
    print(f"idle robots at those decisions: {idle:.1f} (all decisions: {np.mean([e[2] for e in timed.epochs]):.1f})")


if __name__ == "__main__":
    main()
