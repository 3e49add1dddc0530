"""The wire models of the decision service: strict, bounded, shared by REST and gRPC.

REST validates request bodies with them directly; the gRPC servicer turns each message
into the same dict and validates it here, so both transports accept and reject exactly the
same requests. A registration's instance is the one exception: it is kept as the JSON
object it came as and checked by the instance format's own validator
(``instance_io.from_json``, the one that reads files), so a file and a registration follow
one rule set; its schema here is published from the same table (``publish_instance``).
Field names and units follow the instance format (docs/problem.md section 7): seconds,
metres, units. Bounds keep a single request from exhausting the service.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal, get_args

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, WithJsonSchema, model_validator

from olsf.simulator import instance_schema
from olsf.simulator.instance_schema import MAX_M, MAX_T_S  # the instance format's bounds, events' too

#: the largest request either transport takes in (REST: 413 before it is parsed; gRPC:
#: RESOURCE_EXHAUSTED before it is read in full). The largest generated instance (XL, 60,000
#: totes and 20,000 orders) is 7.0 MB as JSON, an L-15 0.4 MB. ``OLSF_MAX_REQUEST_BYTES``.
MAX_REQUEST_BYTES = 8 * 2**20
MAX_EVENTS = 20_000  # events in one request


def _integral(value):
    """JSON Schema's integer: 8.0 is one (so a generated client may send it); 8.5 is not."""
    if isinstance(value, float) and value.is_integer():
        return int(value)
    return value


INTEGRAL = BeforeValidator(_integral)
Id = Annotated[str, Field(min_length=1, max_length=128)]
WarehouseId = Annotated[str, Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9][A-Za-z0-9._-]*$")]
RequestId = Annotated[str, Field(min_length=1, max_length=128, pattern=r"^[\x21-\x7e]+$")]
Seconds = Annotated[float, Field(ge=0, le=MAX_T_S, allow_inf_nan=False)]
Metres = Annotated[float, Field(ge=-MAX_M, le=MAX_M, allow_inf_nan=False)]
PolicyName = Annotated[str, Field(min_length=1, max_length=100, pattern=r"^[a-z0-9-]+(@[a-z][a-z0-9_-]*)?$")]
Point = Annotated[list[Metres], Field(min_length=2, max_length=2)]


class Strict(BaseModel):
    model_config = ConfigDict(strict=True, extra="forbid")


class Lenient(BaseModel):
    """An order, as in an instance: unknown extra fields are allowed and ignored (docs/problem.md section 7)."""

    model_config = ConfigDict(strict=True, extra="ignore")


# ------------------------------------------------------------------ instance

#: the instance of a registration: the JSON object as it came, checked by the format's one
#: validator (``instance_io.from_json``, which ``DecisionService.register`` runs for both
#: transports) and published as the JSON Schema of the same table of fields
#: (``instance_schema``; ``publish_instance`` puts it into the OpenAPI document)
InstanceJson = Annotated[dict[str, Any], WithJsonSchema({"type": "object"})]
INSTANCE_REF = "#/components/schemas/{name}Body"


def publish_instance(components: dict[str, Any]) -> None:
    """Give the OpenAPI ``components.schemas`` the instance format's objects (``InstanceBody``,
    ``LayoutBody``, ...) and point the registration's ``instance`` at them."""
    published = instance_schema.json_schemas(INSTANCE_REF)
    components.update({f"{name}Body": schema for name, schema in published.items()})
    ref = INSTANCE_REF.format(name=instance_schema.INSTANCE.name)
    components["RegisterRequest"]["properties"]["instance"] = {"$ref": ref, "description": instance_schema.INSTANCE.doc}


class RegisterRequest(Strict):
    request_id: RequestId
    instance: InstanceJson
    order_book_closed: bool = Field(False, description="no order will arrive after those in the instance")
    policy: PolicyName | None = Field(
        None,
        description="this warehouse's policy: one of the service's OLSF_WAREHOUSE_POLICIES, a learned one also on a "
        "model-store channel (bq-order@NAME, a site's own model); default: the service's (OLSF_POLICY)",
    )


# ------------------------------------------------------------------ events


class _Event(Strict):
    t: Seconds


class ArrivedLineBody(Strict):
    sku: Id
    qty: Annotated[int, Field(ge=1, le=1_000_000), INTEGRAL]


class ArrivedOrderBody(Lenient):
    """An order reported arriving: an instance's order (``instance_schema.ORDER``, a test
    holds them equal), whose arrival is the event's time unless it says otherwise."""

    id: Id
    arrival_s: Seconds = 0.0
    priority: Annotated[int, Field(ge=-1000, le=1000), INTEGRAL] = 0
    lines: Annotated[list[ArrivedLineBody], Field(min_length=1, max_length=1000)]


class OrderArrivedBody(_Event):
    type: Literal["order_arrived"]
    order: ArrivedOrderBody


class OrderBookClosedBody(_Event):
    type: Literal["order_book_closed"]


