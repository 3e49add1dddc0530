"""Expert trajectories: exact stage solutions turned into construction sequences.

BQ-NCO learns a policy that builds a solution one action at a time on the *remaining*
subproblem (tail recursion). Each record stores the stage input and the expert's action
sequence; the state before step ``i`` is the input with actions ``0..i-1`` applied, so a
trainer replays it and needs no stored states. Where several actions are equally optimal
at a step (any order still missing from the bin being filled, any tote the solution still
uses for the demand at hand), the step keeps them all as a set.

* order: bins are filled one at a time in canonical order; an action is an order id for
  the current bin or ``"CLOSE"`` (move to the next bin).
* tote: demands ``(bin, SKU)`` in wave, station, SKU order; an action is ``[tote, units]``;
  the next demand starts when the current one is met.
* robot: robots in id order, each route stop by stop; an action is ``["P"|"D", task]`` or
  ``"END"`` (the next robot starts).

Layout: ``DIR/<system>/<stage>/{train,val}.jsonl.gz`` and ``DIR/<system>/manifest.json``
(seeds, statuses and counts). Training and validation seeds are disjoint ranges.
"""

from __future__ import annotations

import contextlib
import gzip
import json
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, replace
from pathlib import Path

from tqdm import tqdm

from olsf.simulator.domain import System
from olsf.simulator.instances import generate
from olsf.simulator.profiles import member_for
from olsf.simulator.seeds import TRAINING, VALIDATION
from olsf.stages.problems import (
    OrderStageInput,
    RobotStageInput,
    RobotTask,
    StageTote,
    ToteStageInput,
    order_stage_input,
)
from olsf.stages.solve import run_method, stage_input
from olsf.stages.spec import STATIC_STAGE_NAMES

CLOSE, END = "CLOSE", "END"


def input_json(inp) -> dict:
    if isinstance(inp, OrderStageInput):
        return {
            "orders": [[o, sorted(k)] for o, k in inp.orders],
            "stations": [list(s) for s in inp.stations],
            "waves": inp.waves,
            "lines_per_tote": inp.lines_per_tote,
        }
    if isinstance(inp, ToteStageInput):
        return {
            "bins": [[list(b), [list(line) for line in lines]] for b, lines in inp.bins],
            "totes": [asdict(t) for t in inp.totes],
        }
    if isinstance(inp, RobotStageInput):
        return {
            "tasks": [asdict(t) for t in inp.tasks],
            "robots": [[r, list(p)] for r, p in inp.robots],
            "capacity": inp.capacity,
            "v_floor_mps": inp.v_floor_mps,
        }
    raise TypeError(type(inp))


def input_from_json(stage: str, data: dict):
    """The inverse of :func:`input_json`: a record's stage input as the solvers take it."""
    if stage == "order":
        orders = tuple((o, frozenset(k)) for o, k in data["orders"])
        stations = tuple((s, n) for s, n in data["stations"])
        return OrderStageInput(orders, stations, data["waves"], data.get("lines_per_tote", 0.0))
    if stage == "tote":
        bins = tuple(((b[0], b[1]), tuple((sku, units) for sku, units in lines)) for b, lines in data["bins"])
        return ToteStageInput(bins, tuple(StageTote(t["id"], t["sku"], t["qty"], t["trip_s"]) for t in data["totes"]))
    if stage == "robot":
        tasks = tuple(
            RobotTask(t["tote"], tuple(t["pickup"]), t["pickup_s"], tuple(t["dropoff"]), t["dropoff_s"])
            for t in data["tasks"]
        )
        return RobotStageInput(
            tasks, tuple((r, tuple(p)) for r, p in data["robots"]), data["capacity"], data["v_floor_mps"]
        )
    raise ValueError(f"unknown stage {stage!r}")


def record_input(stage: str, record: dict):
    """A record's stage input; an order record made before olsf-features/3 (no
    ``lines_per_tote``) gets it from its instance, regenerated from the record's set, seed and profile."""
    inp = input_from_json(stage, record["input"])
    if stage == "order" and "lines_per_tote" not in record["input"]:
        instance = generate(record["instance"], record["system"], record["seed"], record.get("profile", "default"))
        inp = replace(inp, lines_per_tote=order_stage_input(instance).lines_per_tote)
    return inp


def order_steps(inp: OrderStageInput, assignment: dict) -> list:
    members: dict = {}
    for oid, _ in inp.orders:  # in line order, so bins come out in canonical order
        members.setdefault(tuple(assignment[oid]), []).append(oid)
    steps = []
    for orders in members.values():
        left = list(orders)
        while left:
            steps.append([left[0], list(left)])  # any order still missing from this bin is optimal
            left.pop(0)
        steps.append([CLOSE, [CLOSE]])
    return steps[:-1]  # the last bin closes itself


