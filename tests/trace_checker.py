"""Independent checker for ``olsf-trace/1`` traces (docs/problem.md sections 2-4 and 7).

Written from the spec alone, without the simulator's code, so that it can catch the
simulator's mistakes. Units: seconds and metres; floats are compared with ``TOL``.

The trace is replayed in line order (events are sorted by start time). State changes
happen at an event's start: a load takes a tote away, an unload puts it in place, an
order opens or is done. Timing facts that line order cannot show are checked with the
times themselves: a tote is available at a place from its unload's ``t_end``, and a tote
may only be loaded away from a station at or after its last pick there has ended.

Usage: ``check_trace(path_or_lines) -> {"z_final", "retrievals", "returns", "transfers",
"orders_done"}``; the first violation raises ``TraceViolation`` with a snake_case ``rule``.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Iterator
from pathlib import Path

TOL = 1e-6
TRACE_FORMAT = "olsf-trace/1"
INSTANCE_FORMAT = "olsf-instance/1"
COUNTED = ("retrievals", "returns", "transfers")


class TraceViolation(Exception):
    """A trace breaks rule ``rule``; the message names the line and the entity ids."""

    def __init__(self, rule: str, message: str):
        super().__init__(message)
        self.rule = rule
        self.message = message


def check_trace(source: str | Path | Iterable[str]) -> dict:
    """Check a trace file (path) or an iterable of JSON lines; return the counted figures."""
    checker = None
    summary_seen = False
    for n, text in _numbered_lines(source):
        if not text.strip():
            continue
        try:
            record = json.loads(text)
        except json.JSONDecodeError as exc:
            raise TraceViolation("format", f"line {n}: rule format: not JSON ({exc})") from exc
        if checker is None:
            checker = _Checker(n, record)
        elif summary_seen:
            checker.fail(n, "format", "event after the summary line")
        elif isinstance(record, dict) and record.get("type") == "summary":
            checker.end_state(n)
            checker.summary(n, record)
            summary_seen = True
        else:
            checker.event(n, record)
    if checker is None:
        raise TraceViolation("format", "line 1: rule format: empty trace")
    if not summary_seen:
        checker.fail(n, "summary", "trace has no summary line")
    return checker.counts()


def _numbered_lines(source) -> Iterator[tuple[int, str]]:
    if isinstance(source, (str, Path)):
        with open(source, encoding="utf-8") as f:
            yield from enumerate(f, 1)
    else:
        yield from enumerate(source, 1)


def _same(a, b) -> bool:
    return len(a) == len(b) and all(abs(float(p) - float(q)) <= TOL for p, q in zip(a, b))


def _loc(value) -> tuple:
    if not (isinstance(value, list) and len(value) == 3 and all(isinstance(v, int) for v in value)):
        raise ValueError(f"loc must be [x, y, z] integers, got {value!r}")
    return tuple(value)


def _place_name(where: tuple) -> str:
    kind, key = where
    return f"storage {list(key)}" if kind == "loc" else f"{kind} {key}"


class _Checker:
    def __init__(self, n: int, header):
        if not isinstance(header, dict) or header.get("format") != TRACE_FORMAT:
            got = header.get("format") if isinstance(header, dict) else header
            self.fail(n, "format", f"first line must have format {TRACE_FORMAT!r}, got {got!r}")
        try:
            self._load_instance(header["instance"])
        except (AttributeError, KeyError, TypeError, ValueError) as exc:
            self.fail(n, "format", f"bad instance in header: {exc!r}")
        for loc, tids in self._initial_locs.items():
            if len(tids) > 1:
                self.fail(n, "location_occupied", f"totes {', '.join(tids)} share loc {list(loc)}")
        self.last_start = float("-inf")
        self.journeys = dict.fromkeys(COUNTED, 0)
        self.orders_done = 0

    def _load_instance(self, inst: dict) -> None:
        if inst.get("format", INSTANCE_FORMAT) != INSTANCE_FORMAT:
            raise ValueError(f"instance format {inst.get('format')!r} is not {INSTANCE_FORMAT!r}")
        lay, rm, sm = inst["layout"], inst["robot_model"], inst["station_model"]
        self.pitch, self.level_h = float(lay["pitch_m"]), float(lay["level_height_m"])
        self.capacity = int(rm["capacity"])
        self.v_floor, self.v_vert = float(rm["v_floor_mps"]), float(rm["v_vertical_mps"])
        self.t_handle, self.t_unit = float(rm["t_handle_s"]), float(sm["t_pick_unit_s"])
        self.stations = {
            s["id"]: {
                "pos": (float(s["x_m"]), float(s["y_m"])),
                "slots": int(s["slots"]),
                "buffer": int(s["buffer"]),
                "totes": set(),
                "open": set(),
                "picker_free": float("-inf"),
            }
            for s in lay["stations"]
        }
        self.robots = {
            r["id"]: {"pos": (float(r["x_m"]), float(r["y_m"])), "free_at": float("-inf"), "aboard": {}}
            for r in inst["robots"]
        }
        self.totes, self.stored, self._initial_locs = {}, {}, {}
        for t in inst["totes"]:
            loc = _loc(t["loc"])
            self.totes[t["id"]] = {
                "sku": t["sku"],
                "qty": t["qty"],
                "where": ("loc", loc),
                "since": float("-inf"),
                "last_pick_end": float("-inf"),
            }
            self.stored[loc] = t["id"]
            self._initial_locs.setdefault(loc, []).append(t["id"])
        self.orders = {}
        for o in inst["orders"]:
            demand: dict = {}
            for line in o["lines"]:
                demand[line["sku"]] = demand.get(line["sku"], 0) + line["qty"]
            self.orders[o["id"]] = {
                "arrival": float(o["arrival_s"]),
                "left": demand,
                "state": "pending",
                "station": None,
                "last_pick_end": float("-inf"),
            }
        self.lb_z = self._lower_bound(inst)

    def _lower_bound(self, inst: dict) -> int:
        demand: dict = {}
        for o in self.orders.values():
            for sku, qty in o["left"].items():
                demand[sku] = demand.get(sku, 0) + qty
        fewest = 0
        for sku, need in demand.items():
            stock = sorted((t["qty"] for t in inst["totes"] if t["sku"] == sku), reverse=True)
            covered = 0
            for qty in stock:
                if covered >= need:
                    break
                covered, fewest = covered + qty, fewest + 1
        return 2 * fewest

    # -- helpers ---------------------------------------------------------------------
    def fail(self, n: int, rule: str, detail: str):
        raise TraceViolation(rule, f"line {n}: rule {rule}: {detail}")

    def _entity(self, n: int, table: dict, kind: str, eid):
        if eid not in table:
            self.fail(n, "unknown_id", f"unknown {kind} {eid!r}")
        return table[eid]

    def counts(self) -> dict:
        return {"z_final": sum(self.journeys.values()), **self.journeys, "orders_done": self.orders_done}

    # -- dispatch and ordering -------------------------------------------------------
    def event(self, n: int, ev) -> None:
        handlers = {
            "order_open": self.order_open,
            "order_done": self.order_done,
            "travel": self.travel,
            "load": self.load,
            "unload": self.unload,
            "pick": self.pick,
        }
        if not isinstance(ev, dict) or ev.get("type") not in handlers:
            self.fail(n, "format", f"unknown event {ev!r}")
        try:
            start = float(ev["t"] if "t" in ev else ev["t_start"])
            if start < self.last_start - TOL:
                self.fail(n, "sorted", f"event starts at {start} before the previous one ({self.last_start})")
            self.last_start = max(self.last_start, start)
            handlers[ev["type"]](n, ev)
        except (AttributeError, KeyError, TypeError, ValueError) as exc:
            self.fail(n, "format", f"malformed {ev.get('type')} event: {exc!r}")

    # -- robots: robot_position, robot_overlap, travel_time, handle_time -------------
    def _robot_action(self, n: int, ev: dict):
        rid = ev["robot"]
        robot = self._entity(n, self.robots, "robot", rid)
        t0, t1 = float(ev["t_start"]), float(ev["t_end"])
        if t0 < robot["free_at"] - TOL:
            self.fail(
                n,
                "robot_overlap",
                f"robot {rid} starts {ev['type']} at {t0} before its previous action ends at {robot['free_at']}",
            )
        robot["free_at"] = t1
        return rid, robot, t0, t1

    def travel(self, n: int, ev: dict) -> None:
        rid, robot, t0, t1 = self._robot_action(n, ev)
        src, dst = tuple(map(float, ev["from"])), tuple(map(float, ev["to"]))
        if len(src) != 2 or len(dst) != 2:
            raise ValueError("from/to must be [x_m, y_m]")
        if not _same(src, robot["pos"]):
            self.fail(n, "robot_position", f"robot {rid} travels from {list(src)} but is at {list(robot['pos'])}")
        need = (abs(dst[0] - src[0]) + abs(dst[1] - src[1])) / self.v_floor
        if t1 - t0 < need - TOL:
            self.fail(n, "travel_time", f"robot {rid} travel lasts {t1 - t0:.6g} s < {need:.6g} s")
        robot["pos"] = dst

    def _handling(self, n: int, ev: dict):
        """Common part of load/unload: ids, position and duration; returns the place."""
        rid, robot, t0, t1 = self._robot_action(n, ev)
        tid = ev["tote"]
        tote = self._entity(n, self.totes, "tote", tid)
        if (ev.get("loc") is None) == (ev.get("station") is None):
            raise ValueError("load/unload needs exactly one of 'loc' and 'station'")
        if ev.get("loc") is not None:
            loc = _loc(ev["loc"])
            place, point = ("loc", loc), (loc[0] * self.pitch, loc[1] * self.pitch)
            need = self.t_handle + 2 * loc[2] * self.level_h / self.v_vert
        else:
            station = self._entity(n, self.stations, "station", ev["station"])
            place, point, need = ("station", ev["station"]), station["pos"], self.t_handle
        if not _same(robot["pos"], point):
            self.fail(
                n,
                "robot_position",
                f"robot {rid} at {list(robot['pos'])} cannot {ev['type']} "
                f"tote {tid} at {_place_name(place)} (floor point {list(point)})",
            )
        if t1 - t0 < need - TOL:
            self.fail(n, "handle_time", f"robot {rid} {ev['type']} of tote {tid} lasts {t1 - t0:.6g} s < {need:.6g} s")
        return rid, robot, tid, tote, place, t0, t1

    # -- totes: tote_location, location_occupied, capacity, station_buffer, journeys --
    def load(self, n: int, ev: dict) -> None:
        rid, robot, tid, tote, place, t0, _ = self._handling(n, ev)
        if tote["where"] != place:
            self.fail(
                n,
                "tote_location",
                f"robot {rid} loads tote {tid} at {_place_name(place)} but it is at {_place_name(tote['where'])}",
            )
        if t0 < tote["since"] - TOL:
            self.fail(n, "tote_location", f"tote {tid} loaded at {t0} before its unload there ends at {tote['since']}")
        if place[0] == "station":
            if t0 < tote["last_pick_end"] - TOL:
                self.fail(
                    n,
                    "pick",
                    f"tote {tid} loaded away from station {place[1]} at {t0} "
                    f"before its pick ends at {tote['last_pick_end']}",
                )
            self.stations[place[1]]["totes"].discard(tid)
        else:
            del self.stored[place[1]]
        robot["aboard"][tid] = place
        tote["where"] = ("robot", rid)
        if len(robot["aboard"]) > self.capacity:
            self.fail(n, "capacity", f"robot {rid} carries {len(robot['aboard'])} totes > capacity {self.capacity}")

    def unload(self, n: int, ev: dict) -> None:
        rid, robot, tid, tote, place, _, t1 = self._handling(n, ev)
        if tote["where"] != ("robot", rid):
            self.fail(n, "tote_location", f"robot {rid} unloads tote {tid} which is at {_place_name(tote['where'])}")
        if place[0] == "loc":
            if place[1] in self.stored:
                self.fail(
                    n,
                    "location_occupied",
                    f"tote {tid} unloaded at {_place_name(place)} which holds tote {self.stored[place[1]]}",
                )
            self.stored[place[1]] = tid
        else:
            station = self.stations[place[1]]
            station["totes"].add(tid)
            if len(station["totes"]) > station["buffer"]:
                self.fail(
                    n,
                    "station_buffer",
                    f"station {place[1]} holds {len(station['totes'])} totes > buffer {station['buffer']}",
                )
        tote["where"], tote["since"] = place, t1
        self._journey(n, tid, robot["aboard"].pop(tid), place)

    def _journey(self, n: int, tid: str, origin: tuple, dest: tuple) -> None:
        if origin[0] == "loc" and dest[0] == "loc":
            self.fail(n, "journey_kind", f"tote {tid} moved storage -> storage ({list(origin[1])} -> {list(dest[1])})")
        if origin == dest:
            self.fail(n, "journey_kind", f"tote {tid} moved from station {origin[1]} to itself")
        kind = "retrievals" if origin[0] == "loc" else "returns" if dest[0] == "loc" else "transfers"
        self.journeys[kind] += 1

    # -- orders and picks: order_open, slots, pick, picker_overlap, pick_time, order_done
    def order_open(self, n: int, ev: dict) -> None:
        oid, sid, t = ev["order"], ev["station"], float(ev["t"])
        order = self._entity(n, self.orders, "order", oid)
        station = self._entity(n, self.stations, "station", sid)
        if order["state"] != "pending":
            self.fail(n, "order_open", f"order {oid} opened again (it is {order['state']})")
        if t < order["arrival"] - TOL:
            self.fail(n, "order_open", f"order {oid} opened at {t} before it arrives at {order['arrival']}")
        station["open"].add(oid)
        order["state"], order["station"] = "open", sid
        if len(station["open"]) > station["slots"]:
            self.fail(n, "slots", f"station {sid} has {len(station['open'])} open orders > slots {station['slots']}")

    def pick(self, n: int, ev: dict) -> None:
        sid, tid, oid, sku, qty = ev["station"], ev["tote"], ev["order"], ev["sku"], ev["qty"]
        station = self._entity(n, self.stations, "station", sid)
        tote = self._entity(n, self.totes, "tote", tid)
        order = self._entity(n, self.orders, "order", oid)
        t0, t1 = float(ev["t_start"]), float(ev["t_end"])
        if t0 < station["picker_free"] - TOL:
            self.fail(
                n,
                "picker_overlap",
                f"station {sid} pick of tote {tid} starts at {t0} "
                f"before the previous pick ends at {station['picker_free']}",
            )
        station["picker_free"] = max(station["picker_free"], t1)
        if tote["where"] != ("station", sid):
            self.fail(n, "pick", f"tote {tid} picked at station {sid} but is at {_place_name(tote['where'])}")
        if t0 < tote["since"] - TOL:
            self.fail(n, "pick", f"pick of tote {tid} at {t0} before its unload ends at {tote['since']}")
        if order["state"] != "open" or order["station"] != sid:
            self.fail(
                n, "pick", f"order {oid} is not open at station {sid} ({order['state']}, station {order['station']})"
            )
        if sku != tote["sku"] or sku not in order["left"]:
            self.fail(n, "pick", f"sku {sku!r} is not tote {tid}'s sku {tote['sku']!r} or not a line of order {oid}")
        if not (isinstance(qty, int) and qty > 0):
            self.fail(n, "pick", f"pick qty {qty!r} must be a positive integer")
        if qty > tote["qty"] or qty > order["left"][sku]:
            self.fail(
                n,
                "pick",
                f"pick of {qty} x {sku} exceeds tote {tid}'s {tote['qty']} left "
                f"or order {oid}'s {order['left'][sku]} left",
            )
        if t1 - t0 < qty * self.t_unit - TOL:
            self.fail(
                n, "pick_time", f"pick of {qty} units from tote {tid} lasts {t1 - t0:.6g} s < {qty * self.t_unit:.6g} s"
            )
        tote["qty"] -= qty
        order["left"][sku] -= qty
        tote["last_pick_end"] = max(tote["last_pick_end"], t1)
        order["last_pick_end"] = max(order["last_pick_end"], t1)

    def order_done(self, n: int, ev: dict) -> None:
        oid, sid, t = ev["order"], ev["station"], float(ev["t"])
        order = self._entity(n, self.orders, "order", oid)
        station = self._entity(n, self.stations, "station", sid)
        if order["state"] != "open" or order["station"] != sid:
            self.fail(
                n,
                "order_done",
                f"order {oid} done at station {sid} but it is {order['state']} (station {order['station']})",
            )
        missing = {sku: q for sku, q in order["left"].items() if q > 0}
        if missing:
            self.fail(n, "order_done", f"order {oid} done with demand left {missing}")
        if t < order["last_pick_end"] - TOL:
            self.fail(n, "order_done", f"order {oid} done at {t} before its last pick ends at {order['last_pick_end']}")
        station["open"].discard(oid)
        order["state"] = "done"
        self.orders_done += 1

    # -- end of trace: end_state, summary --------------------------------------------
    def end_state(self, n: int) -> None:
        undone = sorted(oid for oid, o in self.orders.items() if o["state"] != "done")
        if undone:
            self.fail(n, "end_state", f"orders not done at the end: {', '.join(undone)}")
        astray = sorted(f"{tid} ({_place_name(t['where'])})" for tid, t in self.totes.items() if t["where"][0] != "loc")
        if astray:
            self.fail(n, "end_state", f"totes not stored at the end: {', '.join(astray)}")

    def summary(self, n: int, record: dict) -> None:
        counted = self.counts()
        for key in ("z_final", *COUNTED, "lb_z"):
            if key not in record:
                self.fail(n, "summary", f"summary lacks {key!r}")
        for key in ("z_final", *COUNTED):
            if record[key] != counted[key]:
                self.fail(n, "summary", f"summary {key} = {record[key]!r} but the trace has {counted[key]}")
        if record["lb_z"] != self.lb_z:
            self.fail(n, "summary", f"summary lb_z = {record['lb_z']!r} but the instance gives {self.lb_z}")
        if counted["z_final"] < self.lb_z:
            self.fail(n, "summary", f"z_final {counted['z_final']} < lb_z {self.lb_z}")
