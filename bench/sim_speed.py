"""Simulator speed, and where the time goes: one shift per system and order profile.

    python bench/sim_speed.py [--instance L-15] [--policy csgh] [--systems hai,exotec]
        [--profiles default,paper] [--repeat 1] [--plain] [--flame DIR]

Per (system, profile): wall and CPU seconds of the shift, decision epochs, the mean
decision time, and the shift's seconds per stage: ``order``, ``tote`` (the pipeline's
candidate building and the tote chooser: everything in the decision the three others do
not take), ``hold``, ``robot`` (the choosers, timed by composed wrappers), ``feasibility``
(the check of every decision) and ``simulator core`` (events, transitions, applying
decisions). The shift runs in the simulator's external mode, which makes the same
decisions as ``Simulation.run`` (the z_final column says so). A policy that is not an
epoch pipeline shows its decisions whole under ``tote``. The clocks cost a call per
chooser use; ``--plain`` times ``Simulation.run`` as ``olsf simulate`` runs it instead.

``--flame DIR``: each shift once more under py-spy (the ``test`` extra pins it), sampled
into ``DIR/<system>-<profile>.collapsed`` (the stacks under ``Simulation.run``), the
collapsed-stack text that flamegraph.pl, speedscope and inferno read; the top functions by
own time are printed beside.
"""

from __future__ import annotations

import argparse
import platform
import shutil
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

from olsf.policies.pipeline import EpochPipeline
from olsf.policies.registry import make_policy
from olsf.simulator.feasibility import check
from olsf.simulator.instances import generate
from olsf.simulator.simulation import Simulation
from olsf.simulator.summary import Summary
from olsf.stages.spec import STAGE_NAMES

STAGES = (*STAGE_NAMES, "feasibility", "simulator core")
_CHOOSER_CALLS = {"order": "open_orders", "tote": "pick", "hold": "hold", "robot": "assign"}


class Timed:
    """A stage chooser, composed: its stage method timed into ``clock``, all else forwarded."""

    def __init__(self, inner, stage: str, clock: Counter):
        self.inner, self.stage_name, self.clock = inner, stage, clock
        self.method = _CHOOSER_CALLS[stage]

    def __getattr__(self, name):
        attr = getattr(self.inner, name)
        if name != self.method:
            return attr

        def timed(*args):
            t0 = time.perf_counter()
            try:
                return attr(*args)
            finally:
                self.clock[self.stage_name] += time.perf_counter() - t0

        setattr(self, name, timed)  # found directly from now on: the wrapper costs one call
        return timed


def episode(name: str, system: str, profile: str, policy_name: str, seed: int, plain: bool = False) -> dict:
    instance = generate(name, system, seed, profile)
    policy = make_policy(policy_name, system=system)
    if plain:  # Simulation.run as olsf simulate runs it: no stage clocks
        sim = Simulation(instance, policy, seed=seed)
        wall0, cpu0 = time.perf_counter(), time.process_time()
        summary = sim.run()
        return _figures(time.perf_counter() - wall0, time.process_time() - cpu0, summary, None)
    clock: Counter = Counter()
    if isinstance(policy, EpochPipeline):  # the tote chooser's own time stays in "tote"
        policy.order = Timed(policy.order, "order", clock)
        policy.hold = Timed(policy.hold, "hold", clock)
        policy.robot = Timed(policy.robot, "robot", clock)
    sim = Simulation(instance, None, seed=seed)
    policy.reset(instance, seed)
    decide_s = 0.0
    wall0, cpu0 = time.perf_counter(), time.process_time()
    while sim.next_epoch():
        t0 = time.perf_counter()
        decision = policy.decide(sim.state)
        t1 = time.perf_counter()
        sim.recorder.decided(t1 - t0)
        decide_s += t1 - t0
        if not decision.empty:
            check(sim.state, decision)
            t2 = time.perf_counter()
            clock["feasibility"] += t2 - t1
            sim.apply(decision)
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    summary = sim.summary()
    clock["tote"] = decide_s - clock["order"] - clock["hold"] - clock["robot"]
    clock["simulator core"] = wall - decide_s - clock["feasibility"]
    return _figures(wall, cpu, summary, {stage: clock[stage] for stage in STAGES})


