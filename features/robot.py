"""Robot stage: extend the routes of the robots in time order, one stop at a time.

The remaining subproblem is every robot's position, clock and load, and the tasks nobody
has picked up yet. The robot to move next is the one whose clock is earliest (ties by
order), as in list scheduling: it loads a task, unloads a tote it carries, or ends its
route (no action). Tasks with the same pickup, handling and drop-off are merged; so are
totes on board bound for the same place. The ``k`` nearest pickups survive; drops are never
cut (at most ``capacity``). Ending is valid once the robot is empty and another robot is
still working (the last one takes what is left). Online, ``trip_limit`` ends a route after
that many pickups (one trip per epoch) and a robot may stay idle only if it has done a trip
or nothing is left.

Times are divided by ``tau``, the mean work of one task, so that features read the same
on small and large layouts.
"""

from __future__ import annotations

import copy
import math

from olsf.features.observation import NO_ACTION, Observation, build, top_k

K_DEFAULT = 24
KINDS = {1: "pickup", 2: "drop"}
#: f0 travel there, f1 handling there, f2 pickup-to-drop-off travel, f3 how much later the
#: best other robot would get there, f4 log1p(count), f5 on board bound to the same place,
#: f6 arrival clock / fair share; context c0 clock, c1 work left per working robot, c2 load
#: share, c3 capacity, c4 log1p(tasks left), c5 working robots, c6 pickups this route /
#: capacity, c7 latest clock, c8 mean clock of the others - clock (all times / tau)
N_FEATURES = 16
COUPLING = ()  # the last stage: nothing downstream to couple to
FAR = 10.0  # feature value for "no other robot"


class _Robot:
    __slots__ = ("clock", "id", "onboard", "picks", "pos", "working")

    def __init__(self, rid: str, pos):
        self.onboard: list[int] = []  # task indices picked up, not yet dropped
        self.id, self.pos, self.clock, self.picks, self.working = rid, tuple(pos), 0.0, 0, True

    def copy(self) -> _Robot:
        twin = copy.copy(self)
        twin.onboard = list(self.onboard)
        return twin


