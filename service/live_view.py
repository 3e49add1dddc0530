"""The replay page for a warehouse the service holds: ``GET /v1/warehouses/{id}/view``.

The service's log (the WMS's events and the decisions applied) is turned into the trace
events the replay page reads (``viewer/replay.py``), the simulator's own kinds
(``simulator/trace.py``): a robot's departure and its next event make a travel segment, a
load start and the tote loaded a load (at the station the tote was unloaded at, if it
was, else at its storage location), a tote arriving at a station or stored an unload (one
tote journey), opened orders from the decisions, an order done when its last unit is
picked. The page reloads itself every few seconds, so it
follows the shift as the WMS reports it. The warehouse's lock is held only to read where
its log ends: the entries are read from the store and the page built after it, and each
view turns only the entries logged since the one before (:class:`LiveTrace`), and the
page's data is kept dumped an event at a time (``viewer/replay.py``, ``PageData``), so a
view's page is a join of text, not a dump of the whole shift: an open view holds up no
decision, under the lock or for the GIL.

Every id and name on the page came from a client, so the page is served as
``viewer/replay.py`` renders it (data as escaped JSON, text never markup) and with headers
that keep it so: its Content-Security-Policy (nothing loads, only its own script runs, no
framing), ``nosniff``, and no caching or referrer (the URL may carry the API key).
"""

from __future__ import annotations

import contextlib
import threading
import time
from contextlib import AbstractContextManager
from typing import Any

from olsf.service.warehouse_log import Entry
from olsf.simulator import events as ev
from olsf.simulator import instance_io, trace
from olsf.simulator.domain import Instance
from olsf.viewer.replay import PageData, page_with

REFRESH_S = 5
ENTRIES_A_SLICE = 4  # log entries turned between two chances for a decision to take the GIL


class LiveTrace:
    """The trace events of one registration's log, built as the log grows: each view turns
    only the entries logged since the one before. Built outside the warehouse's lock (its
    own lock keeps two views of the warehouse from building it at once)."""

    def __init__(self, instance: Instance, policy: str, generation: str):
        self.instance, self.policy, self.generation = instance, policy, generation
        self.lock = threading.Lock()
        self.length = 0  # log entries turned into events
        self._position = {r.id: (r.x_m, r.y_m) for r in instance.robots}
        self._home = {t.id: t.loc for t in instance.totes}
        self._remaining: dict[str, int] = {o.id: sum(line.qty for line in o.lines) for o in instance.orders}
        self._departed: dict[str, tuple[float, tuple[float, float]]] = {}
        self._loading: dict[str, float] = {}
        self._at_station: dict[str, str] = {}  # a tote unloaded at a station, where it is loaded again
        self._events = trace.Events()
        self._instance_json = instance_io.to_json(instance)
        self._page = PageData(self._instance_json, policy)  # what the page draws, kept as it grows

    def _emit(self, event: trace.TraceEvent) -> None:
        self._events.add(event)
        self._page.add(event)

    def _arrive(self, robot: str, t: float) -> None:
        if robot in self._departed:
            t0, to = self._departed.pop(robot)
            self._emit(trace.Travel(robot, t0, t, self._position[robot], to))
            self._position[robot] = to

    def extend(self, raw_entries: list[dict[str, Any]], between: AbstractContextManager | None = None) -> None:
        """Turn the next stored log entries (JSON) into trace events, a slice of a few at a
        time, each slice inside ``between`` (the service's decision slot): a view that has much
        to catch up never runs beside a decision, where every onnxruntime call the decision
        makes would hand the GIL to the view for the interpreter's 5 ms; a decision waits
        for one slice at most (about a millisecond)."""
        for start in range(0, len(raw_entries), ENTRIES_A_SLICE):
            with between if between is not None else contextlib.nullcontext():
                for raw in raw_entries[start : start + ENTRIES_A_SLICE]:
                    self._add(Entry.from_json(raw))
                    self.length += 1
            time.sleep(0)  # the slot is free: a decision waiting for it goes first

    def _add(self, entry: Entry) -> None:
        emit, home, remaining, arrive = self._emit, self._home, self._remaining, self._arrive
        for e in entry.events:
            match e:
                case ev.OrderArrived(order=o):
                    remaining[o.id] = sum(line.qty for line in o.lines)
                case ev.RobotDeparted(t=t, robot=r, to=to):
                    arrive(r, t)
                    self._departed[r] = (t, (float(to[0]), float(to[1])))
                case ev.LoadStarted(t=t, robot=r) | ev.RobotWaiting(t=t, robot=r):
                    arrive(r, t)
                    self._loading.setdefault(r, t)
                case ev.ToteLoaded(t=t, robot=r, tote=tote):
                    arrive(r, t)
                    place = self._at_station.pop(tote, None) or home[tote]
                    emit(trace.Handle("load", r, tote, self._loading.pop(r, t), t, place))
                case ev.ToteArrived(t=t, robot=r, tote=tote, station=s):
                    arrive(r, t)
                    emit(trace.Handle("unload", r, tote, t, t, s))
                    self._at_station[tote] = s
                case ev.ToteStored(t=t, robot=r, tote=tote):
                    arrive(r, t)
                    emit(trace.Handle("unload", r, tote, t, t, home[tote]))
                case ev.PickStarted(t=t, station=s, picks=picks):
                    for pick in picks:
                        remaining[pick.order] = remaining.get(pick.order, 0) - pick.qty
                        if remaining[pick.order] <= 0:
                            emit(trace.OrderDone(t, pick.order, s))
                case ev.RobotIdle(t=t, robot=r, at=at):
                    arrive(r, t)
                    self._position[r] = (float(at[0]), float(at[1]))
        if entry.decision is not None:
            assert entry.now_s is not None  # an entry with a decision has its time (warehouse_log.py)
            for opened in entry.decision.open_orders:
                emit(trace.OrderOpen(entry.now_s, opened.order, opened.station))

    def trace(self) -> dict[str, Any]:
        """The events so far as ``read_trace`` gives a trace: header, events (in the format's
        order), summary."""
        header = trace.header(self._instance_json, self.policy)
        return {"header": header, "events": self._events.in_order(), "summary": {"z_final": self._page.moves}}

    def page_json(self, label: str) -> str:
        """The page's data object for the events so far (``viewer/replay.py``, ``PageData``):
        a join of what each event added, so a view costs what came since the last one."""
        return self._page.json(label, {"z_final": self._page.moves})  # a journey ends in each unload


def headers() -> dict[str, str]:
    """The HTTP headers the page is served with."""
    from olsf.viewer.replay import content_security_policy

    return {
        "Content-Security-Policy": content_security_policy() + "; frame-ancestors 'none'",
        "X-Content-Type-Options": "nosniff",
        "Cache-Control": "no-store",
        "Referrer-Policy": "no-referrer",
    }


def page(warehouse_id: str, trace: LiveTrace) -> str:
    """The page of the events so far: the same page ``olsf view`` draws of that trace."""
    html = page_with([trace.page_json(f"{warehouse_id} (live)")])
    return html.replace("<head>", f'<head>\n<meta http-equiv="refresh" content="{REFRESH_S}">', 1)
