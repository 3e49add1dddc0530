"""The warehouse around the event core: orders arrive, robots carry out plans, pickers pick.

One :class:`Simulation` runs one episode of one instance under one policy. At every
timestamp where something happened that may need a decision (order arrival, slot freed,
tote done at a station, robot idle) the events of that timestamp are applied first, then
one decision epoch is held: ``policy.decide(state)``, checked by
:func:`simulator.feasibility.check` and applied whole.
"""

from __future__ import annotations

import time
from collections import deque

from . import physics
from .engine import EPOCH, Engine
from .feasibility import check
from .metrics import summarize
from .model import STORAGE, Decision, Instance
from .policies.base import Policy
from .recorder import Recorder
from .state import RobotState, StationState, ToteState, WarehouseState


class Stall(RuntimeError):
    """The episode cannot go on: nothing is scheduled but work is left."""


class Simulation:
    def __init__(
        self, instance: Instance, policy: Policy | None, *, seed: int = 0, trace: bool = False, max_epochs: int | None = None
    ):
        """With ``policy=None`` the caller decides: ``next_epoch()`` then ``submit(decision)``."""
        self.instance = instance
        self.policy = policy
        self.seed = seed
        self.engine = Engine()
        self.state = WarehouseState(instance)
        self.recorder = Recorder(trace=trace)
        self.max_epochs = max_epochs
        self._epoch_due = False
        self._at_epoch = False
        self._model = instance.robot_model
        self._layout = instance.layout
        self._stations_model = instance.station_model
        if policy is not None:
            policy.reset(instance, seed)
        for order in instance.orders:
            self.engine.schedule(order.arrival_s, self._arrive, order.id)
        self._wake()  # robots start idle: let the policy act at t = 0 even before arrivals

    # ------------------------------------------------------------ running

    def run(self) -> dict:
        """Run the episode to its end; returns the summary of PROBLEM.md section 4."""
        while not self.state.finished:
            if not len(self.engine):
                raise Stall(self._stall_reason())
            self.engine.step()
        self.state.now = self.engine.now  # the last return ends the episode, after the last epoch
        return self.summary()

    def next_epoch(self) -> bool:
        """External mode: run to the next decision epoch (True) or to the episode's end (False)."""
        self._at_epoch = False
        while not self.state.finished:
            if not len(self.engine):
                raise Stall(self._stall_reason())
            self.engine.step()
            if self._at_epoch:
                return True
        self.state.now = self.engine.now
        return False

    def submit(self, decision: Decision, decision_s: float | None = None) -> None:
        """External mode: check and apply a decision at the current epoch (several may come)."""
        if decision_s is not None:
            self.recorder.decided(decision_s)
        if not decision.empty:
            check(self.state, decision)
            self.apply(decision)

    @property
    def idle_without_events(self) -> bool:
        """Nothing is scheduled: without a decision now, the episode would stall."""
        return not len(self.engine) and not self.state.finished

    def summary(self) -> dict:
        return summarize(self.state, self.recorder)

    def write_trace(self, path, *, wall_clock: bool = False) -> None:
        name = self.policy.name if self.policy is not None else "external"
        self.recorder.write_trace(path, self.instance, name, self.seed, self.summary(), wall_clock=wall_clock)

    def _stall_reason(self) -> str:
        s = self.state
        open_orders = sum(1 for o in s.orders.values() if o.status == "open")
        return (
            f"policy {getattr(self.policy, 'name', 'external')!r} left the warehouse with nothing scheduled at t={s.now:.1f}s: "
            f"{len(s.pending)} pending and {open_orders} open orders, {s.totes_away} totes away from storage, "
            f"{len(s.unassigned)} tote moves without a robot, {len(s.idle_robots)} idle robots"
        )

    def _wake(self) -> None:
        if not self._epoch_due:
            self._epoch_due = True
            self.engine.schedule(self.engine.now, self._epoch, priority=EPOCH)

    # ------------------------------------------------------------ epoch

    def _epoch(self) -> None:
        self._epoch_due = False
        state = self.state
        state.now = self.engine.now
        if state.finished:
            return
        self.recorder.epoch()
        if self.policy is None:
            self._at_epoch = True
            return
        t0 = time.perf_counter()
        decision = self.policy.decide(state)
        self.recorder.decided(time.perf_counter() - t0)
        if self.max_epochs is not None and self.recorder.epochs > self.max_epochs:
            raise Stall(f"more than {self.max_epochs} decision epochs")
        if decision.empty:
            return
        check(state, decision)
        self.apply(decision)

    def apply(self, decision: Decision) -> None:
        """Apply a checked decision: open orders, reserve totes, start robot plans."""
        state = self.state
        now = self.engine.now
        for op in decision.open_orders:
            order = state.pending.pop(op.order)
            station = state.stations[op.station]
            order.status, order.station, order.opened_s = "open", op.station, now
            station.open_orders.append(order.id)
            for sku, qty in order.remaining.items():
                station.need[sku] = station.need.get(sku, 0) + qty
            self.recorder.emit(now, {"type": "order_open", "t": now, "order": order.id, "station": station.id})
            for tid in station.present:  # a tote still here serves orders opened later
                self._requeue_if_needed(station, state.totes[tid])
            self._start_pick(station)
        for move in decision.tote_moves:
            tote = state.totes[move.tote]
            tote.move = move
            if tote.where == "storage":
                del state.available[tote.sku][tote.id]
            if move.dest != STORAGE:
                state.stations[move.dest].inbound.add(tote.id)
            state.unassigned[tote.id] = move
        for plan in decision.robot_plans:
            robot = state.robots[plan.robot]
            robot.plan = deque(plan.stops)
            for stop in plan.stops:
                if stop.action == "load":
                    state.totes[stop.tote].robot = robot.id
                    state.unassigned.pop(stop.tote)
            del state.idle_robots[robot.id]
            self._next_stop(robot)

    # ------------------------------------------------------------ orders

    def _arrive(self, order_id: str) -> None:
        order = self.state.orders[order_id]
        order.status = "pending"
        self.state.orders_arrived += 1
        self.state.pending[order_id] = order
        self._wake()

    # ------------------------------------------------------------ robots

    def _next_stop(self, robot: RobotState) -> None:
        if not robot.plan:
            self.state.idle_robots[robot.id] = None
            self._wake()
            return
        target = self.state.point_of(robot.plan[0].place)
        if target == robot.pos:
            self._handle(robot)
            return
        now = self.engine.now
        others = self._others_in_aisle(robot, target) if self._model.congestion_kappa else 0
        duration = physics.travel_s(self._model, robot.pos, target, others)
        self.recorder.emit(
            now, {"type": "travel", "robot": robot.id, "t_start": now, "t_end": now + duration, "from": list(robot.pos), "to": list(target)}
        )
        robot.busy_s += duration
        robot.travel_m += physics.manhattan_m(robot.pos, target)
        robot.pos = target
        self.engine.schedule(now + duration, self._handle, robot)

    def _others_in_aisle(self, robot: RobotState, target) -> int:
        aisle = round(target[1] / self._layout.pitch_m)
        return sum(
            1 for r in self.state.robots.values() if r is not robot and r.plan and round(r.pos[1] / self._layout.pitch_m) == aisle
        )

    def _handle(self, robot: RobotState) -> None:
        stop = robot.plan[0]
        tote = self.state.totes[stop.tote]
        now = self.engine.now
        at_station = isinstance(stop.place, str)
        if stop.action == "load" and at_station and tote.status != "idle":
            self.state.stations[stop.place].waiting[tote.id] = robot.id  # resumes when picking ends
            return
        if at_station:
            duration = physics.handle_station_s(self._model)
            where = {"station": stop.place}
        else:
            duration = physics.handle_storage_s(self._model, self._layout, stop.place)
            where = {"loc": list(stop.place)}
        if stop.action == "load":
            tote.status = "loading"
        self.recorder.emit(
            now, {"type": stop.action, "robot": robot.id, "tote": tote.id, "t_start": now, "t_end": now + duration, **where}
        )
        robot.busy_s += duration
        self.engine.schedule(now + duration, self._handled, robot)

    def _handled(self, robot: RobotState) -> None:
        state = self.state
        stop = robot.plan.popleft()
        tote = state.totes[stop.tote]
        if stop.action == "load":
            if tote.where == "station":
                state.stations[tote.station].present.remove(tote.id)
                tote.loaded_from = tote.station
            else:
                tote.loaded_from = STORAGE
                state.totes_away += 1
            tote.where, tote.station, tote.status = "robot", None, "carried"
            robot.onboard.append(tote.id)
        else:
            robot.onboard.remove(tote.id)
            tote.move, tote.robot = None, None
            if isinstance(stop.place, str):
                station = state.stations[stop.place]
                station.inbound.discard(tote.id)
                station.present.append(tote.id)
                tote.where, tote.station, tote.status = "station", station.id, "queued"
                station.queue.append(tote.id)
                self.recorder.journey("retrieval" if tote.loaded_from == STORAGE else "transfer")
                self._start_pick(station)
            else:
                tote.where, tote.status = "storage", "stored"
                state.available[tote.sku][tote.id] = None
                state.totes_away -= 1
                self.recorder.journey("return")
            tote.loaded_from = None
        self._next_stop(robot)

    # ------------------------------------------------------------ stations

    def _requeue_if_needed(self, station: StationState, tote: ToteState) -> None:
        if tote.status == "idle" and tote.qty > 0 and station.need.get(tote.sku, 0) > 0:
            tote.status = "queued"
            station.queue.append(tote.id)

    def _start_pick(self, station: StationState) -> None:
        if station.picking is not None or not station.queue:
            return
        state = self.state
        tote = state.totes[station.queue.popleft()]
        tote.status = "picking"
        station.picking = tote.id
        now = self.engine.now
        t = now + self._stations_model.t_present_s
        tpu = self._stations_model.t_pick_unit_s
        start = now
        served = []
        for oid in station.open_orders:
            if tote.qty == 0:
                break
            order = state.orders[oid]
            qty = min(tote.qty, order.remaining.get(tote.sku, 0))
            if qty <= 0:
                continue
            tote.qty -= qty
            order.remaining[tote.sku] -= qty
            station.need[tote.sku] -= qty
            t += qty * tpu
            self.recorder.emit(
                start,
                {"type": "pick", "station": station.id, "tote": tote.id, "order": oid, "sku": tote.sku, "qty": qty, "t_start": start, "t_end": t},
            )
            start = t
            served.append(order)
        station.busy_s += t - now
        self.engine.schedule(t, self._pick_done, station, tote, served)

    def _pick_done(self, station: StationState, tote: ToteState, served: list) -> None:
        state = self.state
        now = self.engine.now
        station.picking = None
        tote.status = "idle"
        for order in served:
            if order.status == "open" and not any(order.remaining.values()):
                order.status, order.done_s = "done", now
                station.open_orders.remove(order.id)
                state.orders_done += 1
                self.recorder.emit(now, {"type": "order_done", "t": now, "order": order.id, "station": station.id})
        self._requeue_if_needed(station, tote)
        robot_id = station.waiting.pop(tote.id, None) if tote.status == "idle" else None
        self._start_pick(station)
        if robot_id is not None:
            self._handle(state.robots[robot_id])
        self._wake()
