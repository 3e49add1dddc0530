"""Tote stage: which totes serve each bin's SKU demand (docs/stages.md).

Fewest tote moves first, robot round-trip seconds as the tie-break. The problem falls
apart by SKU, so the exact method solves one small CP-SAT model per SKU with the
lexicographic objective ``BIG * uses + milliseconds``.

Heuristics, the stage versions of the policies' tote rules: ``r3`` nearest totes first,
``g3`` fullest first, ``csgh`` fullest first with the nearest among equals (its tuned rule).
Bins are served wave by wave, so earlier waves draw on stock first.
"""

from __future__ import annotations

import time

from ortools.sat.python import cp_model

from olsf.stages import cpsat
from olsf.stages.problems import (
    Bin,
    SolveResult,
    StageInputError,
    ToteStageInput,
    check_stock,
    check_tote,
    evaluate_tote,
)


def solve_exact(inp: ToteStageInput, time_limit_s: float = 10.0, *, workers: int = 1) -> SolveResult:
    started = time.perf_counter()
    try:
        check_stock(inp)
    except StageInputError as exc:
        return SolveResult("tote", "exact", "INFEASIBLE", None, None, time.perf_counter() - started, reason=str(exc))
    by_sku: dict[str, list[tuple[Bin, int]]] = {}
    for (b, sku), units in inp.demand().items():
        by_sku.setdefault(sku, []).append((b, units))
    uses: list[tuple[Bin, str, int]] = []
    statuses, bound_moves = set(), 0
    for n, (sku, needs) in enumerate(sorted(by_sku.items())):
        totes = [t for t in inp.totes if t.sku == sku]
        m = cp_model.CpModel()
        u, a = {}, {}
        for ti, t in enumerate(totes):
            for bi, (_b, units) in enumerate(needs):
                cap = min(t.qty, units)
                u[ti, bi] = m.new_bool_var(f"u{ti}_{bi}")
                a[ti, bi] = m.new_int_var(0, cap, f"a{ti}_{bi}")
                m.add(a[ti, bi] <= cap * u[ti, bi])
                m.add(a[ti, bi] >= u[ti, bi])
        for bi, (_, units) in enumerate(needs):
            m.add(sum(a[ti, bi] for ti in range(len(totes))) == units)
        for ti, t in enumerate(totes):
            m.add(sum(a[ti, bi] for bi in range(len(needs))) <= t.qty)
        ms = {(ti, bi): round(1000 * totes[ti].trip_s[needs[bi][0][0]]) for ti, bi in u}
        big = sum(ms.values()) + 1
        m.minimize(sum((big + ms[k]) * var for k, var in u.items()))
        # Share what is left of the budget among the SKUs still to solve.
        left = time_limit_s - (time.perf_counter() - started)
        share = left / (len(by_sku) - n)
        solver, status = cpsat.solve(m, share, time.perf_counter(), workers=workers)
        if status not in ("OPTIMAL", "FEASIBLE"):
            # Nothing in this SKU's share of the budget: its fullest-first plan stands, and
            # every bin needing the SKU needs at least one tote.
            statuses.add("FEASIBLE")
            bound_moves += 2 * len(needs)
            uses += _fullest_first(totes, needs)
            continue
        statuses.add(status)
        bound_moves += 2 * int(solver.BestObjectiveBound() // big)
        for (ti, bi), var in a.items():
            if solver.Value(var) > 0:
                uses.append((needs[bi][0], totes[ti].id, solver.Value(var)))
    check_tote(inp, uses)
    moves, travel = evaluate_tote(inp, uses)
    status = "OPTIMAL" if statuses == {"OPTIMAL"} else "FEASIBLE"
    return SolveResult(
        "tote",
        "exact",
        status,
        moves,
        moves if status == "OPTIMAL" else bound_moves,
        time.perf_counter() - started,
        _solution(uses, travel),
    )


def _fullest_first(totes, needs) -> list:
    left = {t.id: t.qty for t in totes}
    uses = []
    for b, units in needs:
        for tote in sorted(totes, key=lambda t: (-left[t.id], t.id)):
            if units == 0:
                break
            take = min(units, left[tote.id])
            if take > 0:
                uses.append((b, tote.id, take))
                left[tote.id] -= take
                units -= take
    return uses


def _solution(uses, travel: float) -> dict:
    return {"uses": sorted(uses), "travel_s": travel}


def _greedy(inp: ToteStageInput, method: str, key) -> SolveResult:
    started = time.perf_counter()
    try:
        check_stock(inp)
    except StageInputError as exc:
        return SolveResult("tote", method, "INFEASIBLE", None, None, time.perf_counter() - started, reason=str(exc))
    left = {t.id: t.qty for t in inp.totes}
    by_sku: dict[str, list] = {}
    for t in inp.totes:
        by_sku.setdefault(t.sku, []).append(t)
    uses = []
    for b, lines in sorted(inp.bins, key=lambda bl: (bl[0][1], bl[0][0])):
        for sku, units in lines:
            for tote in sorted((t for t in by_sku[sku] if left[t.id] > 0), key=lambda t: key(t, b, left)):
                if units == 0:
                    break
                take = min(units, left[tote.id])
                uses.append((b, tote.id, take))
                left[tote.id] -= take
                units -= take
    check_tote(inp, uses)
    moves, travel = evaluate_tote(inp, uses)
    return SolveResult("tote", method, "HEURISTIC", moves, None, time.perf_counter() - started, _solution(uses, travel))


def solve_r3(inp: ToteStageInput) -> SolveResult:
    return _greedy(inp, "r3", lambda t, b, left: (t.trip_s[b[0]], t.id))


def solve_g3(inp: ToteStageInput) -> SolveResult:
    return _greedy(inp, "g3", lambda t, b, left: (-left[t.id], t.id))


def solve_csgh(inp: ToteStageInput) -> SolveResult:
    return _greedy(inp, "csgh", lambda t, b, left: (-left[t.id], t.trip_s[b[0]], t.id))


METHODS = {"r3": solve_r3, "g3": solve_g3, "csgh": solve_csgh}
