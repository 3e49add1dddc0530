"""A lookahead probe of the headroom below C-SGH, and a candidate expert for DAgger.

At every decision epoch it asks a few variants of C-SGH (``VARIANTS``: other order and
hold choosers in the same epoch pipeline) for their decision, and where they differ it
scores each by rolling the simulation forward to the episode's end with C-SGH deciding,
on resampled future arrivals, and submits the decision with the fewest tote moves (the
mean over ``samples`` futures, the same futures for every candidate), leaving C-SGH's own
only for a mean gain of at least ``margin`` moves (the futures are noisy). It is a one-step
policy-switching rollout over a small candidate set, so its figure is a lower estimate of
what a lookahead can find, not a bound.

What the lookahead may know: the state (as every policy), how many orders the shift
still holds (the order book's size, as a WMS plans it), and nothing of those orders: each
future order is resampled from the orders that have arrived (their lines, with
replacement), at times from a Poisson stream at the arrival rate seen so far. The
instance's true future is never read. It needs the simulator's event list to roll
forward, so it runs beside a simulation (``run_probe``), not behind the policy interface.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from olsf.policies.compose import compose
from olsf.policies.csgh import CSGHHold, CSGHOrder
from olsf.policies.csgh_params import TUNED, CSGHParams, Preset, for_system
from olsf.policies.pipeline import EpochPipeline
from olsf.simulator.domain import Decision, Instance, Order
from olsf.simulator.simulation import Simulation, Stall
from olsf.simulator.state import StationState, ToteState
from olsf.simulator.summary import Summary


class _Rule:
    def __init__(self, params: CSGHParams):
        pass

    def reset(self, instance: Instance, seed: int) -> None:
        pass


class NeverHold(_Rule):
    """Every tote no open order needs goes home."""

    def hold(self, epoch, station: StationState, tote: ToteState) -> bool:
        return False


class HoldIfRoom(_Rule):
    """Every tote with units left stays while its station has room."""

    def hold(self, epoch, station: StationState, tote: ToteState) -> bool:
        return station.buffer_room >= 1 and tote.qty > 0


class FirstComeOrders(_Rule):
    """Pool orders in line into free slots, stations by id (no affinity)."""

    def open_orders(self, epoch) -> None:
        draft = epoch.draft
        for station in sorted(epoch.state.stations.values(), key=lambda s: s.id):
            while draft.free_slots(station) > 0 and epoch.pool:
                draft.open(epoch.pool.pop(0).id, station.id)


#: candidate name -> (order chooser, hold chooser); tote and robot choosers are C-SGH's
VARIANTS: dict[str, tuple[type, type]] = {
    "csgh": (CSGHOrder, CSGHHold),
    "never-hold": (CSGHOrder, NeverHold),
    "hold-if-room": (CSGHOrder, HoldIfRoom),
    "first-come": (FirstComeOrders, CSGHHold),
}


def variant(name: str, params: CSGHParams) -> EpochPipeline:
    order, hold = VARIANTS[name]
    return compose(name, params=params, choosers={"order": order(params), "hold": hold(params)})


def resample_future(sim: Simulation, rng: np.random.Generator) -> None:
    """Give every order still to come new lines (from an arrived order) and a new arrival time."""
    state = sim.state
    in_instance = {o.id: i for i, o in enumerate(sim.instance.orders)}  # (the order they were drawn from)
    arrived = sorted((o.order for o in state.orders.values()), key=lambda o: in_instance[o.id])
    future = [o.id for o in sim.orders_to_come()]
    if not future or not arrived:
        return
    now = state.now
    stream = [o for o in arrived if o.arrival_s > 0]
    rate = len(stream) / now if stream and now > 0 else len(arrived) / max(now, 60.0)  # orders per second
    times = now + np.cumsum(rng.exponential(1.0 / rate, len(future)))
    resampled = []
    for oid, t in zip(future, times):
        like = arrived[int(rng.integers(len(arrived)))]
        resampled.append(Order(oid, float(t), like.priority, like.lines))
    sim.replace_future_orders(resampled)


def rollout(
    sim: Simulation, decision: Decision, base: EpochPipeline, rng: np.random.Generator, *, oracle: bool = False
) -> int:
    """Tote moves to the episode's end after ``decision``, C-SGH deciding, on one resampled
    future (``oracle``: on the instance's true future, a diagnostic no online policy can be)."""
    shared = {id(sim.instance): sim.instance}  # the instance is immutable: share it
    ahead = copy.deepcopy(sim, shared)
    policy = copy.deepcopy(base, shared)
    if not oracle:
        resample_future(ahead, rng)
    ahead.submit(decision)
    try:
        while ahead.next_epoch():
            ahead.submit(policy.decide(ahead.state))
    except Stall:
        return 10**9
    return ahead.recorder.z


@dataclass(frozen=True, slots=True)
class ProbeRun:
    """One episode of the probe: the simulator's summary and what the lookahead did."""

    summary: Summary
    policy: str
    """``rollout-probe``, or ``rollout-oracle`` where it rolled forward on the true future."""
    seed: int
    rollouts: int
    """Episodes rolled forward to their end, over all epochs, candidates and futures."""
    chosen: dict[str, int]
    """Per variant (``VARIANTS``): the epochs whose submitted decision was its."""
    runtime_s: float
    """Wall-clock seconds of the whole episode."""


def run_probe(
    instance: Instance,
    *,
    seed: int = 0,
    samples: int = 4,
    margin: float = 0.5,
    params: Preset | None = None,
    oracle: bool = False,
    progress: Callable[[float], None] | None = None,
) -> ProbeRun:
    """One episode of the probe.

    ``oracle`` rolls forward on the instance's true future instead: a diagnostic of how much
    the candidate set could give with perfect foresight, never a policy."""
    p = for_system(params or TUNED, instance.system)
    candidates = {name: variant(name, p) for name in VARIANTS}
    for policy in candidates.values():
        policy.reset(instance, seed)
    base = candidates["csgh"]
    sim = Simulation(instance, None, seed=seed)
    chosen = dict.fromkeys(VARIANTS, 0)
    rollouts = epoch = 0
    started = time.perf_counter()
    while sim.next_epoch():
        epoch += 1
        decisions = {name: policy.decide(sim.state) for name, policy in candidates.items()}
        unique = list(dict.fromkeys(decisions.values()))
        best = unique[0]
        if len(unique) > 1:
            score = dict.fromkeys(unique, 0.0)
            for k in range(samples):
                for d in unique:  # the same future for every candidate
                    score[d] += rollout(sim, d, base, np.random.default_rng([seed, epoch, k]), oracle=oracle)
            rollouts += samples * len(unique)
            other = min(unique[1:], key=lambda d: score[d])  # unique[0] is C-SGH's own decision
            if score[other] / samples <= score[best] / samples - margin:  # leave C-SGH only for a clear gain
                best = other
        chosen[next(name for name, d in decisions.items() if d == best)] += 1
        sim.submit(best)
        if progress is not None:
            progress(sim.state.orders_done / max(len(instance.orders), 1))
    return ProbeRun(
        summary=sim.summary(),
        policy="rollout-oracle" if oracle else "rollout-probe",
        seed=seed,
        rollouts=rollouts,
        chosen=chosen,
        runtime_s=time.perf_counter() - started,
    )
