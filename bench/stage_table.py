"""The small-scale table (the paper's Table 2 shape): every stage method against CP-SAT.

    python bench/stage_table.py [--instances S-1..S-9] [--per-instance 100] [--workers 2]
        [--order-limit 3] [--tote-limit 3] [--robot-limit 1] [--stages order,tote,robot]
        [--robot-circuit] [--out runs/stage_table]

For each S set, system and seed, every stage input is solved by CP-SAT (one worker,
the time limit of its stage) and by the stage heuristics. Gaps are against the exact
solver's result: its optimum where it proved one, else its best solution, and separately
against its proven bound (an upper bound on the true gap). ``--robot-circuit`` also solves
every robot input with the first robot model (``robot_stage.solve_circuit``, the same time
limit) and adds a table of the two exact models side by side: proven share, mean gap to
each one's own bound, mean time. Writes ``rows.csv`` and ``table.md``.
"""

from __future__ import annotations

import argparse
import csv
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from tqdm import tqdm

from olsf.simulator.instances import expand_names, generate
from olsf.stages import robot_stage
from olsf.stages.problems import OrderStageInput, RobotStageInput, SolveResult, ToteStageInput
from olsf.stages.solve import run_method, stage_input
from olsf.stages.spec import STATIC_STAGE_NAMES as STAGES

HEURISTICS = ("r3", "g3", "csgh")


def job(args: tuple[str, str, int, dict[str, float], tuple[str, ...], bool]) -> list[dict]:
    name, system, seed, limits, stages, robot_circuit = args
    instance = generate(name, system, seed)
    rows = []
    for stage in stages:
        inp = stage_input(instance, stage)
        exact = run_method(stage, "exact", inp, limits[stage])
        methods: tuple[str, ...] = (
            ("exact",) + HEURISTICS + (("circuit",) if stage == "robot" and robot_circuit else ())
        )
        for method in methods:
            r = _solve(stage, method, inp, exact, limits[stage])
            rows.append(
                {
                    "instance": name,
                    "system": system,
                    "seed": seed,
                    "stage": stage,
                    "method": method,
                    "status": r.status,
                    "objective": r.objective,
                    "bound": r.bound,
                    "exact_objective": exact.objective,
                    "exact_bound": exact.bound,
                    "exact_status": exact.status,
                    "solve_ms": round(1000 * r.solve_s, 3),
                }
            )
    return rows


def _solve(
    stage: str,
    method: str,
    inp: OrderStageInput | ToteStageInput | RobotStageInput,
    exact: SolveResult,
    limit_s: float,
) -> SolveResult:
    if method == "exact":
        return exact
    if method == "circuit":
        assert isinstance(inp, RobotStageInput)
        return robot_stage.solve_circuit(inp, limit_s)
    return run_method(stage, method, inp)


def gap(value: float, ref: float) -> float:
    return 0.0 if ref == 0 else 100.0 * (value - ref) / ref


def table(rows: list[dict], names: list[str], systems: list[str]) -> str:
    """Means per set and system; an instance whose exact solve returned nothing is left out
    of that stage's row (and counted in ``n`` only when it has a result)."""
    rows = [r for r in rows if r["exact_objective"] not in (None, "")]
    out = []
    for stage in [s for s in STAGES if any(r["stage"] == s for r in rows)]:
        out.append(f"### {stage} stage\n")
        head = ["Instance", "system", "n", "proven", "exact gap to bound %", "exact ms"]
        for m in HEURISTICS:
            head += [f"{m} gap %", f"{m} gap to bound %", f"{m} ms"]
        out.append("| " + " | ".join(head) + " |")
        out.append("|" + "---|" * len(head))
        for name in names:
            for system in systems:
                sel = [r for r in rows if r["instance"] == name and r["system"] == system and r["stage"] == stage]
                ex = [r for r in sel if r["method"] == "exact"]
                if not ex:
                    continue
                proven = sum(r["exact_status"] == "OPTIMAL" for r in ex) / len(ex)
                cells = [
                    name,
                    system,
                    str(len(ex)),
                    f"{100 * proven:.0f}%",
                    f"{_mean(gap(r['objective'], r['exact_bound']) for r in ex):.2f}",
                    f"{_mean(r['solve_ms'] for r in ex):.1f}",
                ]
                for m in HEURISTICS:
                    hs = [r for r in sel if r["method"] == m]
                    cells += [
                        f"{_mean(gap(r['objective'], r['exact_objective']) for r in hs):.2f}",
                        f"{_mean(gap(r['objective'], r['exact_bound']) for r in hs):.2f}",
                        f"{_mean(r['solve_ms'] for r in hs):.2f}",
                    ]
                out.append("| " + " | ".join(cells) + " |")
        out.append("")
    if any(r["method"] == "circuit" for r in rows):
        out.append(robot_models_table(rows, names, systems))
    return "\n".join(out)


