"""``olsf view TRACE.jsonl [TRACE2.jsonl] --out replay.html``: a shift you can watch.

One self-contained HTML file (script and style inline, no network, opens from disk): the
floor (or the rack face, for ``exotec``) with stations and robots moving, the totes each
carries, station queues; play/pause, speed and a time slider; beside it, charts over time
of tote moves so far (with the lower bound), open orders, busy robots and totes at
stations, and a robot timeline of trips. Two traces of the same instance replay side by
side on one clock, their charts on one axis.

The page gets compact arrays computed here from the trace (``olsf-trace/1``,
docs/problem.md section 7), read as the typed events of ``simulator/trace.py`` that the
simulator and the service's live view write: robot segments, tote journeys, order opens
and completions.

Anything in a trace may be hostile (the service's live view draws what a WMS registered):
the data goes into a JSON element of its own with ``<``, ``>`` and ``&`` escaped, so no id
or name can close it, and the page's script puts text into the page, never markup. A
Content-Security-Policy allows the page's own script and style only (by their hashes), so
a script that did get in would not run.
"""

from __future__ import annotations

import base64
import bisect
import functools
import hashlib
import json
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from olsf.simulator import trace as fmt
from olsf.simulator.trace import TraceError

PAGE = Path(__file__).with_name("replay.html")


def read_trace(path: str | Path) -> dict[str, Any]:
    """The trace's header, events (typed, ``simulator/trace.py``) and summary."""
    path = Path(path)
    try:
        lines = path.read_text().splitlines()
    except OSError as exc:
        raise TraceError(f"{path}: {exc.strerror or exc}") from None
    try:
        records = [json.loads(line) for line in lines if line.strip()]
    except json.JSONDecodeError as exc:
        raise TraceError(f"{path}: line {exc.lineno}: not JSON ({exc.msg})") from None
    if not records or not isinstance(records[0], dict) or records[0].get("format") != fmt.TRACE_FORMAT:
        raise TraceError(f"{path}: not an {fmt.TRACE_FORMAT} file (its first line names the format)")
    last = records[-1]
    summary = last if isinstance(last, dict) and last.get("type") == "summary" else {}
    events = [
        fmt.event_from_json(r, f"{path}: line {n}")
        for n, r in enumerate(records[1:], start=2)
        if not (isinstance(r, dict) and r.get("type") == "summary")
    ]
    return {"header": records[0], "events": events, "summary": summary}


#: the page's arrays, in its key order, after the static part
ARRAYS = ("segments", "busy", "carried", "moves", "atStation", "opened", "done")


def _dump(value: Any) -> str:
    """Compact JSON that cannot end the element it is in: ``<``, ``>`` and ``&`` as ``\\u`` escapes."""
    text = json.dumps(value, separators=(",", ":"))
    return text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


def _numbers(item: float | list[float]) -> str:
    """``json.dumps(item, separators=(",", ":"))`` of a number or a list of them (the arrays'
    items, numbers only: nothing to escape), five times faster: a finite float's or an int's
    JSON is its ``repr``, and every time and place in a trace is finite (``trace.py`` reads
    none that is not)."""
    return "[" + ",".join(map(repr, item)) + "]" if isinstance(item, list) else repr(item)


