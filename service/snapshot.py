"""A warehouse's live state and its policies' memory at one point of its log, as bytes.

Recovery and a rejected request start from the newest snapshot and replay only the log
after it. The state is pickled without the registration's instance (the snapshot loads
against the registration it was taken under, which holds it). Loading accepts the classes
of the live state and nothing else, so a snapshot read from a shared Redis cannot run code.
"""

from __future__ import annotations

import gc
import io
import operator
import pickle
from dataclasses import dataclass

from olsf.service.fallback import Policies
from olsf.service.live_state import LiveState
from olsf.simulator.domain import Instance
from olsf.simulator.state import ToteState

#: 2: the state keeps the transitions' indexes (per-station versions, open SKUs, the pending line);
#: 3: and the count of stored totes being fetched (an older snapshot is not used: the log is replayed)
FORMAT = "olsf-snapshot/3"

#: a tote's fields, in the order of a snapshot's rows (thousands of totes: rows of plain
#: values pickle about ten times faster than the objects)
_TOTE_FIELDS = ToteState.__slots__
_tote_row = operator.attrgetter(*_TOTE_FIELDS)

#: the modules whose classes a snapshot may hold (the live state's), and the builtins it uses
_ALLOWED_MODULES = ("olsf.simulator.domain", "olsf.simulator.state", "olsf.service.live_state")
_ALLOWED = {("collections", "deque"), ("builtins", "set"), ("builtins", "frozenset")}


class SnapshotError(ValueError):
    pass


@dataclass(frozen=True, slots=True)
class Snapshot:
    length: int  # the log entries it includes (the first ``length``)
    events_applied: int
    decisions: int
    data: bytes  # what the store keeps: the above, the state and the policies' memory


def take(state: LiveState, policies: Policies, length: int, events_applied: int, decisions: int) -> Snapshot:
    """The state and the policies' memory after the first ``length`` log entries."""
    collecting = gc.isenabled()
    gc.disable()  # the rows are thousands of new objects: collections would scan the whole live state
    try:
        fields = {k: v for k, v in vars(state).items() if k != "instance"}  # the registration has it
        fields["totes"] = list(map(_tote_row, state.totes.values()))
        counts = {"length": length, "events_applied": events_applied, "decisions": decisions}
        data = {"format": FORMAT, **counts, "state": fields, "memory": policies.memory()}
        return Snapshot(length, events_applied, decisions, pickle.dumps(data, protocol=5))
    finally:
        if collecting:
            gc.enable()


class _Unpickler(pickle.Unpickler):
    def find_class(self, module: str, name: str):
        if module in _ALLOWED_MODULES or (module, name) in _ALLOWED:
            return super().find_class(module, name)
        raise SnapshotError(f"a snapshot may not hold {module}.{name}")


def _read(data: bytes) -> dict:
    try:
        content = _Unpickler(io.BytesIO(data)).load()
    except SnapshotError:
        raise
    except Exception as exc:
        raise SnapshotError(f"the snapshot cannot be read ({type(exc).__name__}: {exc})") from None
    if not isinstance(content, dict) or content.get("format") != FORMAT:
        raise SnapshotError(f"not an {FORMAT} snapshot")
    return content


def restore(data: bytes, instance: Instance, policies: Policies | None = None) -> tuple[Snapshot, LiveState]:
    """A stored snapshot (read once): its counts and its state; ``policies`` (just reset
    for ``instance``) get its memory. SnapshotError if it cannot be read."""
    content = _read(data)
    snapshot = Snapshot(content["length"], content["events_applied"], content["decisions"], data)
    return snapshot, _state(content, instance, policies)


def load(snapshot: Snapshot, instance: Instance, policies: Policies | None = None) -> LiveState:
    """The state the snapshot holds; ``policies`` (just reset for ``instance``) get its memory."""
    return _state(_read(snapshot.data), instance, policies)


def _state(content: dict, instance: Instance, policies: Policies | None) -> LiveState:
    state = LiveState.__new__(LiveState)
    vars(state).update(content["state"], instance=instance, totes=_totes(content["state"]["totes"]))
    if policies is not None:
        policies.restore(content["memory"])
    return state


def _totes(rows: list[tuple]) -> dict[str, ToteState]:
    totes = {}
    for row in rows:
        tote = ToteState.__new__(ToteState)
        for name, value in zip(_TOTE_FIELDS, row, strict=True):
            setattr(tote, name, value)
        totes[tote.id] = tote
    return totes