def robot_models_table(rows: list[dict], names: list[str], systems: list[str]) -> str:
    """The robot stage's two exact models on the same inputs and time limit: the share
    proven optimal, the mean gap of each to its own bound, the mean time, and how much
    lower the new model's makespan is than the first model's, on average."""
    head = ["Instance", "system", "n", "proven", "gap to bound %", "ms"]
    head += ["first model proven", "first model gap to bound %", "first model ms", "makespan vs first model %"]
    out = ["### robot stage: the exact model against the first (circuit) model\n"]
    out += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name in [*names, "all"]:
        for system in systems:
            sel = [
                r for r in rows if r["stage"] == "robot" and r["system"] == system and name in (r["instance"], "all")
            ]
            new = {(r["instance"], r["seed"]): r for r in sel if r["method"] == "exact"}
            old = {(r["instance"], r["seed"]): r for r in sel if r["method"] == "circuit"}
            keys = sorted(new.keys() & old.keys())
            if not keys:
                continue
            cells = [name, system, str(len(keys))]
            for rs in ([new[k] for k in keys], [old[k] for k in keys]):
                cells += [
                    f"{100 * sum(r['status'] == 'OPTIMAL' for r in rs) / len(rs):.0f}%",
                    f"{_mean(gap(r['objective'], r['bound']) for r in rs):.2f}",
                    f"{_mean(r['solve_ms'] for r in rs):.0f}",
                ]
            cells.append(f"{_mean(gap(new[k]['objective'], old[k]['objective']) for k in keys):.2f}")
            out.append("| " + " | ".join(cells) + " |")
    out.append("")
    return "\n".join(out)


def plot(rows: list[dict], names: list[str], path: Path) -> None:
    """Mean gap to the exact result per S set, one panel per stage, one line per heuristic and system."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    stages = [s for s in STAGES if any(r["stage"] == s for r in rows)]
    fig, axes = plt.subplots(1, len(stages), figsize=(5 * len(stages), 4), squeeze=False)
    for ax, stage in zip(axes[0], stages):
        for m in HEURISTICS:
            for system, style in (("hai", "-"), ("exotec", "--")):
                ys = [
                    _mean(
                        gap(float(r["objective"]), float(r["exact_objective"]))
                        for r in rows
                        if r["stage"] == stage and r["method"] == m and r["system"] == system and r["instance"] == n
                    )
                    for n in names
                ]
                ax.plot(names, ys, style, marker="o", label=f"{m} {system}")
        ax.set_title(f"{stage} stage: gap to CP-SAT (%)")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _typed(row: dict) -> dict:
    for key in ("objective", "bound", "exact_objective", "exact_bound", "solve_ms"):
        row[key] = float(row[key]) if row.get(key) not in (None, "", "None") else None
    return row


def _mean(values) -> float:
    values = list(values)
    return sum(values) / len(values) if values else float("nan")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--instances", default="S-1..S-9")
    ap.add_argument("--systems", default="hai,exotec")
    ap.add_argument("--per-instance", type=int, default=100, help="seeds per S set and system")
    ap.add_argument("--seed-base", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--order-limit", type=float, default=3.0, help="CP-SAT seconds for the order stage")
    ap.add_argument("--tote-limit", type=float, default=3.0, help="CP-SAT seconds for the tote stage")
    ap.add_argument("--robot-limit", type=float, default=1.0, help="CP-SAT seconds for the robot stage")
    ap.add_argument("--stages", default=",".join(STAGES), help="the stages to solve, comma-separated")
    ap.add_argument(
        "--robot-circuit", action="store_true", help="also solve the robot stage by the first (circuit) model"
    )
    ap.add_argument("--out", default="runs/stage_table")
    ap.add_argument("--replot", action="store_true", help="only rewrite table.md and gaps.png from OUT/rows.csv")
    args = ap.parse_args()
    names, systems = expand_names(args.instances), args.systems.split(",")
    out = Path(args.out)
    if args.replot:
        with open(out / "rows.csv") as f:
            rows = [_typed(r) for r in csv.DictReader(f)]
        (out / "table.md").write_text(table(rows, names, systems))
        plot([r for r in rows if r["exact_objective"] is not None], names, out / "gaps.png")
        return
    limits = {"order": args.order_limit, "tote": args.tote_limit, "robot": args.robot_limit}
    stages = tuple(s for s in STAGES if s in args.stages.split(","))
    jobs = [
        (n, s, seed, limits, stages, args.robot_circuit)
        for n in names
        for s in systems
        for seed in range(args.seed_base, args.seed_base + args.per_instance)
    ]
    rows: list[dict] = []
    with ProcessPoolExecutor(args.workers) as pool:
        for part in tqdm(pool.map(job, jobs, chunksize=2), total=len(jobs), desc="instances"):
            rows += part
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "rows.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    md = table(rows, names, systems)
    (out / "table.md").write_text(md)
    plot([r for r in rows if r["exact_objective"] is not None], names, out / "gaps.png")
    print(md)


if __name__ == "__main__":
    main()
