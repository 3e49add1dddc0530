"""Between protobuf messages (``olsf.v1``) and the JSON forms of the wire models (``schemas``).

The gRPC servicer turns a request message into the dict that REST would have received and
validates it with the same pydantic model; the remote client does the reverse. Only the
enums, the event ``oneof`` and the stop's place differ between the two forms.
"""

from __future__ import annotations

from typing import Any

from google.protobuf.json_format import MessageToDict, ParseDict

from olsf.v1 import decision_pb2 as pb

SYSTEMS = {"SYSTEM_HAI": "hai", "SYSTEM_EXOTEC": "exotec"}
ACTIONS = {"STOP_ACTION_LOAD": "load", "STOP_ACTION_UNLOAD": "unload"}
REASONS = {
    "FALLBACK_REASON_DEADLINE": "deadline",
    "FALLBACK_REASON_MODEL_MISSING": "model-missing",
    "FALLBACK_REASON_MODEL_ERROR": "model-error",
    "FALLBACK_REASON_INFEASIBLE": "infeasible",
}


def _inverse(mapping: dict[str, str]) -> dict[str, str]:
    return {v: k for k, v in mapping.items()}


def to_dict(message) -> dict[str, Any]:
    return MessageToDict(message, preserving_proto_field_name=True, always_print_fields_with_no_presence=True)


# ------------------------------------------------------------------ requests, message -> JSON


def _event(data: dict[str, Any]) -> dict[str, Any]:
    if len(data) != 1:
        return {}  # no kind set: validation names events[i].type
    ((kind, body),) = data.items()
    return {"type": kind, **body}


def _instance(data: dict[str, Any]) -> dict[str, Any]:
    data = dict(data)
    if not data.get("format"):
        data.pop("format", None)
    system = data.get("system")  # the enum's name (protobuf's JSON form), or absent
    data["system"] = SYSTEMS.get(system, system) if isinstance(system, str) else system
    return data


def register_request(msg: pb.RegisterWarehouseRequest) -> dict[str, Any]:
    data = to_dict(msg)
    data.pop("warehouse_id")
    data["instance"] = _instance(data["instance"]) if msg.HasField("instance") else None
    data["policy"] = msg.policy or None  # proto3's empty string: not given
    return data


def events_request(msg) -> dict[str, Any]:
    data = to_dict(msg)
    data.pop("warehouse_id")
    data["events"] = [_event(e) for e in data["events"]]
    return data


# ------------------------------------------------------------------ responses, JSON -> message


def _decision_in(decision: dict[str, Any]) -> dict[str, Any]:
    plans = []
    for plan in decision["robot_plans"]:
        stops = []
        for stop in plan["stops"]:
            out = {"action": _inverse(ACTIONS)[stop["action"]], "tote": stop["tote"]}
            if stop.get("station") is not None:
                out["station"] = stop["station"]
            else:
                out["loc"] = stop["loc"]
            stops.append(out)
        plans.append({"robot": plan["robot"], "stops": stops})
    return {**decision, "robot_plans": plans}


def _summary_in(summary: dict[str, Any]) -> dict[str, Any]:
    return {**summary, "system": _inverse(SYSTEMS)[summary["system"]]}


def assign_response(data: dict[str, Any]) -> pb.AssignResponse:
    data = dict(data, decision=_decision_in(data["decision"]))
    reason = data.pop("fallback_reason")
    data["fallback_reason"] = _inverse(REASONS)[reason] if reason else "FALLBACK_REASON_UNSPECIFIED"
    return ParseDict(data, pb.AssignResponse())


def summary_response(data: dict[str, Any]) -> pb.WarehouseSummary:
    return ParseDict(_summary_in(data), pb.WarehouseSummary())


def register_response(data: dict[str, Any]) -> pb.RegisterWarehouseResponse:
    return ParseDict(dict(data, summary=_summary_in(data["summary"])), pb.RegisterWarehouseResponse())


def events_response(data: dict[str, Any]) -> pb.ReportEventsResponse:
    return ParseDict(dict(data, summary=_summary_in(data["summary"])), pb.ReportEventsResponse())


# ------------------------------------------------------------------ client side


def instance_message(instance: dict[str, Any]) -> pb.Instance:
    return ParseDict(
        {**instance, "system": _inverse(SYSTEMS)[instance["system"]]}, pb.Instance(), ignore_unknown_fields=True
    )


def event_message(event: dict[str, Any]) -> pb.Event:
    body = {k: v for k, v in event.items() if k != "type"}
    return ParseDict({event["type"]: body}, pb.Event())


def decision_json(msg: pb.AssignResponse) -> dict[str, Any]:
    """The decision of an assign response in the JSON form (``service.codec.decision_from_json`` reads it)."""
    data = to_dict(msg.decision)
    for plan in data["robot_plans"]:
        plan["stops"] = [
            {
                "action": ACTIONS[s["action"]],
                "tote": s["tote"],
                **({"station": s["station"]} if s["station"] else {"loc": s["loc"]}),
            }
            for s in plan["stops"]
        ]
    return data
