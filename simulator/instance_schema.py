"""The instance format's fields (``olsf-instance/1``, docs/problem.md section 7), once: each
field's type, bounds, default and meaning.

Two things are read off this one table. ``check`` validates a JSON value against it
(``instance_io.from_json`` runs it first, for files and for the service's registrations
alike), and ``json_schemas`` writes it as JSON Schema (the service's OpenAPI document
publishes that), so the shape a client reads about and the shape every reader checks
cannot drift apart. What JSON Schema cannot state (unique ids, SKUs that exist, a tote
inside the grid, demand within stock) stays in ``instance_io``.

The bounds keep one instance from exhausting the service: no list is walked past its
bound, and no string longer than its bound is echoed back in an error.
JSON Schema's ``integer`` is a number without a fraction, so ``8.0`` is the integer 8
(a generated client may send it); a boolean is never a number.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from olsf.simulator.domain import SYSTEMS

FORMAT = "olsf-instance/1"
MAX_ENTITIES = 200_000  # totes, orders, ... in one instance
MAX_T_S = 1e9  # about 30 years of seconds
MAX_M = 1e6
REQUIRED: Any = object()  # a field's default when it has none


class InstanceError(ValueError):
    """A bad instance: ``field`` is the JSON path of the offending value (``totes[3].qty``)."""

    def __init__(self, field: str, message: str):
        super().__init__(f"{field}: {message}")
        self.field = field


@dataclass(frozen=True)
class Number:
    doc: str
    low: float
    high: float
    above: bool = False  # ``low`` itself is out (speeds, the pitch)
    integer: bool = False
    default: Any = REQUIRED


@dataclass(frozen=True)
class Text:
    doc: str
    max_length: int = 128
    choices: tuple[str, ...] = ()  # the only values allowed, when given
    default: Any = REQUIRED


@dataclass(frozen=True)
class Array:
    doc: str
    item: Spec
    min_items: int = 1
    max_items: int = MAX_ENTITIES
    default: Any = REQUIRED  # a default is the empty list


@dataclass(frozen=True)
class Object:
    """A JSON object (unknown extra fields are ignored); ``name`` names its JSON Schema."""

    name: str
    doc: str
    fields: dict[str, Spec] = field(default_factory=dict)
    default: Any = REQUIRED


Spec = Number | Text | Array | Object


def _id(doc: str = "the object's id, unique among its kind in the instance") -> Text:
    return Text(doc)


def _metres(doc: str) -> Number:
    return Number(doc, -MAX_M, MAX_M)


def _count(doc: str, high: int, low: int = 1, default: Any = REQUIRED) -> Number:
    return Number(doc, low, high, integer=True, default=default)


STATION = Object(
    "Station",
    "a workstation",
    {
        "id": _id(),
        "x_m": _metres("x position, metres (m)"),
        "y_m": _metres("y position, metres (m)"),
        "slots": _count("orders open at the station at once (count)", 1000),
        "buffer": _count("totes the station can hold at once (count)", 1000),
    },
)
LAYOUT = Object(
    "Layout",
    "storage racks and workstations",
    {
        "bays": _count("bays along x (count)", 100_000),
        "aisles": _count("aisles along y (count)", 100_000),
        "levels": _count("rack levels (count)", 1000),
        "pitch_m": Number("distance between neighbouring bays and aisles, metres (m)", 0, 100, above=True),
        "level_height_m": Number("height of one rack level, metres (m)", 0, 100),
        "stations": Array("the workstations", STATION, max_items=10_000),
    },
)
ROBOT_MODEL = Object(
    "RobotModel",
    "what every robot can do",
    {
        "capacity": _count("totes a robot carries at once (count)", 1000),
        "v_floor_mps": Number("travel speed on the floor, metres per second (m/s)", 0, 1000, above=True),
        "v_vertical_mps": Number("climbing speed, metres per second (m/s)", 0, 1000, above=True),
        "t_handle_s": Number("time to load or unload one tote, seconds (s)", 0, 3600),
        "congestion_kappa": Number(
            "slow-down per other robot in the same aisle (a factor, 0 for none)", 0, 1000, default=0.0
        ),
    },
)
STATION_MODEL = Object(
    "StationModel",
    "how long picking takes at every station",
    {
        "t_present_s": Number("time to present a tote to the picker, seconds (s)", 0, 3600),
        "t_pick_unit_s": Number("time to pick one unit, seconds (s)", 0, 3600),
    },
)
ROBOT = Object(
    "Robot",
    "a robot and where it starts",
    {"id": _id(), "x_m": _metres("x position, metres (m)"), "y_m": _metres("y position, metres (m)")},
)
SKU = Object("Sku", "a SKU", {"id": _id()})
TOTE = Object(
    "Tote",
    "a tote",
    {
        "id": _id(),
        "sku": _id("a SKU's id"),
        "qty": _count("units in the tote", 10_000_000, low=0),
        "loc": Array(
            "a storage location [bay, aisle, level], indices from 0",
            _count("an index from 0", 1_000_000, low=0),
            min_items=3,
            max_items=3,
        ),
    },
)
LINE = Object("Line", "an order line", {"sku": _id("a SKU's id"), "qty": _count("units (pieces)", 1_000_000)})
ORDER = Object(
    "Order",
    "an order",
    {
        "id": _id(),
        "arrival_s": Number("when the order arrives, seconds since the shift began (s)", 0, MAX_T_S, default=0.0),
        "priority": _count("higher first (an integer)", 1000, low=-1000, default=0),
        "lines": Array("the order's lines, one SKU each", LINE, max_items=1000),
    },
)
INSTANCE = Object(
    "Instance",
    "the warehouse as an olsf-instance/1 object (docs/problem.md section 7)",
    {
        # a file must name its version (instance_io.read); a request may leave it out
        "format": Text("the instance format's version: olsf-instance/1", choices=(FORMAT,), default=FORMAT),
        "name": Text("the instance's name", max_length=200),
        "system": Text(
            "the robot system: hai (floor robots, several totes a trip) or exotec (climbing robots)", choices=SYSTEMS
        ),
        "seed": _count("the generator's seed (0 for a site not generated)", 2**31 - 1, low=0, default=0),
        "layout": LAYOUT,
        "robot_model": ROBOT_MODEL,
        "station_model": STATION_MODEL,
        "robots": Array("the fleet, where each robot starts", ROBOT, max_items=100_000),
        "skus": Array("every SKU of the instance", SKU),
        "totes": Array("every tote, its SKU, units and storage location", TOTE),
        "orders": Array("the orders known so far (they have arrived)", ORDER, min_items=0, default=()),
    },
)


# ------------------------------------------------------------------ checking


def check(data: Any) -> dict[str, Any]:
    """``data`` checked against :data:`INSTANCE`: a copy with the defaults filled in,
    numbers as floats and integers as ints; :class:`InstanceError` names the first field
    that breaks a rule."""
    return _check(data, INSTANCE, "")


_JSON_TYPES = {
    str: "a string",
    int: "an integer",
    float: "a number",
    list: "a list",
    dict: "an object",
    bool: "a boolean",
}


def _json_type(value: Any) -> str:
    return "null" if value is None else _JSON_TYPES.get(type(value), type(value).__name__)


def _shown(x: float) -> str:
    return str(int(x)) if float(x).is_integer() and abs(x) < 1e15 else f"{x:g}"


def _check(value: Any, spec: Spec, where: str) -> Any:
    if isinstance(spec, Object):
        if not isinstance(value, dict):
            raise InstanceError(where or "instance", f"must be a JSON object, got {_json_type(value)}")
        out = {}
        for key, sub in spec.fields.items():
            at = f"{where}.{key}" if where else key
            if key in value:
                out[key] = _check(value[key], sub, at)
            elif sub.default is REQUIRED:
                raise InstanceError(at, "missing required field")
            else:
                out[key] = list(sub.default) if isinstance(sub, Array) else sub.default
        return out
    if isinstance(spec, Array):
        if not isinstance(value, list):
            raise InstanceError(where, f"must be a list, got {_json_type(value)}")
        if len(value) < spec.min_items or len(value) > spec.max_items:  # checked before any item is walked
            if spec.min_items == spec.max_items:
                raise InstanceError(where, f"must have {spec.min_items} items, got {len(value)}")
            if not value:
                raise InstanceError(where, "must not be empty")
            raise InstanceError(where, f"must have at most {spec.max_items} items, got {len(value)}")
        return [_check(item, spec.item, f"{where}[{i}]") for i, item in enumerate(value)]
    if isinstance(spec, Number):
        return _number(value, spec, where)
    if not isinstance(value, str):
        raise InstanceError(where, f"must be a string, got {_json_type(value)}")
    if not value:
        raise InstanceError(where, "must not be empty")
    if len(value) > spec.max_length:  # before the value is shown in a message
        raise InstanceError(where, f"must be at most {spec.max_length} characters, got {len(value)}")
    if spec.choices and value not in spec.choices:
        raise InstanceError(where, f"unknown {where} {value!r}; known: {', '.join(spec.choices)}")
    return value


def _number(value: Any, spec: Number, where: str) -> float | int:
    kind = "an integer" if spec.integer else "a number"
    if isinstance(value, bool) or not isinstance(value, int | float):  # a JSON true is never a number
        raise InstanceError(where, f"must be {kind}, got {_json_type(value)}")
    if not math.isfinite(value):
        raise InstanceError(where, f"must be a finite number, got {value}")
    if spec.integer and not float(value).is_integer():
        raise InstanceError(where, f"must be an integer, got {value}")
    if value < spec.low or (spec.above and value == spec.low):
        bound = f"> {_shown(spec.low)}" if spec.above else f">= {_shown(spec.low)}"
        rule = "must not be negative" if spec.low == 0 and not spec.above else f"must be {bound}"
        raise InstanceError(where, f"{rule}, got {_shown(value)}")
    if value > spec.high:
        raise InstanceError(where, f"must be <= {_shown(spec.high)}, got {_shown(value)}")
    return int(value) if spec.integer else float(value)


# ------------------------------------------------------------------ publishing


def json_schemas(ref_template: str = "#/$defs/{name}") -> dict[str, dict[str, Any]]:
    """Every object of the format as a JSON Schema, by name (``Instance`` the whole); they
    refer to each other as ``ref_template`` says (OpenAPI: ``#/components/schemas/{name}``)."""
    out: dict[str, dict[str, Any]] = {}

    def schema(spec: Spec) -> dict[str, Any]:
        if isinstance(spec, Object):
            if spec.name not in out:
                out[spec.name] = {
                    "type": "object",
                    "description": spec.doc,
                    "properties": {key: _property(sub, schema(sub)) for key, sub in spec.fields.items()},
                    "required": [key for key, sub in spec.fields.items() if sub.default is REQUIRED],
                }
            return {"$ref": ref_template.format(name=spec.name)}
        if isinstance(spec, Array):
            return {"type": "array", "items": schema(spec.item), "minItems": spec.min_items, "maxItems": spec.max_items}
        if isinstance(spec, Number):
            low = {"exclusiveMinimum" if spec.above else "minimum": spec.low}
            return {"type": "integer" if spec.integer else "number", **low, "maximum": spec.high}
        if spec.choices:
            return {"type": "string", "enum": list(spec.choices)}
        return {"type": "string", "minLength": 1, "maxLength": spec.max_length}

    schema(INSTANCE)
    return out


def _property(spec: Spec, schema: dict[str, Any]) -> dict[str, Any]:
    default = (
        {} if spec.default is REQUIRED else {"default": list(spec.default) if isinstance(spec, Array) else spec.default}
    )
    return {**schema, "description": spec.doc, **default}
