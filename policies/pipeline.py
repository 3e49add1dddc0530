"""One decision epoch as a fixed sequence of stage choosers over one decision draft.

``csgh``, ``bq`` and every mix of their parts are this one pipeline with other choosers;
no policy subclasses another. An epoch runs, on a :class:`DecisionDraft` of the state:

1. **order**: the active pool (the ``window`` pending orders first in line) and the
   stations' free slots; the order chooser opens pool orders at stations;
2. **tote**: when a robot is idle, each station with buffer room (or, bounded by
   ``tote_stations``, those with the most room), its uncovered SKU demands
   (most-needed first, up to the room): the tote chooser picks a spare tote at
   another station (a transfer) or a stored one, or none;
3. **hold**: every tote no open order needs any more: the hold chooser keeps it at its
   station (to batch with orders still to come) or it goes home;
4. **robot**: the idle robots and the task list (this epoch's moves, each with the value
   C-SGH's matching weighs, and the moves decided earlier that wait for a robot): the robot
   chooser gives robots routes.

The task values (``f_batch`` of the paper's Appendix A, a transfer's bonus, a return's
utility and station pressure) are part of the pipeline, with C-SGH's parameters, so every
robot chooser sees the same list. Choosers keep no state between epochs except what they
say they do (a head's answers, memoised); the SKU popularity over the orders seen so far
is the pipeline's, in :class:`Epoch`.
"""

from __future__ import annotations

from collections.abc import Generator, Mapping
from dataclasses import dataclass, field
from typing import Any, NamedTuple, Protocol, cast, runtime_checkable

from olsf.features.observation import Observable
from olsf.policies.csgh_params import CSGHParams, Preset, for_system
from olsf.policies.kept_views import (
    KeptAnswers,
    KeptPick,
    PoolDemand,
    StaleView,
    StationAnswers,
    StationView,
    StationViews,
    StoredTotes,
    checking,
)
from olsf.simulator.budget import NO_DEADLINE, Deadline
from olsf.simulator.domain import STORAGE, Decision, Instance, Loc, Point
from olsf.simulator.draft import DecisionDraft
from olsf.simulator.physics import manhattan_m
from olsf.simulator.policy_protocol import Cancellable
from olsf.simulator.routing import place_time_s
from olsf.simulator.state import OrderState, StationState, ToteState, WarehouseState
from olsf.stages.spec import STAGE_NAMES


@dataclass(slots=True)
class ScoredMove:
    """A tote move as a robot-stage task, with the utility C-SGH's matching weighs."""

    tote: ToteState
    dest: str  # station id or STORAGE
    value: float  # alpha-free utility (f_batch, bonuses)
    origin: Point
    dest_point: Point
    work_s: float  # origin handling + travel to destination + destination handling
    existing: bool = False  # a move decided earlier that waits for a robot


class SkuPopularity:
    """How many of the orders seen so far (pending at one of the policy's decisions) needed each SKU.

    Incremental: each call looks at the orders that arrived since the last one (``cursor``
    into the state's arrivals); one opened before a decision saw it is never pending again,
    so it is never seen.
    """

    def __init__(self) -> None:
        self.cursor = 0  # arrivals looked at
        self.seen = 0  # orders counted
        self.orders: dict[str, int] = {}

    def observe(self, state: WarehouseState) -> None:
        arrivals, pending = state.arrivals, state.pending
        for oid in arrivals[self.cursor :]:
            if oid in pending:
                self.seen += 1
                for line in state.orders[oid].order.lines:
                    self.orders[line.sku] = self.orders.get(line.sku, 0) + 1
        self.cursor = len(arrivals)

    def share_at_least(self, sku: str, share: float) -> bool:
        return self.orders.get(sku, 0) >= share * max(self.seen, 1)

    def to_json(self) -> dict:
        return {"cursor": self.cursor, "seen": self.seen, "orders": dict(sorted(self.orders.items()))}

    @staticmethod
    def from_json(data: dict) -> SkuPopularity:
        popularity = SkuPopularity()
        popularity.cursor, popularity.seen = int(data["cursor"]), int(data["seen"])
        popularity.orders = {k: int(v) for k, v in data["orders"].items()}
        return popularity


