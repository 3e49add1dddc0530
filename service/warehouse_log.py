"""A warehouse as the service holds it: its registration, live state and the log it replays.

The log is the truth: every accepted change is one :class:`Entry` (an event batch, and for
an assign the decision applied after it), so that a rejected request or a restarted process
rebuilds the state by replaying it, the policies remembering each logged decision as they
did when they made it. A :class:`~olsf.service.snapshot.Snapshot` of the state every so
many entries keeps that replay to the log's tail.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from typing import Any

from olsf.service import codec, schemas, snapshot
from olsf.service.decided_ahead import DecidedAhead
from olsf.service.fallback import Policies
from olsf.service.live_state import LiveState, apply_decision, apply_event
from olsf.service.snapshot import Snapshot
from olsf.service.state_store import Lease
from olsf.simulator.domain import Decision, Instance
from olsf.simulator.events import WmsEvent


@dataclass(frozen=True, slots=True)
class Entry:
    """One change in a warehouse's log: an event batch, and for an assign the decision applied after it."""

    events: tuple[WmsEvent, ...]
    now_s: float | None = None
    decision: Decision | None = None
    source: str | None = None  # "primary" or "fallback": which policy to ask again on recovery
    primary_tried: bool = False  # a fallback after the primary ran (its memory moved): asked again too

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"events": [codec.event_to_json(e) for e in self.events]}
        if self.decision is not None:
            out.update(now_s=self.now_s, decision=codec.decision_to_json(self.decision), source=self.source)
            if self.primary_tried:
                out["primary_tried"] = True
        return out

    @staticmethod
    def from_json(data: dict[str, Any]) -> Entry:
        bodies = schemas.EventsRequest.model_validate({"request_id": "log", "events": data["events"]}).events
        events = tuple(codec.event_from_body(b) for b in bodies)
        if "decision" not in data:
            return Entry(events)
        decision = codec.decision_from_json(data["decision"])
        return Entry(events, data["now_s"], decision, data["source"], bool(data.get("primary_tried", False)))


@dataclass
class Warehouse:
    id: str
    instance: Instance
    registration: dict[str, Any]
    policies: Policies
    state: LiveState
    length: int = 0  # the store's log entries this copy holds
    base: Snapshot | None = None  # the newest snapshot (None: the registration's state)
    tail: list[Entry] = field(default_factory=list)  # the entries after ``base``
    lock: threading.Lock = field(default_factory=threading.Lock)
    events_applied: int = 0
    decisions: int = 0
    uncertain: bool = False  # a commit whose outcome is unknown: reload from the store before serving
    lease: Lease | None = None  # the store's lease while a request holds the warehouse
    snapshot_queued: bool = False  # a snapshot of it waits for the background thread
    fallback_s: float | None = None  # how long this warehouse's last fallback took (its budget's reserve)
    ahead: DecidedAhead | None = None  # the first decision, made at registration (service/decided_ahead.py)

    @property
    def generation(self) -> str:
        return self.registration.get("generation", "")

    def adopt(self, other: Warehouse) -> None:
        """Become ``other`` (the store's copy), keeping this object, its lock and its lease."""
        self.instance, self.registration, self.policies, self.state = (
            other.instance,
            other.registration,
            other.policies,
            other.state,
        )
        self.length, self.base, self.tail = other.length, other.base, other.tail
        self.events_applied, self.decisions = other.events_applied, other.decisions
        self.uncertain = False
        self.ahead = None  # made by the policies just replaced, in a state gone by

    def replay_log(self, raw_entries: list[dict[str, Any]], first_index: int = 0) -> None:
        """Apply stored log entries (JSON) after the ones held, the policies remembering each decision."""
        for i, raw in enumerate(raw_entries, first_index):
            try:
                entry = Entry.from_json(raw)
                replay(self.state, entry, self.policies)
            except Exception as exc:
                raise ValueError(f"log entry {i}: {exc}") from None
            self.logged(entry)

    def logged(self, entry: Entry) -> None:
        self.tail.append(entry)
        self.length += 1
        self.events_applied += len(entry.events)
        self.decisions += entry.decision is not None

    def fresh_state(self) -> LiveState:
        """The state as registered, before any log entry."""
        return LiveState(self.instance, order_book_closed=self.registration["order_book_closed"])

    def start_from(self, data: bytes) -> None:
        """Hold the stored snapshot's state, and the policies (just reset) its memory."""
        base, self.state = snapshot.restore(data, self.instance, self.policies)
        self.base, self.tail, self.length = base, [], base.length
        self.events_applied, self.decisions = base.events_applied, base.decisions

    def take_snapshot(self) -> Snapshot:
        """The state now as the new base: a later rebuild replays only what comes after it."""
        self.base = snapshot.take(self.state, self.policies, self.length, self.events_applied, self.decisions)
        self.tail = []
        return self.base

    def rebuild(self) -> None:
        """The state again from the newest snapshot and the log after it (after a rejected request)."""
        state = self.fresh_state() if self.base is None else snapshot.load(self.base, self.instance)
        for entry in self.tail:
            replay(state, entry)
        self.state = state


def replay(state: LiveState, entry: Entry, policies: Policies | None = None) -> None:
    for i, event in enumerate(entry.events):
        apply_event(state, event, f"events[{i}]")
    if entry.decision is not None:
        assert entry.now_s is not None  # an entry with a decision has its time
        state.now = max(state.now, entry.now_s)
        if policies is not None:  # the policies that decided remember it, so that their memory is what it was
            primary = entry.source == "primary" or entry.primary_tried  # a primary stopped at its deadline ran too
            policies.replay(state, entry.decision, primary=primary, fallback=entry.source != "primary")
        apply_decision(state, entry.decision)
