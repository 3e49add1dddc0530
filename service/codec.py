"""Between the wire models (``schemas``) and the domain model (``olsf.simulator.domain``, ``olsf.simulator.events``).

The same plain JSON forms are what the store logs and what the remote client sends, so a
decision or an event has one JSON shape everywhere.
"""

from __future__ import annotations

from typing import Any

from olsf.service import schemas
from olsf.simulator import events as ev
from olsf.simulator.domain import (
    Decision,
    Order,
    OrderLine,
    OrderOpen,
    RobotPlan,
    Stop,
    ToteMove,
)

# ------------------------------------------------------------------ events


def order_from_body(body: schemas.ArrivedOrderBody, t: float | None = None) -> Order:
    arrival = body.arrival_s if t is None or "arrival_s" in body.model_fields_set else t
    return Order(body.id, arrival, body.priority, tuple(OrderLine(line.sku, line.qty) for line in body.lines))


def event_from_body(body) -> ev.WmsEvent:
    t = body.t
    match body.type:
        case "order_arrived":
            return ev.OrderArrived(t, order_from_body(body.order, t))
        case "order_book_closed":
            return ev.OrderBookClosed(t)
        case "robot_departed":
            return ev.RobotDeparted(t, body.robot, (body.to[0], body.to[1]))
        case "load_started":
            return ev.LoadStarted(t, body.robot, body.tote)
        case "robot_waiting":
            return ev.RobotWaiting(t, body.robot, body.tote)
        case "tote_loaded":
            return ev.ToteLoaded(t, body.robot, body.tote)
        case "tote_arrived":
            return ev.ToteArrived(t, body.robot, body.tote, body.station)
        case "tote_stored":
            return ev.ToteStored(t, body.robot, body.tote)
        case "pick_started":
            return ev.PickStarted(t, body.station, body.tote, tuple(ev.Pick(p.order, p.qty) for p in body.picks))
        case "picks_done":
            return ev.PicksDone(t, body.station, body.tote)
        case "robot_idle":
            return ev.RobotIdle(t, body.robot, (body.at[0], body.at[1]))
    raise AssertionError(body.type)  # the discriminated union admits nothing else


def event_to_json(event: ev.WmsEvent) -> dict[str, Any]:
    out: dict[str, Any] = {"type": event.type, "t": event.t}
    match event:
        case ev.OrderArrived(order=o):
            out["order"] = {
                "id": o.id,
                "arrival_s": o.arrival_s,
                "priority": o.priority,
                "lines": [{"sku": line.sku, "qty": line.qty} for line in o.lines],
            }
        case ev.RobotDeparted():
            out.update(robot=event.robot, to=list(event.to))
        case ev.RobotIdle():
            out.update(robot=event.robot, at=list(event.at))
        case ev.ToteArrived():
            out.update(robot=event.robot, tote=event.tote, station=event.station)
        case ev.LoadStarted() | ev.RobotWaiting() | ev.ToteLoaded() | ev.ToteStored():
            out.update(robot=event.robot, tote=event.tote)
        case ev.PickStarted():
            out.update(
                station=event.station, tote=event.tote, picks=[{"order": p.order, "qty": p.qty} for p in event.picks]
            )
        case ev.PicksDone():
            out.update(station=event.station, tote=event.tote)
    return out


# ------------------------------------------------------------------ decisions


def decision_to_json(decision: Decision) -> dict[str, Any]:
    return {
        "open_orders": [{"order": op.order, "station": op.station} for op in decision.open_orders],
        "tote_moves": [{"tote": m.tote, "dest": m.dest} for m in decision.tote_moves],
        "robot_plans": [{"robot": p.robot, "stops": [_stop_to_json(s) for s in p.stops]} for p in decision.robot_plans],
    }


def _stop_to_json(stop: Stop) -> dict[str, Any]:
    if isinstance(stop.place, str):
        return {"action": stop.action, "tote": stop.tote, "station": stop.place}
    return {"action": stop.action, "tote": stop.tote, "loc": list(stop.place)}


def decision_from_json(data: dict[str, Any]) -> Decision:
    return Decision(
        tuple(OrderOpen(o["order"], o["station"]) for o in data.get("open_orders", ())),
        tuple(ToteMove(m["tote"], m["dest"]) for m in data.get("tote_moves", ())),
        tuple(
            RobotPlan(p["robot"], tuple(_stop_from_json(s) for s in p["stops"])) for p in data.get("robot_plans", ())
        ),
    )


def _stop_from_json(stop: dict[str, Any]) -> Stop:
    place = stop["station"] if stop.get("station") is not None else tuple(stop["loc"])
    return Stop(stop["action"], stop["tote"], place)
