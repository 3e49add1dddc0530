"""The benchmark harness: every (instance set, system, policy, seed), in parallel processes
or on a Ray cluster.

Writes ``results.csv`` (one row a run), ``table.md`` (means over seeds in the shape of the
paper's Tables 3-6: z_final and runtime per policy and instance, one table per system) and,
where matplotlib is installed, ``z_final.png``.
"""

from __future__ import annotations

import csv
import json
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from olsf.policies.registry import PolicyOptions, make_policy
from olsf.simulator.domain import System
from olsf.simulator.instances import generate
from olsf.simulator.metrics import paired_ratios
from olsf.simulator.profiles import member_for
from olsf.simulator.simulation import Simulation

COLUMNS = (
    "instance", "system", "policy", "seed", "z_final", "lb_z", "z_over_lb", "retrievals", "returns", "transfers",
    "makespan_s", "throughput_oph", "robot_utilisation", "station_utilisation", "epochs",
    "decision_ms_p50", "decision_ms_p99", "runtime_s", "cycle_p50_s", "cycle_p95_s",
)  # fmt: skip


@dataclass(frozen=True, slots=True)
class Job:
    instance: str
    system: System
    policy: str
    seed: int
    time_limit_s: float | None = None
    profile: str = (
        "default"  # the generator's order profile; family / holdout: a member per seed (simulator/profiles.py)
    )
    trace: str | None = None  # write the run's trace here (olsf bench --replays)


def run_job(job: Job) -> dict:
    instance = generate(job.instance, job.system, job.seed, member_for(job.profile, job.seed))
    policy = make_policy(job.policy, PolicyOptions(time_limit_s=job.time_limit_s), system=job.system)
    t0 = time.perf_counter()
    sim = Simulation(instance, policy, seed=job.seed, trace=job.trace is not None)
    summary = sim.run()
    runtime_s = round(time.perf_counter() - t0, 4)
    if job.trace is not None:
        sim.write_trace(job.trace)
    row = {**summary.as_dict(), "runtime_s": runtime_s, "policy": job.policy, "seed": job.seed}
    return {k: row[k] for k in COLUMNS}


#: the columns that hold wall-clock figures: they differ from run to run, the others never
WALL_CLOCK_COLUMNS = ("decision_ms_p50", "decision_ms_p99", "runtime_s")


def run_bench(
    jobs: list[Job], *, workers: int = 1, progress: bool = True, ray_address: str | None = None
) -> list[dict]:
    """One row per job, in the order of ``jobs``: in this process (``workers`` <= 1), in
    ``workers`` processes, or as Ray tasks (``ray_address``: a cluster's address, or
    ``local`` to start one here with ``workers`` CPUs). Each job seeds everything it draws,
    so where it runs changes none of its figures but the wall-clock ones."""
    bar = tqdm(total=len(jobs), desc="episodes", unit="run", disable=not progress)
    rows: list[dict] = []
    if ray_address is not None:
        rows = _on_ray(jobs, workers, ray_address, bar)
    elif workers <= 1:
        for job in jobs:
            rows.append(run_job(job))
            bar.update()
    else:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            for row in pool.map(run_job, jobs, chunksize=1):
                rows.append(row)
                bar.update()
    bar.close()
    return rows


def _on_ray(jobs: list[Job], workers: int, address: str, bar) -> list[dict]:
    """The jobs as Ray tasks, connected as ``olsf train --ray-address`` connects; the bar
    moves as tasks finish, the rows come back in job order."""
    import ray

    ray.init(
        address=None if address == "local" else address,
        num_cpus=max(workers, 1) if address == "local" else None,
        include_dashboard=False,
        log_to_driver=False,
    )
    try:
        task = ray.remote(run_job)
        pending = [task.remote(job) for job in jobs]
        order = {ref: i for i, ref in enumerate(pending)}
        rows: dict[int, dict] = {}  # job index -> its row, in the order they finish
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                rows[order[ref]] = ray.get(ref)
                bar.update()
        return [rows[i] for i in range(len(jobs))]
    finally:
        ray.shutdown()


def means(rows: list[dict]) -> dict[tuple[str, str, str], dict[str, float]]:
    groups: dict[tuple[str, str, str], list[dict]] = {}
    for row in rows:
        groups.setdefault((row["system"], row["instance"], row["policy"]), []).append(row)
    return {
        key: {
            "z_final": sum(r["z_final"] for r in rs) / len(rs),
            "lb_z": sum(r["lb_z"] for r in rs) / len(rs),
            "runtime_s": sum(r["runtime_s"] for r in rs) / len(rs),
            "makespan_s": sum(r["makespan_s"] for r in rs) / len(rs),
            "runs": len(rs),
        }
        for key, rs in groups.items()
    }


