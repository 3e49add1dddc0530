"""Order stage: orders into (station, wave) bins, fewest tote visits (docs/stages.md).

Methods: ``exact`` (CP-SAT), and the stage versions of the baselines: ``r3`` (first come,
first served, stations in turn), ``g3`` (bin by bin, the order sharing most SKUs with the
bin), ``csgh`` (over all bins at once, the order and bin adding the fewest new SKUs).
"""

from __future__ import annotations

import time

from ortools.sat.python import cp_model

from olsf.stages import cpsat
from olsf.stages.problems import Bin, OrderStageInput, SolveResult, check_order, evaluate_order


def solve_exact(inp: OrderStageInput, time_limit_s: float = 10.0, *, workers: int = 1) -> SolveResult:
    started = time.perf_counter()
    orders, bins = inp.orders, inp.bins
    capacity = sum(inp.slots(s) for s, _ in bins)
    if capacity < len(orders):
        return SolveResult(
            "order",
            "exact",
            "INFEASIBLE",
            None,
            None,
            time.perf_counter() - started,
            reason=f"{len(orders)} orders but only {capacity} slots over {inp.waves} waves",
        )
    m = cp_model.CpModel()
    x = {(i, j): m.new_bool_var(f"x{i}_{j}") for i in range(len(orders)) for j in range(len(bins))}
    skus = sorted(set().union(*(s for _, s in orders)))
    y = {(k, j): m.new_bool_var(f"y{k}_{j}") for k in skus for j in range(len(bins))}
    for i in range(len(orders)):
        m.add_exactly_one(x[i, j] for j in range(len(bins)))
    for j, (station, _) in enumerate(bins):
        m.add(sum(x[i, j] for i in range(len(orders))) <= inp.slots(station))
    for i, (_, need) in enumerate(orders):
        for k in need:
            for j in range(len(bins)):
                m.add_implication(x[i, j], y[k, j])
    # A SKU that n orders need is in at least ceil(n / largest bin) bins: tightens the bound.
    largest = max(inp.slots(s) for s, _ in bins)
    for k in skus:
        n = sum(1 for _, need in orders if k in need)
        m.add(sum(y[k, j] for j in range(len(bins))) >= -(-n // largest))
    # Bins of equal size are interchangeable (the objective has no travel): the first
    # order of a bin comes before the first order of the next bin of that size.
    if len({inp.slots(s) for s, _ in bins}) == 1:
        for i in range(len(orders)):
            for j in range(i + 1, len(bins)):
                m.add(x[i, j] == 0)
        for j in range(1, len(bins)):  # bin j is used only if bin j-1 holds an earlier order
            for i in range(len(orders)):
                m.add(sum(x[h, j - 1] for h in range(i)) >= 1).OnlyEnforceIf(x[i, j])
    m.minimize(2 * sum(y.values()))
    # The best heuristic assignment as a hint: a time-limited run is never worse. Its bins
    # are relabelled into the canonical order the symmetry breaking above demands.
    hint = min((method(inp) for method in METHODS.values()), key=lambda r: r.value)
    canonical = _canonical(inp, hint.solution)
    for (i, j), var in x.items():
        m.add_hint(var, canonical[orders[i][0]] == bins[j])
    solver, status = cpsat.solve(m, time_limit_s, started, workers=workers, core=True)
    elapsed = time.perf_counter() - started
    if status == "INFEASIBLE":
        return SolveResult("order", "exact", status, None, None, elapsed, reason="the model has no assignment")
    reason = ""
    if status in ("OPTIMAL", "FEASIBLE"):
        assignment = {orders[i][0]: bins[j] for (i, j), var in x.items() if solver.Value(var)}
    else:
        assignment, status = canonical, "FEASIBLE"
        reason = f"CP-SAT found no assignment of its own in the time limit; {hint.method}'s stands"
    objective = evaluate_order(inp, assignment)
    bound = objective if status == "OPTIMAL" else _bound(solver, inp)
    return SolveResult("order", "exact", status, objective, bound, elapsed, assignment, reason)


def _bound(solver, inp: OrderStageInput) -> float:
    """CP-SAT's proven bound, or, where it could not search, every SKU visited once."""
    trivial = 2.0 * len(set().union(*(need for _, need in inp.orders)))
    try:
        return max(float(solver.BestObjectiveBound()), trivial)
    except RuntimeError:  # the solver never ran (the model took the budget)
        return trivial


def _canonical(inp: OrderStageInput, assignment: dict[str, Bin]) -> dict[str, Bin]:
    """The same grouping with bins renumbered by their first order (bins of one size only)."""
    if len({inp.slots(s) for s, _ in inp.bins}) != 1:
        return assignment
    relabel: dict[Bin, Bin] = {}
    bins = iter(inp.bins)
    for oid, _ in inp.orders:
        b = assignment[oid]
        if b not in relabel:
            relabel[b] = next(bins)
    return {oid: relabel[b] for oid, b in assignment.items()}


def _result(inp: OrderStageInput, method: str, assignment: dict[str, Bin], started: float) -> SolveResult:
    check_order(inp, assignment)
    return SolveResult(
        "order", method, "HEURISTIC", evaluate_order(inp, assignment), None, time.perf_counter() - started, assignment
    )


def solve_r3(inp: OrderStageInput) -> SolveResult:
    """First come, first served; stations take turns, so no station waits while another fills."""
    started = time.perf_counter()
    slots = _round_robin(inp)
    return _result(inp, "r3", {oid: slots[k] for k, (oid, _) in enumerate(inp.orders)}, started)


def _round_robin(inp: OrderStageInput) -> list[Bin]:
    """Slots in the order a first-come-first-served policy fills them: wave by wave,
    one slot of each station in turn."""
    out: list[Bin] = []
    for w in range(inp.waves):
        left = dict(inp.stations)
        while any(left.values()):
            for s, _ in inp.stations:
                if left[s]:
                    out.append((s, w))
                    left[s] -= 1
    return out


def solve_g3(inp: OrderStageInput) -> SolveResult:
    """Bin by bin: seed with the first order in line, then add the order sharing most SKUs."""
    started = time.perf_counter()
    pending = list(inp.orders)
    assignment: dict[str, Bin] = {}
    for b in sorted(inp.bins, key=lambda b: (b[1], b[0])):
        skus: set[str] = set()
        for _ in range(inp.slots(b[0])):
            if not pending:
                break
            best = max(pending, key=lambda o: len(skus & o[1])) if skus else pending[0]
            pending.remove(best)
            assignment[best[0]] = b
            skus |= best[1]
    return _result(inp, "g3", assignment, started)


def solve_csgh(inp: OrderStageInput) -> SolveResult:
    """Over all bins at once: the (order, bin) pair that adds the fewest new SKUs, then the
    most shared ones, then the first order in line; empty bins are opened last resort."""
    started = time.perf_counter()
    pending = list(inp.orders)
    skus: dict[Bin, set[str]] = {b: set() for b in inp.bins}
    room = {b: inp.slots(b[0]) for b in inp.bins}
    assignment: dict[str, Bin] = {}
    while pending:
        best = None
        for rank, (oid, need) in enumerate(pending):
            for b in inp.bins:
                if room[b] == 0:
                    continue
                key = (len(need - skus[b]), -len(need & skus[b]), rank, b[1], b[0])
                if best is None or key < best[0]:
                    best = (key, oid, need, b)
        assert best is not None  # a pending order fits some bin with room
        _, oid, need, b = best
        pending.remove((oid, need))
        assignment[oid] = b
        skus[b] |= need
        room[b] -= 1
    return _result(inp, "csgh", assignment, started)


METHODS = {"r3": solve_r3, "g3": solve_g3, "csgh": solve_csgh}