class RobotDepartedBody(_Event):
    type: Literal["robot_departed"]
    robot: Id
    to: Point


class LoadStartedBody(_Event):
    type: Literal["load_started"]
    robot: Id
    tote: Id


class RobotWaitingBody(_Event):
    type: Literal["robot_waiting"]
    robot: Id
    tote: Id


class ToteLoadedBody(_Event):
    type: Literal["tote_loaded"]
    robot: Id
    tote: Id


class ToteArrivedBody(_Event):
    type: Literal["tote_arrived"]
    robot: Id
    tote: Id
    station: Id


class ToteStoredBody(_Event):
    type: Literal["tote_stored"]
    robot: Id
    tote: Id


class PickBody(Strict):
    order: Id
    qty: Annotated[int, Field(ge=1, le=10_000_000), INTEGRAL]


class PickStartedBody(_Event):
    type: Literal["pick_started"]
    station: Id
    tote: Id
    picks: Annotated[list[PickBody], Field(max_length=1000)]


class PicksDoneBody(_Event):
    type: Literal["picks_done"]
    station: Id
    tote: Id


class RobotIdleBody(_Event):
    type: Literal["robot_idle"]
    robot: Id
    at: Point


EventBody = Annotated[
    OrderArrivedBody
    | OrderBookClosedBody
    | RobotDepartedBody
    | LoadStartedBody
    | RobotWaitingBody
    | ToteLoadedBody
    | ToteArrivedBody
    | ToteStoredBody
    | PickStartedBody
    | PicksDoneBody
    | RobotIdleBody,
    Field(discriminator="type"),
]
EVENT_TYPES = frozenset(
    get_args(m.model_fields["type"].annotation)[0]
    for m in (
        OrderArrivedBody,
        OrderBookClosedBody,
        RobotDepartedBody,
        LoadStartedBody,
        RobotWaitingBody,
        ToteLoadedBody,
        ToteArrivedBody,
        ToteStoredBody,
        PickStartedBody,
        PicksDoneBody,
        RobotIdleBody,
    )
)


class EventsRequest(Strict):
    request_id: RequestId
    events: Annotated[list[EventBody], Field(max_length=MAX_EVENTS)]


class AssignRequest(Strict):
    request_id: RequestId
    events: Annotated[list[EventBody], Field(max_length=MAX_EVENTS)] = Field(
        default=[], description="events to apply first, in order, as one request with the decision"
    )
    now_s: Seconds | None = Field(None, description="the decision's time; default: the latest event's")
    deadline_ms: Annotated[float, Field(gt=0, le=60_000, allow_inf_nan=False)] | None = Field(
        None, description="a shorter deadline than the service's for this decision"
    )


# ------------------------------------------------------------------ responses


class OrderOpenBody(Strict):
    order: str
    station: str


class ToteMoveBody(Strict):
    tote: str
    dest: str = Field(description="a station id, or 'storage' for a return")


class StopBody(Strict):
    action: Literal["load", "unload"]
    tote: str
    station: str | None = None
    loc: list[int] | None = None


class RobotPlanBody(Strict):
    robot: str
    stops: list[StopBody]


class DecisionBody(Strict):
    open_orders: list[OrderOpenBody] = []
    tote_moves: list[ToteMoveBody] = []
    robot_plans: list[RobotPlanBody] = []


class PolicyParts(Strict):
    """What decided each stage of a decision, one field per stage (``stages/spec.py``;
    ``tests/test_stage_spec.py`` checks they agree): a learned head (``<policy>-head``),
    C-SGH's rule (``csgh-rule``), a head that ran out of its share of the budget and the rule
    after it (``<policy>-head+csgh-rule``), the name of a policy that decides every stage
    itself, or ``csgh-fallback``: C-SGH answered instead of the configured policy."""

    order: str
    tote: str
    hold: str = ""
    robot: str

    @model_validator(mode="after")
    def _hold_as_stored(self) -> PolicyParts:
        # a response stored before the hold stage was reported (a retry answers it again):
        # its hold stage was decided by what decided its tote stage
        if not self.hold:
            self.hold = self.tote
        return self


#: why C-SGH answered instead of the configured policy
FallbackReason = Literal["deadline", "model-missing", "model-error", "infeasible"]


class AssignResponse(Strict):
    warehouse_id: str
    request_id: str
    epoch: int = Field(description="decisions taken for this warehouse, this one included")
    now_s: float
    decision: DecisionBody
    policy: PolicyParts = Field(
        description="what decided each stage: a learned head, C-SGH's rule, a policy's name, or csgh-fallback"
    )
    fallback_reason: FallbackReason | None = None
    timing_ms: dict[str, float] = Field(description="wall-clock milliseconds per step, and the total")