def markdown_table(
    rows: list[dict], instances: list[str], systems: list[str], policies: list[str], replays: dict | None = None
) -> str:
    replays = replays or {}
    m = means(rows)
    seeds = sorted({r["seed"] for r in rows})
    out = []
    for system in systems:
        out.append(
            f"### {system}: tote moves (z_final) and runtime (s),"
            f" mean over {len(seeds)} seed{'s' if len(seeds) > 1 else ''}\n"
        )
        head = ["Instance", "lb_z"] + [f"z {p}" for p in policies] + [f"s {p}" for p in policies]
        if replays:
            head.append(f"replay (seed {seeds[0]})")
        out.append("| " + " | ".join(head) + " |")
        out.append("|" + "---|" * len(head))
        for name in instances:
            cells = [m.get((system, name, p)) for p in policies]
            if not any(cells):
                continue
            lb = next(c["lb_z"] for c in cells if c)
            z = [f"{c['z_final']:.1f}" if c else "" for c in cells]
            best = min(c["z_final"] for c in cells if c)
            z = [f"**{v}**" if c and c["z_final"] == best else v for v, c in zip(z, cells)]
            rt = [f"{c['runtime_s']:.2f}" if c else "" for c in cells]
            links = [f"[{p}]({replays[system, name, p]})" for p in policies if (system, name, p) in replays]
            out.append("| " + " | ".join([name, f"{lb:.1f}"] + z + rt + ([" ".join(links)] if replays else [])) + " |")
        out.append("")
    return "\n".join(out)


def comparison_table(rows: list[dict], systems: list[str], policies: list[str], reference: str) -> str:
    out = [
        f"### Tote moves against {reference}, paired by instance and seed\n",
        "ratio < 1: fewer moves than the reference; the interval is the 95% t-interval of the mean per-run ratio.\n",
        "| system | policy | runs | total z ratio | mean ratio [95% CI] | wins / ties / losses |",
        "|---|---|---|---|---|---|",
    ]
    for system in systems:
        for policy in policies:
            if policy == reference or (c := paired_ratios(rows, system, policy, reference)) is None:
                continue
            low, high = c["ci95"]
            interval = f"[{low:.4f}, {high:.4f}]" if c["runs"] > 1 else "(one run: no interval)"
            out.append(
                f"| {system} | {policy} | {c['runs']} | {c['total_ratio']:.4f} | {c['mean_ratio']:.4f} "
                f"{interval} | {c['wins']} / {c['ties']} / {c['losses']} |"
            )
    return "\n".join(out) + "\n"


def trace_path(out: Path, system: str, instance: str, policy: str) -> Path:
    return out / "traces" / f"{system}-{instance}-{policy}.jsonl"


def write_replays(out: Path, instances, systems, policies, reference: str | None) -> dict:
    """Per (system, set, policy) of the traced seed: a replay page beside the reference's
    run (or alone, for the reference); returns the links, relative to ``out``."""
    from olsf.viewer.replay import write_replay

    links = {}
    (out / "replays").mkdir(exist_ok=True)
    for system in systems:
        for name in instances:
            for policy in policies:
                mine = trace_path(out, system, name, policy)
                if not mine.is_file():
                    continue
                other = trace_path(out, system, name, reference) if reference and reference != policy else None
                pair = [other, mine] if other is not None and other.is_file() else [mine]
                page = Path("replays") / f"{system}-{name}-{policy}.html"
                write_replay(pair, out / page)
                links[system, name, policy] = page.as_posix()
    return links


def write_outputs(
    rows: list[dict], out: Path, instances, systems, policies, command: str, reference: str | None = None
) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "results.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=COLUMNS)
        writer.writeheader()
        writer.writerows(sorted(rows, key=lambda r: (r["system"], r["instance"], r["policy"], r["seed"])))
    replays = write_replays(out, instances, systems, policies, reference) if (out / "traces").is_dir() else {}
    table = markdown_table(rows, instances, systems, policies, replays)
    if reference is not None and len(policies) > 1:
        table += "\n" + comparison_table(rows, systems, policies, reference)
    (out / "table.md").write_text(f"Command: `{command}`\n\n{table}")
    (out / "meta.json").write_text(json.dumps({"command": command, "runs": len(rows)}, indent=2) + "\n")
    _plot(rows, out / "z_final.png", instances, systems, policies)
    return out / "table.md"


def _plot(rows, path: Path, instances, systems, policies) -> None:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return
    m = means(rows)
    fig, axes = plt.subplots(1, len(systems), figsize=(6 * len(systems), 4), squeeze=False)
    for ax, system in zip(axes[0], systems):
        names = [n for n in instances if any((system, n, p) in m for p in policies)]
        for policy in policies:
            ax.plot(
                names,
                [m[(system, n, policy)]["z_final"] if (system, n, policy) in m else float("nan") for n in names],
                marker="o",
                label=policy,
            )
        ax.plot(names, [m[(system, n, policies[0])]["lb_z"] for n in names], "k--", label="lb_z")
        ax.set_title(f"{system}: tote moves (z_final)")
        ax.tick_params(axis="x", rotation=60)
        ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