def _figures(wall: float, cpu: float, summary: Summary, stages: dict | None) -> dict:
    return {
        "wall_s": wall,
        "cpu_s": cpu,
        "epochs": summary.epochs,
        "decision_ms_mean": summary.decision_ms_mean,
        "z_final": summary.z_final,
        "stages": stages,
    }


CHILD = """
import sys
from olsf.policies.registry import make_policy
from olsf.simulator.instances import generate
from olsf.simulator.simulation import Simulation
name, system, profile, policy, seed = sys.argv[1:6]
Simulation(generate(name, system, int(seed), profile), make_policy(policy, system=system), seed=int(seed)).run()
"""


def flame(out: Path, name: str, system: str, profile: str, policy: str, seed: int) -> Path:
    """One shift sampled by py-spy into collapsed stacks (``out``/<system>-<profile>.collapsed)."""
    spy = shutil.which("py-spy") or str(Path(sys.executable).with_name("py-spy"))
    path = out / f"{system}-{profile}.collapsed"
    command = [spy, "record", "--format", "raw", "--rate", "250", "--nonblocking", "--output", str(path), "--"]
    command += [sys.executable, "-c", CHILD, name, system, profile, policy, str(seed)]
    subprocess.run(command, check=True, capture_output=True)
    shift = []  # the shift's stacks from Simulation.run down (imports and generation left out)
    for line in path.read_text().splitlines():
        frames = line.split(";")
        start = next((i for i, f in enumerate(frames) if f.startswith("Simulation.run ")), None)
        if start is not None:
            shift.append(";".join(frames[start:]))
    path.write_text("\n".join(shift) + "\n")
    return path


def top_own_time(path: Path, n: int = 12) -> list[tuple[str, float]]:
    """The functions most often on top of a collapsed-stack file, with their share of samples."""
    own: Counter = Counter()
    for line in path.read_text().splitlines():
        stack, _, count = line.rpartition(" ")
        own[stack.rsplit(";", 1)[-1].split(" (")[0]] += int(count)
    total = sum(own.values()) or 1
    return [(frame, count / total) for frame, count in own.most_common(n)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--instance", default="L-15")
    ap.add_argument("--policy", default="csgh")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--systems", default="hai,exotec")
    ap.add_argument("--profiles", default="default,paper", help="order profiles (simulator/instances.py)")
    ap.add_argument("--repeat", type=int, default=1, help="shifts per row; the one of median wall time is shown")
    ap.add_argument("--plain", action="store_true", help="Simulation.run without the stage clocks (no stage columns)")
    ap.add_argument("--flame", type=Path, metavar="DIR", help="also sample each shift with py-spy into DIR")
    args = ap.parse_args()
    systems, profiles = args.systems.split(","), args.profiles.split(",")
    print(
        f"# {args.instance} under {args.policy}, seed {args.seed}, median of {args.repeat};"
        f" python {platform.python_version()}; stage columns: seconds of the shift"
    )
    print("| system | profile | wall s | cpu s | epochs | decision ms mean | z_final | " + " | ".join(STAGES) + " |")
    print("|---|---|---|---|---|---|---|" + "---|" * len(STAGES))
    for system in systems:
        for profile in profiles:
            runs = [
                episode(args.instance, system, profile, args.policy, args.seed, args.plain) for _ in range(args.repeat)
            ]
            r = sorted(runs, key=lambda run: run["wall_s"])[len(runs) // 2]
            assert len({run["z_final"] for run in runs}) == 1
            stages = " | ".join("-" if r["stages"] is None else f"{r['stages'][s]:.2f}" for s in STAGES)
            print(
                f"| {system} | {profile} | {r['wall_s']:.2f} | {r['cpu_s']:.2f} | {r['epochs']}"
                f" | {r['decision_ms_mean']:.3f} | {r['z_final']} | {stages} |",
                flush=True,
            )
    if args.flame is not None:
        args.flame.mkdir(parents=True, exist_ok=True)
        for system in systems:
            for profile in profiles:
                path = flame(args.flame, args.instance, system, profile, args.policy, args.seed)
                print(f"\n## {path}: top functions by own time")
                for frame, share in top_own_time(path):
                    print(f"- {share:6.1%} {frame}")


if __name__ == "__main__":
    main()
