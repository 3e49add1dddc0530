"""The warehouse around the event core: orders arrive, robots carry out plans, pickers pick.

One :class:`Simulation` runs one episode of one instance under one policy. At every
timestamp where something happened that may need a decision (order arrival, slot freed,
tote done at a station, robot idle) the events of that timestamp are applied first, then
one decision epoch is held: ``policy.decide(state)``, checked by
:func:`simulator.feasibility.check` and applied whole.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from olsf.simulator import events, physics, trace, transitions
from olsf.simulator.domain import Decision, Instance, Order
from olsf.simulator.engine import EPOCH, Engine
from olsf.simulator.feasibility import check
from olsf.simulator.metrics import summarize
from olsf.simulator.policy_protocol import Policy
from olsf.simulator.recorder import Recorder
from olsf.simulator.state import RobotState, StationState, ToteState, WarehouseState, known_at_start
from olsf.simulator.summary import Summary


class Stall(RuntimeError):
    """The episode cannot go on: nothing is scheduled but work is left."""


class Simulation:
    def __init__(
        self,
        instance: Instance,
        policy: Policy | None,
        *,
        seed: int = 0,
        trace: bool = False,
        max_epochs: int | None = None,
        observer: Callable[[events.WmsEvent], None] | None = None,
    ):
        """With ``policy=None`` the caller decides: ``next_epoch()`` then ``submit(decision)``.

        ``observer`` receives every WMS event (:mod:`olsf.simulator.events`) as it happens, so that
        the run can drive a remote decision service.
        """
        self.instance = instance
        self.policy = policy
        self.seed = seed
        self.engine = Engine()
        # the policy's view: no order before its arrival, in the instance or the state
        self.state = WarehouseState(known_at_start(instance))
        self._future: dict[str, Order] = {o.id: o for o in instance.orders}  # not yet arrived
        self.state.order_book_closed = not self._future
        self.recorder = Recorder(trace=trace)
        self.max_epochs = max_epochs
        self._observer = observer
        self._epoch_due = False
        self._at_epoch = False
        self._model = instance.robot_model
        self._layout = instance.layout
        self._stations_model = instance.station_model
        if policy is not None:
            policy.reset(self.state.instance, seed)
        if self.state.order_book_closed and observer is not None:  # a shift without orders
            observer(events.OrderBookClosed(0.0))
        for order in instance.orders:
            self.engine.schedule(order.arrival_s, self._arrive, order.id)
        self._wake()  # robots start idle: let the policy act at t = 0 even before arrivals

    # ------------------------------------------------------------ running

    def run(self, *, progress: bool = False) -> Summary:
        """Run the episode to its end; returns its summary (docs/problem.md section 4).
        ``progress``: a bar of orders done (on stderr), for shift-scale runs."""
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=len(self.instance.orders), desc=f"{self.instance.name} orders done", unit="order")
        step = 0
        while not self.state.finished:
            if not len(self.engine):
                raise Stall(self._stall_reason())
            self.engine.step()
            step += 1
            if bar is not None and step % 512 == 0:
                bar.update(self.state.orders_done - bar.n)
        self.state.now = self.engine.now  # the last return ends the episode, after the last epoch
        if bar is not None:
            bar.update(self.state.orders_done - bar.n)
            bar.close()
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

    def orders_to_come(self) -> list[Order]:
        """The orders not yet arrived, in the instance's order: the simulator's knowledge,
        not a policy's (a lookahead's what-if futures take their places)."""
        return list(self._future.values())

    def replace_future_orders(self, orders: list[Order]) -> None:
        """What-if futures (a lookahead's resampled demand): each of ``orders`` takes the place
        of the not yet arrived order with its id, contents and arrival time alike."""
        new = {o.id: o for o in orders}
        for oid in new:
            if oid not in self._future:
                raise ValueError(f"order {oid!r} is not one still to come")
            if new[oid].arrival_s < self.engine.now:
                raise ValueError(f"order {oid!r}: arrival {new[oid].arrival_s} is in the past")
            self._future[oid] = new[oid]
        self.engine.retime(
            lambda callback, args: new[args[0]].arrival_s if callback == self._arrive and args[0] in new else None
        )

    def summary(self) -> Summary:
        return summarize(self.state, self.recorder, self.instance)

    def write_trace(self, path, *, wall_clock: bool = False) -> None:
        name = self.policy.name if self.policy is not None else "external"
        self.recorder.write_trace(path, self.instance, name, self.seed, self.summary().as_dict(), wall_clock=wall_clock)

    def _stall_reason(self) -> str:
        s = self.state
        open_orders = sum(1 for o in s.orders.values() if o.status == "open")
        return (
            f"policy {getattr(self.policy, 'name', 'external')!r} left the warehouse"
            f" with nothing scheduled at t={s.now:.1f}s: "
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
            station = transitions.open_order(state, op, now)
            self.recorder.emit(trace.OrderOpen(now, op.order, station.id))
            self._start_pick(station)
        for move in decision.tote_moves:
            transitions.reserve(state, move)
        for plan in decision.robot_plans:
            self._next_stop(transitions.give_plan(state, plan))

    # ------------------------------------------------------------ orders

    def _arrive(self, order_id: str) -> None:
        transitions.arrive(self.state, self._future.pop(order_id))
        self.state.order_book_closed = not self._future
        if self._observer is not None:
            self._observer(events.OrderArrived(self.engine.now, self.state.orders[order_id].order))
            if self.state.order_book_closed:  # the WMS knows its order book is complete
                self._observer(events.OrderBookClosed(self.engine.now))
        self._wake()

    # ------------------------------------------------------------ robots

    def _next_stop(self, robot: RobotState) -> None:
        now = self.engine.now
        if not robot.plan:
            transitions.become_idle(self.state, robot)
            if self._observer is not None:
                self._observer(events.RobotIdle(now, robot.id, robot.pos))
            self._wake()
            return
        target = self.state.point_of(robot.plan[0].place)
        if target == robot.pos:
            self._handle(robot)
            return
        others = self._others_in_aisle(robot, target) if self._model.congestion_kappa else 0
        duration = physics.travel_s(self._model, robot.pos, target, others)
        self.recorder.emit(trace.Travel(robot.id, now, now + duration, robot.pos, target))
        robot.busy_s += duration
        robot.travel_m += physics.manhattan_m(robot.pos, target)
        transitions.depart(robot, target)
        if self._observer is not None:
            self._observer(events.RobotDeparted(now, robot.id, target))
        self.engine.schedule(now + duration, self._handle, robot)

    def _others_in_aisle(self, robot: RobotState, target) -> int:
        aisle = round(target[1] / self._layout.pitch_m)
        return sum(
            1
            for r in self.state.robots.values()
            if r is not robot and r.plan and round(r.pos[1] / self._layout.pitch_m) == aisle
        )

    def _handle(self, robot: RobotState) -> None:
        stop = robot.plan[0]
        tote = self.state.totes[stop.tote]
        now = self.engine.now
        place = stop.place
        if stop.action == "load" and isinstance(place, str) and tote.status != "idle":
            transitions.wait_for_picker(self.state, place, tote.id, robot.id)
            if self._observer is not None:
                self._observer(events.RobotWaiting(now, robot.id, tote.id))
            return
        if isinstance(place, str):
            duration = physics.handle_station_s(self._model)
        else:
            duration = physics.handle_storage_s(self._model, self._layout, place)
        if stop.action == "load":
            transitions.start_load(tote)
            if self._observer is not None:
                self._observer(events.LoadStarted(now, robot.id, tote.id))
        self.recorder.emit(trace.Handle(stop.action, robot.id, tote.id, now, now + duration, place))
        robot.busy_s += duration
        self.engine.schedule(now + duration, self._handled, robot)

    def _handled(self, robot: RobotState) -> None:
        stop, tote, journey = transitions.finish_stop(self.state, robot)
        if self._observer is not None:
            now = self.engine.now
            if stop.action == "load":
                self._observer(events.ToteLoaded(now, robot.id, tote.id))
            elif journey == "return":
                self._observer(events.ToteStored(now, robot.id, tote.id))
            else:
                assert isinstance(stop.place, str)  # a retrieval or a transfer ends at a station
                self._observer(events.ToteArrived(now, robot.id, tote.id, stop.place))
        if journey is not None:
            self.recorder.journey(journey)
            if journey != "return":
                assert isinstance(stop.place, str)  # a retrieval or a transfer ends at a station
                self._start_pick(self.state.stations[stop.place])
        self._next_stop(robot)

    # ------------------------------------------------------------ stations

    def _start_pick(self, station: StationState) -> None:
        if station.picking is not None or not station.queue:
            return
        state = self.state
        tote = transitions.present_head(state, station)
        now = self.engine.now
        picks = transitions.due_picks(state, station, tote)
        if self._observer is not None:
            self._observer(events.PickStarted(now, station.id, tote.id, tuple(events.Pick(o.id, q) for o, q in picks)))
        t = now + self._stations_model.t_present_s
        tpu = self._stations_model.t_pick_unit_s
        start = now
        served = []
        for order, qty in picks:
            transitions.pick(state, station, tote, order, qty)
            t += qty * tpu
            self.recorder.emit(trace.Pick(station.id, tote.id, order.id, tote.sku, qty, start, t))
            start = t
            served.append(order)
        station.busy_s += t - now
        self.engine.schedule(t, self._pick_done, station, tote, served)

    def _pick_done(self, station: StationState, tote: ToteState, served: list) -> None:
        now = self.engine.now
        done, robot_id = transitions.finish_picking(self.state, station, tote, served, now)
        for order in done:
            self.recorder.emit(trace.OrderDone(now, order.id, station.id))
        if self._observer is not None:
            self._observer(events.PicksDone(now, station.id, tote.id))
        self._start_pick(station)
        if robot_id is not None:
            self._handle(self.state.robots[robot_id])
        self._wake()