@dataclass
class Epoch:
    """What the stages of one epoch share."""

    draft: DecisionDraft
    pool: list[OrderState]  # the active pool; the order stage removes what it opens
    popularity: SkuPopularity
    deadline: Deadline = NO_DEADLINE  # when the decision is due
    pool_demand: dict[str, int] = field(default_factory=dict)  # SKU -> pool orders needing it, after the order stage
    timing: dict[str, float] = field(default_factory=dict)  # seconds per stage spent in learned heads
    #: what decides each stage: the pipeline's parts, as a chooser may amend them this epoch
    #: (the order head out of its share: C-SGH's rule opened the rest)
    parts: dict[str, str] = field(default_factory=dict)

    @property
    def state(self) -> WarehouseState:
        return self.draft.state


class Demand(NamedTuple):
    """One uncovered (station, SKU) demand the tote stage serves. (Immutable as a tuple: an
    epoch makes dozens, and a frozen dataclass takes four times as long to build.)"""

    station: StationState
    sku: str
    gap: int  # units the station's open orders still lack
    transfers: tuple[ToteState, ...]  # totes of the SKU leaving other stations (or this one), not yet taken
    stored: tuple[str, ...]  # stored totes of the SKU with units left, not yet taken


def covering_transfer(demand: Demand) -> ToteState | None:
    """C-SGH's first rule: a spare tote at another station that covers the gap (a transfer
    saves a return and a retrieval)."""
    for tote in demand.transfers:
        if tote.station != demand.station.id and tote.qty >= demand.gap:
            return tote
    return None


class Chooser(Protocol):
    def reset(self, instance: Instance, seed: int) -> None: ...


class OrderChooser(Chooser, Protocol):
    def open_orders(self, epoch: Epoch) -> None:
        """Open pool orders at stations with free slots (``draft.open``), removing them from ``epoch.pool``."""


class ToteChooser(Chooser, Protocol):
    def pick(self, epoch: Epoch, demand: Demand) -> ToteState | None:
        """The tote to send to ``demand.station`` (a transfer or a stored tote), or None."""


class HoldChooser(Chooser, Protocol):
    def hold(self, epoch: Epoch, station: StationState, tote: ToteState) -> bool:
        """True: ``tote``, needed by no open order, stays at ``station``; False: it goes home."""


class RobotChooser(Chooser, Protocol):
    def assign(self, epoch: Epoch, robots: list[str], tasks: list[ScoredMove]) -> None:
        """Give idle ``robots`` routes over ``tasks`` (``draft.move`` for new moves, ``draft.plan``)."""


@runtime_checkable
class SteppedChooser(Chooser, Protocol):
    """A chooser that does not answer itself: its stage is a sequence of subproblem rows
    (:mod:`olsf.features.actions`), each answered by whoever drives :meth:`EpochPipeline.run`
    (the RL env's agent). ``steps`` takes the arguments of the stage's direct method."""

    stage: str

    def steps(self, epoch: Epoch, *args) -> Generator[Observable, Any, Any]: ...


@dataclass(frozen=True, slots=True)
class Ask:
    """The pipeline waits for the row an agent chooses on ``sub`` (a features subproblem)."""

    stage: str
    sub: Observable
    epoch: Epoch


def _asked(stage: str, epoch: Epoch, steps: Generator[Observable, Any, Any]) -> Generator[Ask, Any, Any]:
    """Forward a stage's steps as :class:`Ask` requests; the steps' return value."""
    try:
        sub = next(steps)
        while True:
            sub = steps.send((yield Ask(stage, sub, epoch)))
    except StopIteration as stop:
        return stop.value


@runtime_checkable
class AsksAhead(Protocol):
    """A tote or hold chooser that answers a batch of the stage's questions at once, before
    they are asked one by one (a head: one model run instead of many). The pipeline passes
    only questions that no other answer of the epoch changes: each SKU's first demand, and
    the leaving totes."""

    def ask_ahead(self, epoch: Epoch, questions: list) -> None: ...


@runtime_checkable
class AnswersFromDemand(Protocol):
    """A tote chooser whose pick is a function of the demand alone: the same station, SKU and
    gap, with no spare tote of the SKU anywhere and the same stored totes (their units and
    homes do not change while they are stored), get the same tote. The pipeline then asks it
    once and reuses the answer (and its task) while the demand stays (``KeptPick``: the
    gap, the SKU's ``stock_version``); the debug mode asks every time and compares."""

    answers_from_demand: bool


