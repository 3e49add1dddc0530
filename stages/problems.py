"""The three static stage subproblems, extracted from an instance, and how to score them.

docs/stages.md writes the mathematics out; in short:

* **order stage**: put every order in a (station, wave) bin of at most ``slots`` orders,
  at most ``W = ceil(orders / (stations * slots))`` waves per station; minimise the tote
  visits, the distinct SKUs summed over bins, reported as tote moves (2 per visit: a
  retrieval and a return).
* **tote stage**: given the bins, choose which totes serve each bin's SKU demand, a tote's
  stock consumed across bins; minimise tote moves (2 per tote a bin uses), then robot
  travel seconds (storage to station and back) as the tie-break.
* **robot stage**: given tote tasks (a pickup and a drop-off each), the robots, their start
  points and capacity, give each robot an ordered list of stops that never holds more
  than ``capacity`` totes; minimise the makespan (the last drop-off's end).

Every method (exact or heuristic) returns a :class:`SolveResult`; ``evaluate_*`` and
``check_*`` score and validate a solution independently of the method that made it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from olsf.simulator import physics
from olsf.simulator.domain import Instance, Loc, Point
from olsf.simulator.instance_stats import mean_tote_units
from olsf.simulator.physics import handle_station_s, handle_storage_s, manhattan_m

Bin = tuple[str, int]  # (station id, wave index)


class StageInputError(ValueError):
    """A stage input that no method can solve; the message names why."""


# ------------------------------------------------------------------ results


@dataclass(frozen=True, slots=True)
class SolveResult:
    stage: str
    method: str
    status: str  # OPTIMAL, FEASIBLE, INFEASIBLE, UNKNOWN (no solution in time), HEURISTIC
    objective: float | None
    bound: float | None
    solve_s: float
    solution: Any = None
    reason: str = ""

    @property
    def value(self) -> float:
        """The objective of a result that holds a solution (every heuristic's); asking one
        without is a bug."""
        if self.objective is None:
            raise ValueError(f"{self.stage} stage, {self.method}: {self.status} holds no objective")
        return self.objective

    @property
    def gap(self) -> float | None:
        """Relative gap to the proven bound (0 when optimal), None without a bound."""
        if self.objective is None or self.bound is None:
            return None
        if self.objective == 0:
            return 0.0
        return max(0.0, (self.objective - self.bound) / abs(self.objective))

    def to_json(self) -> dict:
        return {
            "stage": self.stage,
            "method": self.method,
            "status": self.status,
            "objective": self.objective,
            "bound": self.bound,
            "gap": self.gap,
            "solve_s": round(self.solve_s, 4),
            "reason": self.reason,
            "solution": solution_json(self.solution),
        }


def solution_json(solution) -> Any:
    if solution is None:
        return None
    if isinstance(solution, dict):
        return {"|".join(map(str, k)) if isinstance(k, tuple) else k: solution_json(v) for k, v in solution.items()}
    if isinstance(solution, (list, tuple)):
        return [solution_json(v) for v in solution]
    return solution


# ------------------------------------------------------------------ order stage


@dataclass(frozen=True, slots=True)
class OrderStageInput:
    orders: tuple[tuple[str, frozenset[str]], ...]  # (order id, SKUs it needs), first in line first
    stations: tuple[tuple[str, int], ...]  # (station id, slots)
    waves: int
    lines_per_tote: float = 0.0  # mean units per tote / mean units per line: context for a head, 0 unknown

    @property
    def bins(self) -> list[Bin]:
        return [(s, w) for s, _ in self.stations for w in range(self.waves)]

    def slots(self, station: str) -> int:
        return dict(self.stations)[station]


def order_stage_input(instance: Instance) -> OrderStageInput:
    orders = sorted(instance.orders, key=lambda o: (-o.priority, o.arrival_s, o.id))
    stations = tuple((s.id, s.slots) for s in instance.layout.stations)
    per_round = sum(slots for _, slots in stations)
    waves = max(1, math.ceil(len(orders) / per_round))
    return OrderStageInput(
        tuple((o.id, frozenset(line.sku for line in o.lines)) for o in orders),
        stations,
        waves,
        lines_per_tote(mean_tote_units(instance), [line for o in orders for line in o.lines]),
    )


def lines_per_tote(tote_units: float, lines) -> float:
    """Mean units per tote over mean units per line: how many lines one tote serves (0 unknown)."""
    if not lines or not tote_units:
        return 0.0
    return round(tote_units / (sum(line.qty for line in lines) / len(lines)), 4)


def check_order(inp: OrderStageInput, assignment: dict[str, Bin]) -> None:
    bins = set(inp.bins)
    if set(assignment) != {o for o, _ in inp.orders}:
        raise StageInputError("order stage: every order must be assigned exactly once")
    load: dict[Bin, int] = {}
    for order, b in assignment.items():
        if b not in bins:
            raise StageInputError(f"order stage: order {order!r} in unknown bin {b}")
        load[b] = load.get(b, 0) + 1
        if load[b] > inp.slots(b[0]):
            raise StageInputError(f"order stage: bin {b} holds more than {inp.slots(b[0])} orders")


def evaluate_order(inp: OrderStageInput, assignment: dict[str, Bin]) -> int:
    """Tote moves: 2 x the distinct SKUs of each bin, summed."""
    skus = dict(inp.orders)
    per_bin: dict[Bin, set[str]] = {}
    for order, b in assignment.items():
        per_bin.setdefault(b, set()).update(skus[order])
    return 2 * sum(len(s) for s in per_bin.values())


# ------------------------------------------------------------------ tote stage


@dataclass(frozen=True, slots=True)
class StageTote:
    id: str
    sku: str
    qty: int
    trip_s: dict[str, float] = field(hash=False)  # station -> seconds of one round trip there and back


@dataclass(frozen=True, slots=True)
class ToteStageInput:
    bins: tuple[tuple[Bin, tuple[tuple[str, int], ...]], ...]  # (bin, ((sku, units), ...))
    totes: tuple[StageTote, ...]

    def demand(self) -> dict[tuple[Bin, str], int]:
        return {(b, sku): units for b, lines in self.bins for sku, units in lines}


def round_trip_s(instance: Instance, loc: Loc, station_point: Point) -> float:
    """Robot seconds to bring a tote from its location to a station and back, handling included."""
    return physics.round_trip_s(instance.robot_model, instance.layout, loc, station_point)


def tote_stage_input(instance: Instance, assignment: dict[str, Bin]) -> ToteStageInput:
    lines = {o.id: o.lines for o in instance.orders}
    demand: dict[Bin, dict[str, int]] = {}
    for order, b in sorted(assignment.items(), key=lambda kv: (kv[1], kv[0])):
        for line in lines[order]:
            demand.setdefault(b, {}).setdefault(line.sku, 0)
            demand[b][line.sku] += line.qty
    points = {s.id: s.point for s in instance.layout.stations}
    wanted = {sku for skus in demand.values() for sku in skus}
    totes = tuple(
        StageTote(t.id, t.sku, t.qty, {sid: round(round_trip_s(instance, t.loc, p), 3) for sid, p in points.items()})
        for t in instance.totes
        if t.sku in wanted  # totes of SKUs no bin needs play no part
    )
    bins = tuple((b, tuple(sorted(skus.items()))) for b, skus in sorted(demand.items()))
    return ToteStageInput(bins, totes)


def check_tote(inp: ToteStageInput, uses: list[tuple[Bin, str, int]]) -> None:
    """``uses``: (bin, tote, units) triples. Demand met exactly, stock never exceeded."""
    totes = {t.id: t for t in inp.totes}
    served: dict[tuple[Bin, str], int] = {}
    drawn: dict[str, int] = {}
    for b, tid, units in uses:
        tote = totes[tid]
        if units <= 0:
            raise StageInputError(f"tote stage: tote {tid!r} serves {units} units in bin {b}")
        served[(b, tote.sku)] = served.get((b, tote.sku), 0) + units
        drawn[tid] = drawn.get(tid, 0) + units
        if drawn[tid] > tote.qty:
            raise StageInputError(f"tote stage: tote {tid!r} gives {drawn[tid]} units > its {tote.qty}")
    if served != inp.demand():
        missing = {k: v for k, v in inp.demand().items() if served.get(k) != v}
        raise StageInputError(f"tote stage: demand not met exactly for {sorted(missing)[:3]}")


def evaluate_tote(inp: ToteStageInput, uses: list[tuple[Bin, str, int]]) -> tuple[int, float]:
    """(tote moves, robot round-trip seconds): 2 moves per (bin, tote) used."""
    totes = {t.id: t for t in inp.totes}
    pairs = {(b, tid) for b, tid, _ in uses}
    return 2 * len(pairs), round(sum(totes[tid].trip_s[b[0]] for b, tid in pairs), 3)


def check_stock(inp: ToteStageInput) -> None:
    stock: dict[str, int] = {}
    for t in inp.totes:
        stock[t.sku] = stock.get(t.sku, 0) + t.qty
    need: dict[str, int] = {}
    for (_, sku), units in inp.demand().items():
        need[sku] = need.get(sku, 0) + units
    for sku, units in sorted(need.items()):
        if units > stock.get(sku, 0):
            raise StageInputError(f"tote stage: SKU {sku!r} needs {units} units, its totes hold {stock.get(sku, 0)}")


# ------------------------------------------------------------------ robot stage


@dataclass(frozen=True, slots=True)
class RobotTask:
    tote: str
    pickup: Point
    pickup_s: float  # handling at the pickup
    dropoff: Point
    dropoff_s: float


@dataclass(frozen=True, slots=True)
class RobotStageInput:
    tasks: tuple[RobotTask, ...]
    robots: tuple[tuple[str, Point], ...]
    capacity: int
    v_floor_mps: float

    def travel_s(self, a: Point, b: Point) -> float:
        return manhattan_m(a, b) / self.v_floor_mps


def robot_stage_input(instance: Instance, uses: list[tuple[Bin, str, int]], wave: int = 0) -> RobotStageInput:
    """The retrievals of one wave round: every tote that a wave-``wave`` bin uses, to its station."""
    model, layout = instance.robot_model, instance.layout
    totes = {t.id: t for t in instance.totes}
    points = {s.id: s.point for s in layout.stations}
    tasks = []
    for b, tid in sorted({(b, tid) for b, tid, _ in uses if b[1] == wave}):
        tote = totes[tid]
        tasks.append(
            RobotTask(
                tid,
                layout.floor_point(tote.loc),
                handle_storage_s(model, layout, tote.loc),
                points[b[0]],
                handle_station_s(model),
            )
        )
    robots = tuple((r.id, r.point) for r in instance.robots)
    return RobotStageInput(tuple(tasks), robots, model.capacity, model.v_floor_mps)


def evaluate_robot(inp: RobotStageInput, routes: dict[str, list[tuple[str, int]]]) -> float:
    """Makespan of ``routes``: robot -> [(action, task index)], action 'P' (pickup) or 'D'.

    Raises :class:`StageInputError` when a route is infeasible (a task twice or missing,
    a drop-off before its pickup, more than ``capacity`` on board)."""
    seen: set[int] = set()
    makespan = 0.0
    starts = dict(inp.robots)
    for robot, stops in routes.items():
        pos, t, onboard = starts[robot], 0.0, set()
        for action, k in stops:
            task = inp.tasks[k]
            if action == "P":
                if k in seen:
                    raise StageInputError(f"robot stage: task {k} picked up twice")
                seen.add(k)
                onboard.add(k)
                if len(onboard) > inp.capacity:
                    raise StageInputError(
                        f"robot stage: robot {robot!r} holds {len(onboard)} > capacity {inp.capacity}"
                    )
                t += inp.travel_s(pos, task.pickup) + task.pickup_s
                pos = task.pickup
            else:
                if k not in onboard:
                    raise StageInputError(f"robot stage: robot {robot!r} drops task {k} it does not hold")
                onboard.remove(k)
                t += inp.travel_s(pos, task.dropoff) + task.dropoff_s
                pos = task.dropoff
        if onboard:
            raise StageInputError(f"robot stage: robot {robot!r} ends holding {sorted(onboard)}")
        makespan = max(makespan, t)
    if len(seen) != len(inp.tasks):
        raise StageInputError(f"robot stage: {len(inp.tasks) - len(seen)} tasks are never carried")
    return round(makespan, 3)
