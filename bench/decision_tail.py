"""Where a policy's slowest decisions go: the time of each epoch's decision over a shift,
and for the slowest 1% the seconds its learned heads took per stage and the idle robots.
With ``--seeds N``, shifts of seeds ``--seed`` .. ``--seed`` + N - 1, each reported, then
their decisions pooled.

    python bench/decision_tail.py --instance L-15 --system hai --policy mappo [--seeds 5]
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
    ap.add_argument("--seeds", type=int, default=1, help="shifts, from --seed on (default 1)")
    args = ap.parse_args()
    if args.seeds < 1:
        ap.error("--seeds must be at least 1")
    timed, pooled = Timed(make_policy(args.policy, system=args.system)), []
    for seed in range(args.seed, args.seed + args.seeds):
        timed.epochs = []
        summary = Simulation(generate(args.instance, args.system, seed), timed, seed=seed).run()
        report(f"{args.policy} {args.instance} {args.system} seed {seed}: z_final {summary.z_final}", timed.epochs)
        pooled += timed.epochs
    if args.seeds > 1:
        report(f"{args.policy} {args.instance} {args.system} seeds {args.seed}..{seed} pooled", pooled)


def report(run: str, epochs: list) -> None:
    ms = np.array([e[0] for e in epochs]) * 1000
    print(f"{run}, {len(ms)} decisions")
    print(f"  decision ms: p50 {np.percentile(ms, 50):.2f}, p99 {np.percentile(ms, 99):.2f}, max {ms.max():.2f}")
    slow = np.argsort(ms)[-max(1, len(ms) // 100) :]
    stages: dict[str, float] = {}
    for i in slow:
        for stage, seconds in epochs[i][1].items():
            stages[stage] = stages.get(stage, 0.0) + 1000 * seconds / len(slow)
    heads = ", ".join(f"{stage} {v:.2f}" for stage, v in stages.items()) or "none"
    idle = np.mean([epochs[i][2] for i in slow])
    print(f"  slowest 1% ({len(slow)}): mean {ms[slow].mean():.2f} ms; in model runs per stage (ms): {heads}")
    print(f"  idle robots at those decisions: {idle:.1f} (all decisions: {np.mean([e[2] for e in epochs]):.1f})")


if __name__ == "__main__":
    main()
