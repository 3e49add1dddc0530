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
import functools
import hashlib
import json
import re
import time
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


def replay_data(trace: dict[str, Any], label: str) -> dict[str, Any]:
    """What the page draws, for one trace."""
    inst = trace["header"]["instance"]
    events = trace["events"]
    robots = [r["id"] for r in inst["robots"]]
    index = {r: i for i, r in enumerate(robots)}
    segments = []  # robot, t0, t1, x0, y0, x1, y1
    busy = []  # robot, t0, t1, kind (0 travel, 1 load, 2 unload)
    carried = []  # robot, t, +1 / -1
    moves = []  # t at which a tote journey ends (an unload)
    at_station = []  # station index, t, +1 / -1
    stations = [s["id"] for s in inst["layout"]["stations"]]
    sidx = {s: i for i, s in enumerate(stations)}
    opened, done = [], []
    pitch = inst["layout"]["pitch_m"]
    level_h = inst["layout"]["level_height_m"]
    for e in events:
        match e:
            case fmt.Travel():
                r = index[e.robot]
                segments.append([r, e.t_start, e.t_end, *e.origin, *e.to])
                busy.append([r, e.t_start, e.t_end, 0])
            case fmt.Handle():
                r, load = index[e.robot], e.type == "load"
                busy.append([r, e.t_start, e.t_end, 1 if load else 2])
                carried.append([r, e.t_end, 1 if load else -1])
                if not load:
                    moves.append(e.t_end)
                if e.station is not None:
                    at_station.append([sidx[e.station], e.t_end, -1 if load else 1])
            case fmt.OrderOpen():
                opened.append([e.t, sidx[e.station]])
            case fmt.OrderDone():
                done.append([e.t, sidx[e.station]])
    end = max([s[2] for s in segments] + [b[2] for b in busy] + [d[0] for d in done] + [1.0])
    return {
        "label": label,
        "policy": trace["header"].get("policy", "?"),
        "name": inst["name"],
        "system": inst["system"],
        "bays": inst["layout"]["bays"],
        "aisles": inst["layout"]["aisles"],
        "levels": inst["layout"]["levels"],
        "pitch": pitch,
        "levelHeight": level_h,
        "stations": [[s["id"], s["x_m"], s["y_m"], s["slots"]] for s in inst["layout"]["stations"]],
        "robots": robots,
        "start": [[r["x_m"], r["y_m"]] for r in inst["robots"]],
        "segments": segments,
        "busy": busy,
        "carried": sorted(carried, key=lambda c: c[1]),
        "moves": sorted(moves),
        "atStation": sorted(at_station, key=lambda a: a[1]),
        "opened": sorted(opened),
        "done": sorted(done),
        "lb": trace["summary"].get("lb_z"),
        "z": trace["summary"].get("z_final", len(moves)),
        "end": end,
    }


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


#: items of a list dumped by one call (``json_for_html``)
CHUNK = 500


def _pieces(data: Any):
    """``json.dumps(data, separators=(",", ":"))`` in pieces (the same text): a long list a
    chunk at a time, the thread giving way between chunks, so that the service's live view
    never holds the GIL (and a decision waiting for it) for one dump of the whole page."""
    if isinstance(data, dict):
        yield "{"
        for k, (key, value) in enumerate(data.items()):
            yield ("," if k else "") + json.dumps(key) + ":"
            yield from _pieces(value)
        yield "}"
    elif isinstance(data, list) and len(data) > CHUNK:
        yield "["
        for start in range(0, len(data), CHUNK):  # "[a,b]"[1:-1] is "a,b"
            yield ("," if start else "") + json.dumps(data[start : start + CHUNK], separators=(",", ":"))[1:-1]
            time.sleep(0)
        yield "]"
    elif isinstance(data, list):
        yield "["
        for k, item in enumerate(data):
            yield ("," if k else "")
            yield from _pieces(item)
        yield "]"
    else:
        yield json.dumps(data, separators=(",", ":"))


def json_for_html(data: Any) -> str:
    """JSON that cannot end the element it is in: ``<``, ``>`` and ``&`` as ``\\u`` escapes."""
    text = "".join(_pieces(data))
    return text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


def render(traces: list[tuple[dict[str, Any], str]]) -> str:
    """The page for (trace, label) pairs, as ``read_trace`` gives a trace."""
    data = [replay_data(t, label) for t, label in traces]
    policy = f'<meta http-equiv="Content-Security-Policy" content="{content_security_policy()}">'
    html = PAGE.read_text().replace("<head>", f"<head>\n{policy}", 1)
    return html.replace("/*DATA*/null", json_for_html(data), 1)