def tote_steps(inp: ToteStageInput, uses: list) -> list:
    sku_of = {t.id: t.sku for t in inp.totes}
    per_demand: dict = {}
    for b, tid, units in uses:
        per_demand.setdefault((tuple(b), sku_of[tid]), []).append([tid, units])
    steps = []
    for b, lines in inp.bins:
        for sku, _ in lines:
            left = sorted(per_demand[(tuple(b), sku)])
            while left:
                steps.append([left[0], [list(x) for x in left]])
                left.pop(0)
    return steps


def robot_steps(inp: RobotStageInput, routes: dict) -> list:
    steps: list[list] = []
    for rid, _ in inp.robots:
        for action, k in routes.get(rid, []):
            steps.append([[action, k], [[action, k]]])
        steps.append([END, [END]])
    return steps


STEPS = {
    "order": lambda inp, r: order_steps(inp, r.solution),
    "tote": lambda inp, r: tote_steps(inp, r.solution["uses"]),
    "robot": lambda inp, r: robot_steps(inp, r.solution),
}


def expert_job(job: tuple[str, System, int, str, float, str, tuple[str, ...]]) -> list[dict]:
    name, system, seed, split, time_limit_s, profile, stages = job
    instance = generate(name, system, seed, member_for(profile, seed))
    return expert_records(instance, stages, time_limit_s, profile=member_for(profile, seed), split=split)


def expert_records(instance, stages: tuple[str, ...], time_limit_s: float, **meta) -> list[dict]:
    """One record per stage of ``stages`` that the exact solver solved on ``instance``;
    ``meta`` (profile, split) goes into each record."""
    records = []
    for stage in stages:
        inp = stage_input(instance, stage)
        result = run_method(stage, "exact", inp, time_limit_s)
        if result.objective is None:
            continue
        records.append(
            {
                "instance": instance.name,
                "system": instance.system,
                "seed": instance.seed,
                **meta,
                "stage": stage,
                "status": result.status,
                "objective": result.objective,
                "bound": result.bound,
                "solve_s": round(result.solve_s, 4),
                "input": input_json(inp),
                "steps": STEPS[stage](inp, result),
            }
        )
    return records


def generate_experts(
    names: list[str],
    system: System,
    per_instance: int,
    val_per_instance: int,
    out: Path,
    *,
    workers: int = 1,
    time_limit_s: float = 2.0,
    progress: bool = True,
    profile: str = "default",
    stages: tuple[str, ...] = STATIC_STAGE_NAMES,
) -> dict:
    """Solve every stage of ``stages`` exactly on ``per_instance`` training and
    ``val_per_instance`` validation instances of each set (disjoint seed ranges), drawn on
    ``profile`` (``family``: one member of the profile family per seed)."""
    jobs = [
        (n, system, seed, "train", time_limit_s, profile, stages) for n in names for seed in TRAINING.take(per_instance)
    ]
    jobs += [
        (n, system, seed, "val", time_limit_s, profile, stages)
        for n in names
        for seed in VALIDATION.take(val_per_instance)
    ]
    root = out / system
    files = {}
    with contextlib.ExitStack() as stack:
        for stage in stages:
            (root / stage).mkdir(parents=True, exist_ok=True)
            for split in ("train", "val"):
                files[stage, split] = stack.enter_context(gzip.open(root / stage / f"{split}.jsonl.gz", "wt"))
        counts: dict = {}
        started = time.perf_counter()
        with ProcessPoolExecutor(workers) as pool:
            for records in tqdm(
                pool.map(expert_job, jobs, chunksize=2), total=len(jobs), desc=f"experts {system}", disable=not progress
            ):
                for rec in records:
                    files[rec["stage"], rec["split"]].write(json.dumps(rec, separators=(",", ":")) + "\n")
                    c = counts.setdefault(rec["stage"], {}).setdefault(
                        rec["split"], {"instances": 0, "steps": 0, "status": {}}
                    )
                    c["instances"] += 1
                    c["steps"] += len(rec["steps"])
                    c["status"][rec["status"]] = c["status"].get(rec["status"], 0) + 1
    manifest = {
        "format": "olsf-expert/1",
        "system": system,
        "instance_sets": names,
        "profile": profile if profile not in ("family", "holdout") else f"{profile}:SEED (one member per seed)",
        "stages": list(stages),
        "train_seeds": [TRAINING.start, TRAINING.start + per_instance - 1] if per_instance else [],
        "val_seeds": [VALIDATION.start, VALIDATION.start + val_per_instance - 1] if val_per_instance else [],
        "time_limit_s": time_limit_s,
        "solver": "OR-Tools CP-SAT, 1 worker",
        "counts": counts,
        "wall_s": round(time.perf_counter() - started, 1),
    }
    (root / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")
    return manifest


def read_records(path: str | Path):
    with gzip.open(path, "rt") as fh:
        for line in fh:
            yield json.loads(line)