class PageData:
    """What the page draws for one trace, built an event at a time: the static part (the
    layout, stations, robots) dumped once, and each array item dumped as its event comes and
    kept in the page's order. A live view that grew by a few events since its last page
    dumps only those, and its page is a join of what is kept: no dump of the whole shift
    that would hold the GIL (and a decision waiting for it) for a tenth of a second.

    The order is the format's (by start time, ties in the order added: ``trace.Events``);
    ``carried``, ``moves`` and ``atStation`` by the time of the hand-over, ``opened`` and
    ``done`` by time and station."""

    def __init__(self, instance: dict[str, Any], policy: str):
        layout = instance["layout"]
        self._robot = {r["id"]: i for i, r in enumerate(instance["robots"])}
        self._station = {s["id"]: i for i, s in enumerate(layout["stations"])}
        static = {
            "policy": policy,
            "name": instance["name"],
            "system": instance["system"],
            "bays": layout["bays"],
            "aisles": layout["aisles"],
            "levels": layout["levels"],
            "pitch": layout["pitch_m"],
            "levelHeight": layout["level_height_m"],
            "stations": [[s["id"], s["x_m"], s["y_m"], s["slots"]] for s in layout["stations"]],
            "robots": list(self._robot),
            "start": [[r["x_m"], r["y_m"]] for r in instance["robots"]],
        }
        self._static = ",".join(_dump(k) + ":" + _dump(v) for k, v in static.items())
        self._keys: dict[str, list[tuple]] = {name: [] for name in ARRAYS}  # sorted, beside the texts
        self._texts: dict[str, list[str]] = {name: [] for name in ARRAYS}
        self._added = 0
        self.moves = 0  # tote journeys ended (unloads)
        self.end = 1.0  # the last time drawn

    def _put(self, name: str, key: tuple, item: Any) -> None:
        keys = self._keys[name]
        i = len(keys) if not keys or keys[-1] <= key else bisect.bisect(keys, key)  # most come last
        keys.insert(i, key)
        self._texts[name].insert(i, _numbers(item))

    def _of(self, known: dict[str, int], name: str) -> int:
        """The index of a robot or a station; an id the instance lacks is a TraceError (a
        hand-made or hostile trace file), not a KeyError."""
        try:
            return known[name]
        except KeyError:
            kind = "robot" if known is self._robot else "station"
            raise TraceError(f"an event names {kind} {name!r}, which is not in the trace's instance") from None

    def add(self, e: fmt.TraceEvent) -> None:
        order = (e.start, self._added)
        self._added += 1
        match e:
            case fmt.Travel():
                r = self._of(self._robot, e.robot)
                self._put("segments", order, [r, e.t_start, e.t_end, *e.origin, *e.to])
                self._put("busy", order, [r, e.t_start, e.t_end, 0])
                self.end = max(self.end, float(e.t_end))
            case fmt.Handle():
                r, load = self._of(self._robot, e.robot), e.type == "load"
                handed = (e.t_end, *order)
                self._put("busy", order, [r, e.t_start, e.t_end, 1 if load else 2])
                self._put("carried", handed, [r, e.t_end, 1 if load else -1])
                if not load:
                    self._put("moves", handed, e.t_end)
                    self.moves += 1
                if e.station is not None:
                    self._put("atStation", handed, [self._of(self._station, e.station), e.t_end, -1 if load else 1])
                self.end = max(self.end, float(e.t_end))
            case fmt.OrderOpen():
                s = self._of(self._station, e.station)
                self._put("opened", (e.t, s, *order), [e.t, s])
            case fmt.OrderDone():
                s = self._of(self._station, e.station)
                self._put("done", (e.t, s, *order), [e.t, s])
                self.end = max(self.end, float(e.t))

    def json(self, label: str, summary: dict[str, Any]) -> str:
        """The page's data object for this trace, escaped for the page (``summary``: the
        trace's, for the lower bound and the tote moves)."""
        arrays = ",".join(_dump(name) + ":[" + ",".join(self._texts[name]) + "]" for name in ARRAYS)
        tail = {"lb": summary.get("lb_z"), "z": summary.get("z_final", self.moves), "end": self.end}
        return (
            "{" + _dump("label") + ":" + _dump(label) + "," + self._static + "," + arrays + ","
            + ",".join(_dump(k) + ":" + _dump(v) for k, v in tail.items()) + "}"
        )  # fmt: skip


def page_data(trace: dict[str, Any]) -> PageData:
    """The page's data for a trace as ``read_trace`` gives it."""
    data = PageData(trace["header"]["instance"], trace["header"].get("policy", "?"))
    for e in trace["events"]:
        data.add(e)
    return data


def replay_data(trace: dict[str, Any], label: str) -> dict[str, Any]:
    """What the page draws, for one trace, as an object (the page holds its JSON)."""
    return json.loads(page_data(trace).json(label, trace["summary"]))


def write_replay(traces: Sequence[str | Path], out: str | Path) -> Path:
    if not 1 <= len(traces) <= 2:
        raise TraceError("give one trace, or two of the same instance to compare")
    loaded = [read_trace(t) for t in traces]
    if len(loaded) == 2:
        a, b = (t["header"]["instance"] for t in loaded)
        if (a["name"], a["system"], a["seed"]) != (b["name"], b["system"], b["seed"]):
            raise TraceError(
                f"the two traces are of different instances ({a['name']} {a['system']} seed {a['seed']} and "
                f"{b['name']} {b['system']} seed {b['seed']}); side by side needs the same one"
            )
    out = Path(out)
    out.write_text(render([(t, Path(p).stem) for t, p in zip(loaded, traces)]))
    return out


@functools.cache
def content_security_policy() -> str:
    """The page's policy: nothing loads, and only its own inline script and style run."""
    page = PAGE.read_text()

    def sha256(tag: str) -> str:
        (body,) = re.findall(rf"<{tag}>(.*?)</{tag}>", page, flags=re.S)  # the one inline block of each
        return "'sha256-" + base64.b64encode(hashlib.sha256(body.encode()).digest()).decode() + "'"

    return (
        f"default-src 'none'; script-src {sha256('script')}; style-src {sha256('style')}; "
        "img-src 'none'; base-uri 'none'; form-action 'none'"
    )


def render(traces: list[tuple[dict[str, Any], str]]) -> str:
    """The page for (trace, label) pairs, as ``read_trace`` gives a trace."""
    return page_with([page_data(t).json(label, t["summary"]) for t, label in traces])


def page_with(data: list[str]) -> str:
    """The page holding these traces' data objects (``PageData.json``)."""
    policy = f'<meta http-equiv="Content-Security-Policy" content="{content_security_policy()}">'
    return _template().replace("<head>", f"<head>\n{policy}", 1).replace("/*DATA*/null", "[" + ",".join(data) + "]", 1)


@functools.cache
def _template() -> str:
    return PAGE.read_text()