class WarehouseSummary(Strict):
    warehouse_id: str
    name: str
    system: str
    now_s: float
    order_book_closed: bool
    orders: dict[str, int] = Field(description="orders by status: pending, open, done")
    totes: dict[str, int] = Field(description="totes by place: storage, station, robot; and reserved")
    robots: dict[str, int] = Field(description="idle and busy robots")
    events_applied: int
    decisions: int
    policy: str


class RegisterResponse(Strict):
    warehouse_id: str
    request_id: str
    replaced: bool
    summary: WarehouseSummary


class EventsResponse(Strict):
    warehouse_id: str
    request_id: str
    applied: int
    summary: WarehouseSummary


class ErrorDetail(Strict):
    code: str = Field(
        description="validation_error, not_found, method_not_allowed, conflict, unauthenticated, unavailable "
        "or internal"
    )
    message: str
    field: str | None = Field(None, description="the offending field, as a JSON path")


class ErrorBody(Strict):
    error: ErrorDetail


# ------------------------------------------------------------------ field reference

#: the reference text of every wire field without its own ``description`` (``Model.field``
#: first, then the bare name): what it means, and its unit where it has one. The OpenAPI
#: document carries them (``describe``); a test checks that no field goes without.
FIELD_DOCS: dict[str, str] = {
    "request_id": "the client's id of this request (printable ASCII, at most 128): a retry with the same id and body "
    "gets the first response and changes nothing",
    "warehouse_id": "the warehouse's id (letters, digits, . _ -)",
    "t": "when it happened, seconds since the shift began (s); events come in time order",
    "type": "the event's type (the discriminator)",
    "robot": "a robot's id",
    "tote": "a tote's id",
    "station": "a workstation's id",
    "order": "an order's id",
    "id": "the object's id, unique among its kind in the instance",
    "sku": "a SKU's id",
    "qty": "units (pieces)",
    "x_m": "x position, metres (m)",
    "y_m": "y position, metres (m)",
    "to": "the travel's destination [x, y], metres (m)",
    "at": "where the robot stands [x, y], metres (m)",
    "loc": "a storage location [bay, aisle, level], indices from 0",
    "now_s": "the warehouse's time, seconds since the shift began (s)",
    "summary": "the warehouse's state after the request",
    "AssignResponse.decision": "what to do now: orders to open, tote moves, robot plans (docs/problem.md section 7)",
    "AssignResponse.fallback_reason": "why C-SGH answered instead of the configured policy; null when it did not",
    "DecisionBody.open_orders": "orders to open, each at a station with a free slot",
    "DecisionBody.tote_moves": "tote journeys to start: a tote to a station or back to storage",
    "DecisionBody.robot_plans": "new routes for idle robots: loads and unloads in order",
    "ErrorBody.error": "what went wrong",
    "ErrorDetail.message": "the error, for a person to read",
    "EventsRequest.events": "what happened since the last call, in time order; applied all or nothing",
    "EventsResponse.applied": "events applied (count)",
    "OrderArrivedBody.order": "the order that arrived",
    "ArrivedOrderBody.arrival_s": "when the order arrived, seconds since the shift began (s); default: the event's t",
    "ArrivedOrderBody.priority": "higher first (an integer)",
    "ArrivedOrderBody.lines": "the order's lines, one SKU each",
    "PickStartedBody.picks": "the units picked from the tote, per order",
    "PolicyParts.order": "what chose the orders to open (e.g. bq-order-head, bq-order-head+csgh-rule, csgh-rule)",
    "PolicyParts.tote": "what chose the tote moves",
    "PolicyParts.hold": "what chose the totes kept at their stations (in a response stored before it: the tote's)",
    "PolicyParts.robot": "what planned the robots",
    "RegisterResponse.replaced": "whether a warehouse of this id was there before (it is replaced, with its log)",
    "RobotPlanBody.stops": "the route: loads and unloads, in order",
    "StopBody.action": "load or unload",
    "StopBody.station": "the station of the stop (or loc)",
    "StopBody.loc": "the storage location of the stop [bay, aisle, level] (or station)",
    "ToteArrivedBody.station": "the station the tote was unloaded at",
    "WarehouseSummary.name": "the instance's name",
    "WarehouseSummary.system": "the robot system: hai or exotec",
    "WarehouseSummary.order_book_closed": "whether the WMS said no more orders will arrive",
    "WarehouseSummary.events_applied": "events applied since registration (count)",
    "WarehouseSummary.decisions": "decisions taken since registration (count)",
    "WarehouseSummary.policy": "the policy deciding for this warehouse",
}


def describe(components: dict) -> list[str]:
    """Give every property of the OpenAPI ``components.schemas`` without a description its
    reference text; returns the ``Model.field`` names left without one."""
    missing = []
    for model, schema in components.items():
        for field, prop in schema.get("properties", {}).items():
            if "description" not in prop:
                text = FIELD_DOCS.get(f"{model}.{field}") or FIELD_DOCS.get(field)
                if text is None:
                    missing.append(f"{model}.{field}")
                else:
                    prop["description"] = text
    return missing