@runtime_checkable
class TimedChooser(Protocol):
    """A chooser that runs learned heads and adds their time to ``Epoch.timing[stage]``."""

    stage: str
    heads: object


#: scored_move's cache: (tote, origin place, destination) -> (origin point, destination point, work_s)
Geometry = dict[tuple[str, str | Loc, str], tuple[Point, Point, float]]
GEOMETRY_CACHE = 1 << 17  # moves remembered (a few MB); cleared when full


class EpochPipeline:
    """A policy assembled from four stage choosers (module docstring)."""

    def __init__(
        self,
        name: str,
        *,
        order: OrderChooser | SteppedChooser,
        tote: ToteChooser | SteppedChooser,
        hold: HoldChooser | SteppedChooser,
        robot: RobotChooser | SteppedChooser,
        params: Preset | None = None,
        tote_stations: int | None = None,
        parts: Mapping[str, str] | None = None,
    ):
        self.name = name
        #: what decides each stage (:func:`olsf.policies.compose.compose` names its parts;
        #: choosers given here directly: the pipeline's name)
        self.parts: Mapping[str, str] = dict(parts) if parts is not None else dict.fromkeys(STAGE_NAMES, name)
        self.last_parts: Mapping[str, str] = self.parts
        self.tote_stations = tote_stations
        self.order, self.tote, self.hold, self.robot = order, tote, hold, robot
        self.preset = params or CSGHParams()
        self._params = self.preset if isinstance(self.preset, CSGHParams) else None  # per system: set at reset
        self.last_timing: Mapping[str, float] = {}
        self._popularity = SkuPopularity()
        self._geometry: Geometry = {}  # scored_move's cache, per instance
        # what the tote stage derives from the state, kept between epochs (policies/kept_views.py)
        check = checking()
        self.views, self._stored, self._pool_demand = StationViews(check), StoredTotes(check), PoolDemand(check)
        self._answers = KeptAnswers(check)
        self._line: tuple[WarehouseState | None, tuple[int, int], list[OrderState]] = (None, (0, 0), [])
        # protocol checks cost microseconds each: made once here, not per demand
        # (so run() casts a chooser to SteppedChooser or AsksAhead where these say it is one)
        self._stepped = {stage: isinstance(c, SteppedChooser) for stage, c in zip(STAGE_NAMES, self.choosers)}
        self._timed = [c.stage for c in self.choosers if isinstance(c, TimedChooser)]
        self._ahead = {
            stage: isinstance(c, AsksAhead) and not self._stepped[stage] for stage, c in zip(STAGE_NAMES, self.choosers)
        }
        # a tote chooser that answers from the demand alone is asked once per demand, not every epoch
        self._remembers = (
            isinstance(tote, AnswersFromDemand)
            and tote.answers_from_demand
            and not self._stepped["tote"]
            and not self._ahead["tote"]
        )

    @property
    def choosers(self) -> tuple[Chooser, ...]:
        return (self.order, self.tote, self.hold, self.robot)

    @property
    def params(self) -> CSGHParams:
        """The setting in use: the one given, or the instance's system's (chosen at ``reset``)."""
        if self._params is None:
            raise RuntimeError(f"{self.name}: reset() chooses the per-system parameters before a decision")
        return self._params

    def reset(self, instance: Instance, seed: int) -> None:
        self._params = for_system(self.preset, instance.system)
        self._popularity = SkuPopularity()
        self._geometry = {}
        check = self.views.check
        self.views, self._stored, self._pool_demand = StationViews(check), StoredTotes(check), PoolDemand(check)
        self._answers = KeptAnswers(check)
        self._line = (None, (0, 0), [])
        for chooser in self.choosers:
            chooser.reset(instance, seed)

    def cancel(self) -> None:
        """Stop a learned chooser's run in flight (thread-safe)."""
        for chooser in self.choosers:
            if isinstance(chooser, Cancellable):
                chooser.cancel()

    def replay(self, state: WarehouseState, decision: Decision) -> None:
        """Remember what ``decide(state)`` did: the SKU popularity. (A head's memoised
        answers only save time: the same observation gets the same answer without them.)"""
        self._popularity.observe(state)

    def memory(self) -> dict:
        return {"popularity": self._popularity.to_json()}

    def restore(self, memory: dict) -> None:
        self._popularity = SkuPopularity.from_json(memory["popularity"])

    def decide(self, state: WarehouseState, deadline: Deadline | None = None) -> Decision:
        run = self.run(state, deadline)
        try:
            ask = next(run)
        except StopIteration as done:
            return done.value
        run.close()
        raise TypeError(f"{self.name}: the {ask.stage} chooser waits for an agent; drive run() instead (the env)")

    def run(self, state: WarehouseState, deadline: Deadline | None = None) -> Generator[Ask, object, Decision]:
        """One epoch; yields an :class:`Ask` wherever a stepped chooser needs a row chosen
        and is sent the row's key; returns the decision."""
        self._popularity.observe(state)
        draft = DecisionDraft(state)
        pool = self._first_pending(state)  # the draft is fresh: nothing opened yet
        epoch = Epoch(draft, pool, self._popularity, deadline or NO_DEADLINE, parts=dict(self.parts))
        epoch.timing = dict.fromkeys(self._timed, 0.0)
        if self._stepped["order"]:
            yield from _asked("order", epoch, cast(SteppedChooser, self.order).steps(epoch))
        else:
            cast(OrderChooser, self.order).open_orders(epoch)
        epoch.pool_demand = self._pool_demand.update(state, epoch.pool)
        robots = draft.idle_robots()
        if robots:  # totes are sent only when a robot can start now; later epochs see fresher demand
            tasks = yield from self._tasks(epoch)
            if tasks:
                if self._stepped["robot"]:
                    yield from _asked("robot", epoch, cast(SteppedChooser, self.robot).steps(epoch, robots, tasks))
                else:
                    cast(RobotChooser, self.robot).assign(epoch, robots, tasks)
        self.last_timing, self.last_parts = epoch.timing, epoch.parts
        return draft.decision()

    def _first_pending(self, state: WarehouseState) -> list[OrderState]:
        """``state.first_pending(window)``, kept while the line stays: no order arrived and
        none opened (the two counts never come back to a pair they had)."""
        key, window = (state.orders_arrived, len(state.pending)), int(self.params.window)
        if self._line[0] is not state or self._line[1] != key:
            self._line = (state, key, state.first_pending(window))
        elif self._answers.check and self._line[2] != state.first_pending(window):
            raise StaleView(f"active pool: kept {[o.id for o in self._line[2]]}, the line says otherwise")
        return list(self._line[2])  # the order stage takes what it opens out of its copy

    # ------------------------------------------------------------ tote and hold stages

    def _tasks(self, epoch: Epoch) -> Generator[Ask, object, list[ScoredMove]]:
        p = self.params
        draft, state = epoch.draft, epoch.state
        views = self.views.of(draft)
        spare_lists: dict[str, list[ToteState]] = {}
        leaving_at = [(view, view.leaving(draft)) for view in views]
        for _, totes in leaving_at:
            for spare_tote in totes:
                spare_lists.setdefault(spare_tote.sku, []).append(spare_tote)
        spare = {sku: tuple(totes) for sku, totes in spare_lists.items()}
        stored: dict[str, tuple[str, ...]] = {}  # SKU -> draft.available(sku): no tote moves before the robot stage
        pool_demand, pool_weight = epoch.pool_demand, p.pool_weight
        pool_version = self._pool_demand.version if pool_weight else 0  # no pool share: values never move with it
        answers, check = self._answers, self._answers.check
        needy: list[tuple[StationState, StationAnswers]] = []  # the stations served, their demands in turn
        for view, room in neediest_views(draft, self.tote_stations, views):
            kept = answers.at(state, view)
            if kept.asked is None or kept.pool_version != pool_version:
                kept.asked, kept.pool_version = valued_needs(draft, view, room, pool_demand, pool_weight), pool_version
            elif check:
                _same(view, "demands", kept.asked, valued_needs(draft, view, room, pool_demand, pool_weight))
            needy.append((view.station, kept))
        if self._ahead["tote"]:  # each SKU's first demand sees every tote of it, whatever came before
            firsts: dict[str, tuple[StationState, int]] = {}
            for station, kept in needy:
                for sku, gap, _ in kept.asked or ():
                    firsts.setdefault(sku, (station, gap))
            cast(AsksAhead, self.tote).ask_ahead(
                epoch,
                [
                    Demand(st, sku, gap, spare.get(sku, ()), self._stored_of(draft, sku, stored))
                    for sku, (st, gap) in firsts.items()
                ],
            )
        used: set[str] = set()
        used_skus: set[str] = set()
        tasks: list[ScoredMove] = []
        stepped = self._stepped["tote"]
        remember = self._remembers and not draft.reserved
        stock_version = state.stock_version
        for station, kept in needy:
            picks, earlier = kept.picks, kept.earlier
            for sku, gap, f_batch in kept.asked or ():
                if remember and sku not in spare and sku not in used_skus:  # the usual demand: ask once
                    version = stock_version[sku]
                    known = picks.get(sku) or earlier.get(sku)
                    if known is None or known.gap != gap or known.version != version:
                        demand = Demand(station, sku, gap, (), self._stored_of(draft, sku, stored))
                        known = KeptPick(gap, version, cast(ToteChooser, self.tote).pick(epoch, demand), f_batch, None)
                    elif check:
                        self._check_pick(
                            epoch, Demand(station, sku, gap, (), self._stored_of(draft, sku, stored)), known
                        )
                    tote = known.tote
                    if tote is not None and (known.task is None or known.f_batch != f_batch):
                        value = f_batch + (p.transfer_bonus if tote.where == "station" else 0.0)
                        task = scored_move(state, tote, station.id, value, geometry=self._geometry)
                        known = KeptPick(gap, version, tote, f_batch, task)
                    picks[sku] = known
                    if tote is None:
                        continue
                    used.add(tote.id)
                    used_skus.add(sku)
                    tasks.append(cast(ScoredMove, known.task))
                    continue
                if sku in used_skus:
                    transfers = tuple(t for t in spare.get(sku, ()) if t.id not in used)
                    candidates = tuple(t for t in self._stored_of(draft, sku, stored) if t not in used)
                else:  # no tote of the SKU taken yet this epoch
                    transfers, candidates = spare.get(sku, ()), self._stored_of(draft, sku, stored)
                demand = Demand(station, sku, gap, transfers, candidates)
                if stepped:
                    tote = yield from _asked("tote", epoch, cast(SteppedChooser, self.tote).steps(epoch, demand))
                else:
                    tote = cast(ToteChooser, self.tote).pick(epoch, demand)
                if tote is None:
                    continue
                used.add(tote.id)
                used_skus.add(sku)
                bonus = p.transfer_bonus if tote.where == "station" else 0.0
                tasks.append(scored_move(state, tote, station.id, f_batch + bonus, geometry=self._geometry))
        if self._ahead["hold"]:
            leaving = [(view.station, t) for view, totes in leaving_at for t in totes if t.id not in used]
            cast(AsksAhead, self.hold).ask_ahead(epoch, leaving)
        stepped, hold = self._stepped["hold"], self.hold
        for view, totes in leaving_at:
            if not totes:
                continue
            station = view.station
            returns = answers.at(state, view).returns
            for tote in totes:
                if tote.id in used:
                    continue
                if stepped:
                    keep = yield from _asked("hold", epoch, cast(SteppedChooser, hold).steps(epoch, station, tote))
                else:
                    keep = cast(HoldChooser, hold).hold(epoch, station, tote)
                if keep:
                    continue
                pressure = 1.0 - max(draft.buffer_room(station), 0) / station.spec.buffer
                value = p.return_utility + pressure
                home = returns.get(tote.id)
                if home is None or home.value != value:
                    home = returns[tote.id] = scored_move(state, tote, STORAGE, value, geometry=self._geometry)
                elif check:
                    _same(view, f"move home of {tote.id}", home, scored_move(state, tote, STORAGE, value))
                tasks.append(home)
        for tid, move in draft.waiting_moves.items():  # moves decided earlier without a robot
            tasks.append(scored_move(state, state.totes[tid], move.dest, 1.0, True, self._geometry))
        return tasks

    def _stored_of(self, draft: DecisionDraft, sku: str, stored: dict[str, tuple[str, ...]]) -> tuple[str, ...]:
        """The SKU's stored totes, once per epoch (``stored``)."""
        totes = stored.get(sku)
        if totes is None:
            totes = stored[sku] = self._stored.of(draft, sku)
        return totes

    def _check_pick(self, epoch: Epoch, demand: Demand, known: KeptPick) -> None:
        """The debug mode: a kept answer is the chooser's answer to the demand now, and its task the task now."""
        tote = cast(ToteChooser, self.tote).pick(epoch, demand)
        if tote is not known.tote:
            raise StaleView(f"station {demand.station.id}, {demand.sku}: kept {known.tote!r}, chosen afresh {tote!r}")
        if tote is not None and known.task is not None:
            value = known.f_batch + (self.params.transfer_bonus if tote.where == "station" else 0.0)
            fresh = scored_move(epoch.state, tote, demand.station.id, value)
            if fresh != known.task:
                raise StaleView(f"station {demand.station.id}, {demand.sku}: kept task {known.task!r} != {fresh!r}")


