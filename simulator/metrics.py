"""The figures of docs/problem.md section 4, and the lower bound ``lb_z``."""

from __future__ import annotations

from collections import defaultdict
from typing import TypedDict

import numpy as np

from olsf.simulator.domain import Instance
from olsf.simulator.recorder import Recorder
from olsf.simulator.state import WarehouseState
from olsf.simulator.summary import Summary


def lb_z(instance: Instance) -> int:
    """2 x, summed over SKUs, the fewest totes whose qty covers the SKU's total demand."""
    demand: dict[str, int] = defaultdict(int)
    for order in instance.orders:
        for line in order.lines:
            demand[line.sku] += line.qty
    stock: dict[str, list[int]] = defaultdict(list)
    for tote in instance.totes:
        stock[tote.sku].append(tote.qty)
    total = 0
    for sku, units in demand.items():
        covered = 0
        for qty in sorted(stock[sku], reverse=True):
            if covered >= units:
                break
            covered += qty
            total += 1
    return 2 * total


def summarize(state: WarehouseState, recorder: Recorder, inst: Instance) -> Summary:
    """The episode's figures (``inst``: the whole instance, every order in it)."""
    j = recorder.journeys
    z = j["retrieval"] + j["return"] + j["transfer"]
    lb = lb_z(inst)
    done = [(o.done_s, o.order.arrival_s) for o in state.orders.values() if o.done_s is not None]
    makespan = max((done_s for done_s, _ in done), default=0.0)
    end = state.now
    cycle = np.array([done_s - arrival_s for done_s, arrival_s in done]) if done else np.zeros(1)
    decision_ms = np.array(recorder.decision_s) * 1e3 if recorder.decision_s else np.zeros(1)
    span = max(end, 1e-9)
    return Summary(
        instance=inst.name,
        system=inst.system,
        z_final=z,
        retrievals=j["retrieval"],
        returns=j["return"],
        transfers=j["transfer"],
        lb_z=lb,
        z_over_lb=round(z / lb, 4) if lb else None,
        orders=len(inst.orders),
        orders_done=len(done),
        makespan_s=round(makespan, 3),
        end_s=round(end, 3),
        throughput_oph=round(len(done) / makespan * 3600, 2) if makespan > 0 else 0.0,
        cycle_p50_s=round(float(np.percentile(cycle, 50)), 3),
        cycle_p95_s=round(float(np.percentile(cycle, 95)), 3),
        robot_travel_m=round(sum(r.travel_m for r in state.robots.values()), 3),
        robot_utilisation=round(sum(r.busy_s for r in state.robots.values()) / (span * len(state.robots)), 4),
        station_utilisation=round(sum(s.busy_s for s in state.stations.values()) / (span * len(state.stations)), 4),
        epochs=recorder.epochs,
        decision_ms_p50=round(float(np.percentile(decision_ms, 50)), 4),
        decision_ms_p99=round(float(np.percentile(decision_ms, 99)), 4),
        decision_ms_mean=round(float(decision_ms.mean()), 4),
    )


class PairedRatios(TypedDict):
    """:func:`paired_ratios`' answer."""

    runs: int
    total_ratio: float
    mean_ratio: float
    ci95: tuple[float, float]
    wins: int
    ties: int
    losses: int


def paired_ratios(
    rows: list[dict], system: str, policy: str, reference: str, metric: str = "z_final"
) -> PairedRatios | None:
    """``policy`` against ``reference`` over the runs both made (same instance and seed):
    total ratio of ``metric`` (default tote moves), mean per-run ratio with its 95%
    t-interval, and wins/ties/losses (lower wins)."""
    import statistics

    from scipy import stats

    z = {(r["instance"], r["seed"], r["policy"]): float(r[metric]) for r in rows if r["system"] == system}
    pairs = [(z[i, s, policy], z[i, s, reference]) for i, s, p in z if p == reference and (i, s, policy) in z]
    if not pairs:
        return None
    ratios = [a / b for a, b in pairs]
    n = len(ratios)
    mean = sum(ratios) / n
    half = float(stats.t.ppf(0.975, n - 1) * statistics.stdev(ratios) / n**0.5) if n > 1 else float("nan")
    return {
        "runs": n,
        "total_ratio": sum(a for a, _ in pairs) / sum(b for _, b in pairs),
        "mean_ratio": mean,
        "ci95": (mean - half, mean + half),
        "wins": sum(a < b for a, b in pairs),
        "ties": sum(a == b for a, b in pairs),
        "losses": sum(a > b for a, b in pairs),
    }