class RobotSubproblem:
    def __init__(
        self,
        tasks: list,
        robots: list[tuple[str, tuple[float, float]]],
        capacity: int,
        v_floor_mps: float,
        *,
        trip_limit: int | None = None,
    ):
        """``tasks``: objects with ``pickup``, ``pickup_s``, ``dropoff``, ``dropoff_s``."""
        self.tasks = tasks
        self.capacity = capacity
        self.v = v_floor_mps
        self.trip_limit = trip_limit
        self.robots = [_Robot(r, p) for r, p in robots]
        self.remaining = dict.fromkeys(range(len(tasks)))
        self.work = [self.travel(t.pickup, t.dropoff) + t.pickup_s + t.dropoff_s for t in tasks]
        self.tau = max(1.0, sum(self.work) / max(len(tasks), 1))
        self.routes: dict[str, list[tuple[str, int]]] = {r: [] for r, _ in robots}
        self._select()

    @classmethod
    def from_input(cls, inp) -> RobotSubproblem:
        return cls(list(inp.tasks), [(r, tuple(p)) for r, p in inp.robots], inp.capacity, inp.v_floor_mps)

    def clone(self) -> RobotSubproblem:
        twin = copy.copy(self)
        twin.robots = [r.copy() for r in self.robots]
        twin.remaining = dict(self.remaining)
        twin.routes = {r: list(stops) for r, stops in self.routes.items()}
        twin.current = None if self.current is None else twin.robots[self.robots.index(self.current)]
        return twin

    def travel(self, a, b) -> float:
        return (abs(a[0] - b[0]) + abs(a[1] - b[1])) / self.v

    def _select(self) -> None:
        if not self.remaining:  # nothing to pick up: robots only finish their drops
            for r in self.robots:
                if not r.onboard:
                    r.working = False
        working = [r for r in self.robots if r.working]
        self.current = min(working, key=lambda r: r.clock) if working else None

    @property
    def done(self) -> bool:
        return self.current is None

    @property
    def chooser(self) -> _Robot:
        """The robot that chooses next; asking once the subproblem is done is a caller's bug."""
        if self.current is None:
            raise RuntimeError("the robot subproblem is done: no robot chooses")
        return self.current

    @property
    def makespan(self) -> float:
        return max((r.clock for r in self.robots), default=0.0)

    def observe(self, k: int = K_DEFAULT) -> Observation:
        me, tau = self.chooser, self.tau
        others = [r for r in self.robots if r.working and r is not me]
        work_left = sum(self.work[i] for i in self.remaining) + sum(self.tasks[i].dropoff_s for i in me.onboard)
        share = work_left / (len(others) + 1)
        mean_other = sum(r.clock for r in others) / len(others) if others else me.clock
        context = [
            me.clock / tau,
            share / tau,
            len(me.onboard) / self.capacity,
            self.capacity,
            math.log1p(len(self.remaining)),
            len(others) + 1,
            me.picks / self.capacity,
            self.makespan / tau,
            (mean_other - me.clock) / tau,
        ]
        bound_to: dict = {}
        for i in me.onboard:
            bound_to.setdefault(tuple(self.tasks[i].dropoff), []).append(i)
        rows, keys = [], []
        self._class_of: dict[tuple, tuple] = {}
        cut = 0
        room = len(me.onboard) < self.capacity and (self.trip_limit is None or me.picks < self.trip_limit)
        if room:
            classes: dict[tuple, list[int]] = {}
            for i in self.remaining:
                t = self.tasks[i]
                classes.setdefault((tuple(t.pickup), t.pickup_s, tuple(t.dropoff), t.dropoff_s), []).append(i)
            scored = [((self.travel(me.pos, self.tasks[m[0]].pickup), m[0]), m) for m in classes.values()]
            kept, cut = top_k(scored, k)
            for members in kept:
                t = self.tasks[members[0]]
                there = self.travel(me.pos, t.pickup)
                rows.append(
                    (
                        1,
                        [
                            there / tau,
                            t.pickup_s / tau,
                            self.travel(t.pickup, t.dropoff) / tau,
                            self._lead(others, me, t.pickup, there),
                            math.log1p(len(members)),
                            len(bound_to.get(tuple(t.dropoff), ())),
                            (me.clock + there) / max(share, tau),
                            *context,
                        ],
                    )
                )
                keys.append(("P", members[0]))
                self._class_of.update({("P", i): ("P", members[0]) for i in members})
        for dropoff, members in bound_to.items():
            t = self.tasks[members[0]]
            there = self.travel(me.pos, dropoff)
            rows.append(
                (
                    2,
                    [
                        there / tau,
                        t.dropoff_s / tau,
                        0.0,
                        0.0,
                        math.log1p(len(members)),
                        len(members),
                        (me.clock + there) / max(share, tau),
                        *context,
                    ],
                )
            )
            keys.append(("D", members[0]))
            self._class_of.update({("D", i): ("D", members[0]) for i in members})
        if self.trip_limit is None:
            end_ok = not me.onboard and bool(others)
        else:
            end_ok = not me.onboard and (me.picks > 0 or not self.remaining)
        return build(rows, keys, [True] * len(rows), [0.0] * 7 + context, end_ok, cut)

    def _lead(self, others, me, point, there: float) -> float:
        """How much later than ``me`` the best other robot could be at ``point`` (/ tau)."""
        if not others:
            return FAR
        best = min(r.clock + self.travel(r.pos, point) for r in others)
        return max(-FAR, min(FAR, (best - (me.clock + there)) / self.tau))

    def targets(self, obs: Observation, actions: list) -> list[int]:
        rows = set()
        for a in actions:
            if a in ("END", NO_ACTION):
                rows.add(0)
            else:
                key = self._class_of.get((a[0], a[1]))
                if key is not None:
                    rows.add(obs.index(key))
        return sorted(rows)

    def apply(self, key: tuple[str, int] | str) -> None:
        me = self.chooser
        if key in (NO_ACTION, "END"):
            me.working = False
        else:
            assert not isinstance(key, str), key  # a ("P" or "D", task) pair
            action, i = key[0], key[1]
            t = self.tasks[i]
            if action == "P":
                me.clock += self.travel(me.pos, t.pickup) + t.pickup_s
                me.pos = tuple(t.pickup)
                del self.remaining[i]
                me.onboard.append(i)
                me.picks += 1
            else:
                me.clock += self.travel(me.pos, t.dropoff) + t.dropoff_s
                me.pos = tuple(t.dropoff)
                me.onboard.remove(i)
            self.routes[me.id].append((action, i))
            if self.trip_limit is not None and me.picks >= self.trip_limit and not me.onboard:
                me.working = False  # online: one trip per epoch
        self._select()


def expert_in_time_order(sub: RobotSubproblem, steps: list) -> list:
    """The expert's per-robot routes (robots in order, each closed by END) as the sequence
    of actions that this subproblem's time-ordered construction takes to build them."""
    routes: dict[str, list[tuple[str, int]]] = {}
    rid = 0
    ids = [r.id for r in sub.robots]
    for step in steps:
        action = step[0]
        if action == "END":
            rid += 1
        else:
            routes.setdefault(ids[rid], []).append((action[0], action[1]))
    return in_time_order(sub.clone(), routes)


def in_time_order(sub: RobotSubproblem, routes: dict[str, list], record=None) -> list:
    """Build ``routes`` (robot id -> its stops) on ``sub``, the robot of earliest clock
    first, ``END`` where a robot's route is done; the keys in the order applied. ``record``
    (optional) sees each step before it is applied, ``record(sub, key)``."""
    sequence = []
    while not sub.done:
        route = routes.get(sub.chooser.id)
        key = route.pop(0) if route else "END"
        if record is not None:
            record(sub, key)
        sequence.append(key)
        sub.apply(key)
    return sequence