def valued_needs(
    draft: DecisionDraft, view: StationView, room: int, pool_demand: Mapping[str, int], pool_weight: float
) -> list[tuple[str, int, float]]:
    """The demands the tote stage serves at a station, in turn, up to its room: (SKU, gap,
    ``f_batch``), ``f_batch`` the open orders there needing the SKU plus ``pool_weight`` x
    the pool orders needing it."""
    counts = view.open_counts(draft)
    return [
        (sku, gap, counts.get(sku, 0) + pool_weight * pool_demand.get(sku, 0)) for sku, gap in view.needs(draft)[:room]
    ]


def _same(view: StationView, what: str, kept, fresh) -> None:
    if kept != fresh:
        raise StaleView(f"station {view.station.id} at version {view.version}: kept {what} {kept!r} != {fresh!r}")


def neediest_stations(draft: DecisionDraft, limit: int | None) -> list[tuple[StationState, int, dict[str, int]]]:
    """The stations whose tote demands an epoch builds, with their buffer room and uncovered
    demand: every one with both, or past ``limit`` of them the ``limit`` with the most room
    (ties in station order), in station order.

    The bound keeps the tote stage's work per epoch flat on a site with many stations, but it
    costs tote moves (``bench/tote_stage_bound.py``: 9% more at L-15x4), so no policy sets it."""
    views = [StationView(station) for station in draft.state.stations.values()]
    return [(view.station, room, view.uncovered(draft)) for view, room in neediest_views(draft, limit, views)]


