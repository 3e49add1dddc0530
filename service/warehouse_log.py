"""A warehouse as the service holds it: its registration, live state and the log it replays.

The log is the truth: every accepted change is one :class:`Entry` (an event batch, and for
an assign the decision applied after it), so that a rejected request or a restarted process
rebuilds the state by replaying it, asking the policies again so that their memory matches.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from typing import Any

from olsf.service import codec, schemas
from olsf.service.fallback import Policies
from olsf.service.live_state import LiveState, apply_decision, apply_event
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
    log: list[Entry] = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)
    events_applied: int = 0
    decisions: int = 0
    uncertain: bool = False  # a commit whose outcome is unknown: reload from the store before serving
    lease: object = None  # the store's lease while a request holds the warehouse
    fallback_s: float | None = None  # how long this warehouse's last fallback took (its budget's reserve)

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
        self.log, self.events_applied, self.decisions = other.log, other.events_applied, other.decisions
        self.uncertain = False

    def replay_log(self, raw_entries: list[dict[str, Any]], first_index: int = 0) -> None:
        """Apply stored log entries (JSON) after the ones held, asking the policies again."""
        for i, raw in enumerate(raw_entries, first_index):
            try:
                entry = Entry.from_json(raw)
                replay(self.state, entry, self.policies)
            except Exception as exc:
                raise ValueError(f"log entry {i}: {exc}") from None
            self.logged(entry)

    def logged(self, entry: Entry) -> None:
        self.log.append(entry)
        self.events_applied += len(entry.events)
        self.decisions += entry.decision is not None

    def rebuild(self) -> None:
        """The state again from the registration and the log (after a rejected request)."""
        state = LiveState(self.instance, order_book_closed=self.registration["order_book_closed"])
        for entry in self.log:
            replay(state, entry)
        self.state = state


def replay(state: LiveState, entry: Entry, policies: Policies | None = None) -> None:
    for i, event in enumerate(entry.events):
        apply_event(state, event, f"events[{i}]")
    if entry.decision is not None:
        state.now = max(state.now, entry.now_s)
        if policies is not None:  # ask the policies again, so that their memory (SKU counts) is what it was
            if policies.primary is not None and (entry.source == "primary" or entry.primary_tried):
                policies.decide_primary(state, None)
            if entry.source != "primary":
                policies.fallback.decide(state)
        apply_decision(state, entry.decision)
