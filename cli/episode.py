"""One episode, from an instance set name or an instance file to a summary."""

from __future__ import annotations

from pathlib import Path

from olsf.policies.registry import PolicyOptions, make_policy
from olsf.simulator import instance_io, instances
from olsf.simulator.domain import Instance, System
from olsf.simulator.simulation import Simulation
from olsf.simulator.summary import Summary


def load_instance(spec: str, *, system: System | None = None, seed: int = 0, profile: str = "default") -> Instance:
    """``spec`` is a set name (``L-3``; generated for ``system`` and ``seed`` on the order
    ``profile``) or a JSON path."""
    if spec in instances.SIZES:
        return instances.generate(spec, system or "hai", seed, profile)
    path = Path(spec)
    if not path.exists():
        raise instance_io.InstanceError(
            "INSTANCE", f"{spec!r} is neither an instance set ({instances.KNOWN}) nor a file"
        )
    instance = instance_io.read(path)
    if system is not None and system != instance.system:
        raise instance_io.InstanceError(
            "system", f"the file is a {instance.system!r} instance, --system asked for {system!r}"
        )
    return instance


def simulate(
    instance: Instance,
    policy_name: str,
    *,
    seed: int = 0,
    trace_path: str | Path | None = None,
    time_limit_s: float | None = None,
    progress: bool = False,
    channel: str | None = None,
) -> Summary:
    sim = Simulation(
        instance,
        make_policy(policy_name, PolicyOptions(time_limit_s=time_limit_s, channel=channel), system=instance.system),
        seed=seed,
        trace=trace_path is not None,
    )
    summary = sim.run(progress=progress)
    if trace_path is not None:
        sim.write_trace(trace_path)
    return summary