def neediest_views(draft: DecisionDraft, limit: int | None, views: list[StationView]) -> list[tuple[StationView, int]]:
    """:func:`neediest_stations` over the epoch's station views, with their buffer room."""
    wanting = []
    for view in views:
        room = view.room(draft)
        if room > 0 and view.uncovered(draft):
            wanting.append((view, room))
    if limit is None or len(wanting) <= limit:
        return wanting
    ranked = sorted(range(len(wanting)), key=lambda i: (-wanting[i][1], i))[:limit]
    return [wanting[i] for i in sorted(ranked)]


def scored_move(
    state: WarehouseState,
    tote: ToteState,
    dest: str,
    value: float,
    existing: bool = False,
    geometry: Geometry | None = None,
) -> ScoredMove:
    """The task of moving ``tote`` to ``dest``. ``geometry``: a cache of the moves' ends and
    work, by tote, place and destination (fixed by the instance; the same moves are tasks
    epoch after epoch)."""
    # state.place_of, inline: a hot path
    origin_place: str | Loc | None = tote.station if tote.where == "station" else tote.home
    assert origin_place is not None  # a tote at a station names it
    key = (tote.id, origin_place, dest)
    known = geometry.get(key) if geometry is not None else None
    if known is None:
        dest_place = tote.home if dest == STORAGE else dest
        origin, dest_point = state.point_of(origin_place), state.point_of(dest_place)
        v = state.instance.robot_model.v_floor_mps
        work = place_time_s(state, origin_place) + manhattan_m(origin, dest_point) / v + place_time_s(state, dest_place)
        known = (origin, dest_point, work)
        if geometry is not None:
            if len(geometry) >= GEOMETRY_CACHE:
                geometry.clear()
            geometry[key] = known
    return ScoredMove(tote, dest, value, *known, existing)
