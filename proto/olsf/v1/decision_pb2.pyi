from google.protobuf.internal import containers as _containers
from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class System(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    SYSTEM_UNSPECIFIED: _ClassVar[System]
    SYSTEM_HAI: _ClassVar[System]
    SYSTEM_EXOTEC: _ClassVar[System]

class StopAction(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    STOP_ACTION_UNSPECIFIED: _ClassVar[StopAction]
    STOP_ACTION_LOAD: _ClassVar[StopAction]
    STOP_ACTION_UNLOAD: _ClassVar[StopAction]

class FallbackReason(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    FALLBACK_REASON_UNSPECIFIED: _ClassVar[FallbackReason]
    FALLBACK_REASON_DEADLINE: _ClassVar[FallbackReason]
    FALLBACK_REASON_MODEL_MISSING: _ClassVar[FallbackReason]
    FALLBACK_REASON_MODEL_ERROR: _ClassVar[FallbackReason]
    FALLBACK_REASON_INFEASIBLE: _ClassVar[FallbackReason]
SYSTEM_UNSPECIFIED: System
SYSTEM_HAI: System
SYSTEM_EXOTEC: System
STOP_ACTION_UNSPECIFIED: StopAction
STOP_ACTION_LOAD: StopAction
STOP_ACTION_UNLOAD: StopAction
FALLBACK_REASON_UNSPECIFIED: FallbackReason
FALLBACK_REASON_DEADLINE: FallbackReason
FALLBACK_REASON_MODEL_MISSING: FallbackReason
FALLBACK_REASON_MODEL_ERROR: FallbackReason
FALLBACK_REASON_INFEASIBLE: FallbackReason

class Station(_message.Message):
    __slots__ = ("id", "x_m", "y_m", "slots", "buffer")
    ID_FIELD_NUMBER: _ClassVar[int]
    X_M_FIELD_NUMBER: _ClassVar[int]
    Y_M_FIELD_NUMBER: _ClassVar[int]
    SLOTS_FIELD_NUMBER: _ClassVar[int]
    BUFFER_FIELD_NUMBER: _ClassVar[int]
    id: str
    x_m: float
    y_m: float
    slots: int
    buffer: int
    def __init__(self, id: _Optional[str] = ..., x_m: _Optional[float] = ..., y_m: _Optional[float] = ..., slots: _Optional[int] = ..., buffer: _Optional[int] = ...) -> None: ...

class Layout(_message.Message):
    __slots__ = ("bays", "aisles", "levels", "pitch_m", "level_height_m", "stations")
    BAYS_FIELD_NUMBER: _ClassVar[int]
    AISLES_FIELD_NUMBER: _ClassVar[int]
    LEVELS_FIELD_NUMBER: _ClassVar[int]
    PITCH_M_FIELD_NUMBER: _ClassVar[int]
    LEVEL_HEIGHT_M_FIELD_NUMBER: _ClassVar[int]
    STATIONS_FIELD_NUMBER: _ClassVar[int]
    bays: int
    aisles: int
    levels: int
    pitch_m: float
    level_height_m: float
    stations: _containers.RepeatedCompositeFieldContainer[Station]
    def __init__(self, bays: _Optional[int] = ..., aisles: _Optional[int] = ..., levels: _Optional[int] = ..., pitch_m: _Optional[float] = ..., level_height_m: _Optional[float] = ..., stations: _Optional[_Iterable[_Union[Station, _Mapping]]] = ...) -> None: ...

class RobotModel(_message.Message):
    __slots__ = ("capacity", "v_floor_mps", "v_vertical_mps", "t_handle_s", "congestion_kappa")
    CAPACITY_FIELD_NUMBER: _ClassVar[int]
    V_FLOOR_MPS_FIELD_NUMBER: _ClassVar[int]
    V_VERTICAL_MPS_FIELD_NUMBER: _ClassVar[int]
    T_HANDLE_S_FIELD_NUMBER: _ClassVar[int]
    CONGESTION_KAPPA_FIELD_NUMBER: _ClassVar[int]
    capacity: int
    v_floor_mps: float
    v_vertical_mps: float
    t_handle_s: float
    congestion_kappa: float
    def __init__(self, capacity: _Optional[int] = ..., v_floor_mps: _Optional[float] = ..., v_vertical_mps: _Optional[float] = ..., t_handle_s: _Optional[float] = ..., congestion_kappa: _Optional[float] = ...) -> None: ...

class StationModel(_message.Message):
    __slots__ = ("t_present_s", "t_pick_unit_s")
    T_PRESENT_S_FIELD_NUMBER: _ClassVar[int]
    T_PICK_UNIT_S_FIELD_NUMBER: _ClassVar[int]
    t_present_s: float
    t_pick_unit_s: float
    def __init__(self, t_present_s: _Optional[float] = ..., t_pick_unit_s: _Optional[float] = ...) -> None: ...

class Robot(_message.Message):
    __slots__ = ("id", "x_m", "y_m")
    ID_FIELD_NUMBER: _ClassVar[int]
    X_M_FIELD_NUMBER: _ClassVar[int]
    Y_M_FIELD_NUMBER: _ClassVar[int]
    id: str
    x_m: float
    y_m: float
    def __init__(self, id: _Optional[str] = ..., x_m: _Optional[float] = ..., y_m: _Optional[float] = ...) -> None: ...

class Sku(_message.Message):
    __slots__ = ("id",)
    ID_FIELD_NUMBER: _ClassVar[int]
    id: str
    def __init__(self, id: _Optional[str] = ...) -> None: ...

class Tote(_message.Message):
    __slots__ = ("id", "sku", "qty", "loc")
    ID_FIELD_NUMBER: _ClassVar[int]
    SKU_FIELD_NUMBER: _ClassVar[int]
    QTY_FIELD_NUMBER: _ClassVar[int]
    LOC_FIELD_NUMBER: _ClassVar[int]
    id: str
    sku: str
    qty: int
    loc: _containers.RepeatedScalarFieldContainer[int]
    def __init__(self, id: _Optional[str] = ..., sku: _Optional[str] = ..., qty: _Optional[int] = ..., loc: _Optional[_Iterable[int]] = ...) -> None: ...

class OrderLine(_message.Message):
    __slots__ = ("sku", "qty")
    SKU_FIELD_NUMBER: _ClassVar[int]
    QTY_FIELD_NUMBER: _ClassVar[int]
    sku: str
    qty: int
    def __init__(self, sku: _Optional[str] = ..., qty: _Optional[int] = ...) -> None: ...

class Order(_message.Message):
    __slots__ = ("id", "arrival_s", "priority", "lines")
    ID_FIELD_NUMBER: _ClassVar[int]
    ARRIVAL_S_FIELD_NUMBER: _ClassVar[int]
    PRIORITY_FIELD_NUMBER: _ClassVar[int]
    LINES_FIELD_NUMBER: _ClassVar[int]
    id: str
    arrival_s: float
    priority: int
    lines: _containers.RepeatedCompositeFieldContainer[OrderLine]
    def __init__(self, id: _Optional[str] = ..., arrival_s: _Optional[float] = ..., priority: _Optional[int] = ..., lines: _Optional[_Iterable[_Union[OrderLine, _Mapping]]] = ...) -> None: ...

class Instance(_message.Message):
    __slots__ = ("format", "name", "system", "seed", "layout", "robot_model", "station_model", "robots", "skus", "totes", "orders")
    FORMAT_FIELD_NUMBER: _ClassVar[int]
    NAME_FIELD_NUMBER: _ClassVar[int]
    SYSTEM_FIELD_NUMBER: _ClassVar[int]
    SEED_FIELD_NUMBER: _ClassVar[int]
    LAYOUT_FIELD_NUMBER: _ClassVar[int]
    ROBOT_MODEL_FIELD_NUMBER: _ClassVar[int]
    STATION_MODEL_FIELD_NUMBER: _ClassVar[int]
    ROBOTS_FIELD_NUMBER: _ClassVar[int]
    SKUS_FIELD_NUMBER: _ClassVar[int]
    TOTES_FIELD_NUMBER: _ClassVar[int]
    ORDERS_FIELD_NUMBER: _ClassVar[int]
    format: str
    name: str
    system: System
    seed: int
    layout: Layout
    robot_model: RobotModel
    station_model: StationModel
    robots: _containers.RepeatedCompositeFieldContainer[Robot]
    skus: _containers.RepeatedCompositeFieldContainer[Sku]
    totes: _containers.RepeatedCompositeFieldContainer[Tote]
    orders: _containers.RepeatedCompositeFieldContainer[Order]
    def __init__(self, format: _Optional[str] = ..., name: _Optional[str] = ..., system: _Optional[_Union[System, str]] = ..., seed: _Optional[int] = ..., layout: _Optional[_Union[Layout, _Mapping]] = ..., robot_model: _Optional[_Union[RobotModel, _Mapping]] = ..., station_model: _Optional[_Union[StationModel, _Mapping]] = ..., robots: _Optional[_Iterable[_Union[Robot, _Mapping]]] = ..., skus: _Optional[_Iterable[_Union[Sku, _Mapping]]] = ..., totes: _Optional[_Iterable[_Union[Tote, _Mapping]]] = ..., orders: _Optional[_Iterable[_Union[Order, _Mapping]]] = ...) -> None: ...

class Pick(_message.Message):
    __slots__ = ("order", "qty")
    ORDER_FIELD_NUMBER: _ClassVar[int]
    QTY_FIELD_NUMBER: _ClassVar[int]
    order: str
    qty: int
    def __init__(self, order: _Optional[str] = ..., qty: _Optional[int] = ...) -> None: ...

class OrderArrived(_message.Message):
    __slots__ = ("t", "order")
    T_FIELD_NUMBER: _ClassVar[int]
    ORDER_FIELD_NUMBER: _ClassVar[int]
    t: float
    order: Order
    def __init__(self, t: _Optional[float] = ..., order: _Optional[_Union[Order, _Mapping]] = ...) -> None: ...

class OrderBookClosed(_message.Message):
    __slots__ = ("t",)
    T_FIELD_NUMBER: _ClassVar[int]
    t: float
    def __init__(self, t: _Optional[float] = ...) -> None: ...

class RobotDeparted(_message.Message):
    __slots__ = ("t", "robot", "to")
    T_FIELD_NUMBER: _ClassVar[int]
    ROBOT_FIELD_NUMBER: _ClassVar[int]
    TO_FIELD_NUMBER: _ClassVar[int]
    t: float
    robot: str
    to: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, t: _Optional[float] = ..., robot: _Optional[str] = ..., to: _Optional[_Iterable[float]] = ...) -> None: ...

class LoadStarted(_message.Message):
    __slots__ = ("t", "robot", "tote")
    T_FIELD_NUMBER: _ClassVar[int]
    ROBOT_FIELD_NUMBER: _ClassVar[int]
    TOTE_FIELD_NUMBER: _ClassVar[int]
    t: float
    robot: str
    tote: str
    def __init__(self, t: _Optional[float] = ..., robot: _Optional[str] = ..., tote: _Optional[str] = ...) -> None: ...

class RobotWaiting(_message.Message):
    __slots__ = ("t", "robot", "tote")
    T_FIELD_NUMBER: _ClassVar[int]
    ROBOT_FIELD_NUMBER: _ClassVar[int]
    TOTE_FIELD_NUMBER: _ClassVar[int]
    t: float
    robot: str
    tote: str
    def __init__(self, t: _Optional[float] = ..., robot: _Optional[str] = ..., tote: _Optional[str] = ...) -> None: ...

class ToteLoaded(_message.Message):
    __slots__ = ("t", "robot", "tote")
    T_FIELD_NUMBER: _ClassVar[int]
    ROBOT_FIELD_NUMBER: _ClassVar[int]
    TOTE_FIELD_NUMBER: _ClassVar[int]
    t: float
    robot: str
    tote: str
    def __init__(self, t: _Optional[float] = ..., robot: _Optional[str] = ..., tote: _Optional[str] = ...) -> None: ...

class ToteArrived(_message.Message):
    __slots__ = ("t", "robot", "tote", "station")
    T_FIELD_NUMBER: _ClassVar[int]
    ROBOT_FIELD_NUMBER: _ClassVar[int]
    TOTE_FIELD_NUMBER: _ClassVar[int]
    STATION_FIELD_NUMBER: _ClassVar[int]
    t: float
    robot: str
    tote: str
    station: str
    def __init__(self, t: _Optional[float] = ..., robot: _Optional[str] = ..., tote: _Optional[str] = ..., station: _Optional[str] = ...) -> None: ...

class ToteStored(_message.Message):
    __slots__ = ("t", "robot", "tote")
    T_FIELD_NUMBER: _ClassVar[int]
    ROBOT_FIELD_NUMBER: _ClassVar[int]
    TOTE_FIELD_NUMBER: _ClassVar[int]
    t: float
    robot: str
    tote: str
    def __init__(self, t: _Optional[float] = ..., robot: _Optional[str] = ..., tote: _Optional[str] = ...) -> None: ...

class PickStarted(_message.Message):
    __slots__ = ("t", "station", "tote", "picks")
    T_FIELD_NUMBER: _ClassVar[int]
    STATION_FIELD_NUMBER: _ClassVar[int]
    TOTE_FIELD_NUMBER: _ClassVar[int]
    PICKS_FIELD_NUMBER: _ClassVar[int]
    t: float
    station: str
    tote: str
    picks: _containers.RepeatedCompositeFieldContainer[Pick]
    def __init__(self, t: _Optional[float] = ..., station: _Optional[str] = ..., tote: _Optional[str] = ..., picks: _Optional[_Iterable[_Union[Pick, _Mapping]]] = ...) -> None: ...

class PicksDone(_message.Message):
    __slots__ = ("t", "station", "tote")
    T_FIELD_NUMBER: _ClassVar[int]
    STATION_FIELD_NUMBER: _ClassVar[int]
    TOTE_FIELD_NUMBER: _ClassVar[int]
    t: float
    station: str
    tote: str
    def __init__(self, t: _Optional[float] = ..., station: _Optional[str] = ..., tote: _Optional[str] = ...) -> None: ...

class RobotIdle(_message.Message):
    __slots__ = ("t", "robot", "at")
    T_FIELD_NUMBER: _ClassVar[int]
    ROBOT_FIELD_NUMBER: _ClassVar[int]
    AT_FIELD_NUMBER: _ClassVar[int]
    t: float
    robot: str
    at: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, t: _Optional[float] = ..., robot: _Optional[str] = ..., at: _Optional[_Iterable[float]] = ...) -> None: ...

class Event(_message.Message):
    __slots__ = ("order_arrived", "order_book_closed", "robot_departed", "load_started", "robot_waiting", "tote_loaded", "tote_arrived", "tote_stored", "pick_started", "picks_done", "robot_idle")
    ORDER_ARRIVED_FIELD_NUMBER: _ClassVar[int]
    ORDER_BOOK_CLOSED_FIELD_NUMBER: _ClassVar[int]
    ROBOT_DEPARTED_FIELD_NUMBER: _ClassVar[int]
    LOAD_STARTED_FIELD_NUMBER: _ClassVar[int]
    ROBOT_WAITING_FIELD_NUMBER: _ClassVar[int]
    TOTE_LOADED_FIELD_NUMBER: _ClassVar[int]
    TOTE_ARRIVED_FIELD_NUMBER: _ClassVar[int]
    TOTE_STORED_FIELD_NUMBER: _ClassVar[int]
    PICK_STARTED_FIELD_NUMBER: _ClassVar[int]
    PICKS_DONE_FIELD_NUMBER: _ClassVar[int]
    ROBOT_IDLE_FIELD_NUMBER: _ClassVar[int]
    order_arrived: OrderArrived
    order_book_closed: OrderBookClosed
    robot_departed: RobotDeparted
    load_started: LoadStarted
    robot_waiting: RobotWaiting
    tote_loaded: ToteLoaded
    tote_arrived: ToteArrived
    tote_stored: ToteStored
    pick_started: PickStarted
    picks_done: PicksDone
    robot_idle: RobotIdle
    def __init__(self, order_arrived: _Optional[_Union[OrderArrived, _Mapping]] = ..., order_book_closed: _Optional[_Union[OrderBookClosed, _Mapping]] = ..., robot_departed: _Optional[_Union[RobotDeparted, _Mapping]] = ..., load_started: _Optional[_Union[LoadStarted, _Mapping]] = ..., robot_waiting: _Optional[_Union[RobotWaiting, _Mapping]] = ..., tote_loaded: _Optional[_Union[ToteLoaded, _Mapping]] = ..., tote_arrived: _Optional[_Union[ToteArrived, _Mapping]] = ..., tote_stored: _Optional[_Union[ToteStored, _Mapping]] = ..., pick_started: _Optional[_Union[PickStarted, _Mapping]] = ..., picks_done: _Optional[_Union[PicksDone, _Mapping]] = ..., robot_idle: _Optional[_Union[RobotIdle, _Mapping]] = ...) -> None: ...

class OrderOpen(_message.Message):
    __slots__ = ("order", "station")
    ORDER_FIELD_NUMBER: _ClassVar[int]
    STATION_FIELD_NUMBER: _ClassVar[int]
    order: str
    station: str
    def __init__(self, order: _Optional[str] = ..., station: _Optional[str] = ...) -> None: ...

class ToteMove(_message.Message):
    __slots__ = ("tote", "dest")
    TOTE_FIELD_NUMBER: _ClassVar[int]
    DEST_FIELD_NUMBER: _ClassVar[int]
    tote: str
    dest: str
    def __init__(self, tote: _Optional[str] = ..., dest: _Optional[str] = ...) -> None: ...

class Stop(_message.Message):
    __slots__ = ("action", "tote", "station", "loc")
    ACTION_FIELD_NUMBER: _ClassVar[int]
    TOTE_FIELD_NUMBER: _ClassVar[int]
    STATION_FIELD_NUMBER: _ClassVar[int]
    LOC_FIELD_NUMBER: _ClassVar[int]
    action: StopAction
    tote: str
    station: str
    loc: _containers.RepeatedScalarFieldContainer[int]
    def __init__(self, action: _Optional[_Union[StopAction, str]] = ..., tote: _Optional[str] = ..., station: _Optional[str] = ..., loc: _Optional[_Iterable[int]] = ...) -> None: ...

class RobotPlan(_message.Message):
    __slots__ = ("robot", "stops")
    ROBOT_FIELD_NUMBER: _ClassVar[int]
    STOPS_FIELD_NUMBER: _ClassVar[int]
    robot: str
    stops: _containers.RepeatedCompositeFieldContainer[Stop]
    def __init__(self, robot: _Optional[str] = ..., stops: _Optional[_Iterable[_Union[Stop, _Mapping]]] = ...) -> None: ...

class Decision(_message.Message):
    __slots__ = ("open_orders", "tote_moves", "robot_plans")
    OPEN_ORDERS_FIELD_NUMBER: _ClassVar[int]
    TOTE_MOVES_FIELD_NUMBER: _ClassVar[int]
    ROBOT_PLANS_FIELD_NUMBER: _ClassVar[int]
    open_orders: _containers.RepeatedCompositeFieldContainer[OrderOpen]
    tote_moves: _containers.RepeatedCompositeFieldContainer[ToteMove]
    robot_plans: _containers.RepeatedCompositeFieldContainer[RobotPlan]
    def __init__(self, open_orders: _Optional[_Iterable[_Union[OrderOpen, _Mapping]]] = ..., tote_moves: _Optional[_Iterable[_Union[ToteMove, _Mapping]]] = ..., robot_plans: _Optional[_Iterable[_Union[RobotPlan, _Mapping]]] = ...) -> None: ...

class PolicyParts(_message.Message):
    __slots__ = ("order", "tote", "hold", "robot")
    ORDER_FIELD_NUMBER: _ClassVar[int]
    TOTE_FIELD_NUMBER: _ClassVar[int]
    HOLD_FIELD_NUMBER: _ClassVar[int]
    ROBOT_FIELD_NUMBER: _ClassVar[int]
    order: str
    tote: str
    hold: str
    robot: str
    def __init__(self, order: _Optional[str] = ..., tote: _Optional[str] = ..., hold: _Optional[str] = ..., robot: _Optional[str] = ...) -> None: ...

class RegisterWarehouseRequest(_message.Message):
    __slots__ = ("warehouse_id", "request_id", "instance", "order_book_closed", "policy")
    WAREHOUSE_ID_FIELD_NUMBER: _ClassVar[int]
    REQUEST_ID_FIELD_NUMBER: _ClassVar[int]
    INSTANCE_FIELD_NUMBER: _ClassVar[int]
    ORDER_BOOK_CLOSED_FIELD_NUMBER: _ClassVar[int]
    POLICY_FIELD_NUMBER: _ClassVar[int]
    warehouse_id: str
    request_id: str
    instance: Instance
    order_book_closed: bool
    policy: str
    def __init__(self, warehouse_id: _Optional[str] = ..., request_id: _Optional[str] = ..., instance: _Optional[_Union[Instance, _Mapping]] = ..., order_book_closed: _Optional[bool] = ..., policy: _Optional[str] = ...) -> None: ...

class RegisterWarehouseResponse(_message.Message):
    __slots__ = ("warehouse_id", "request_id", "replaced", "summary")
    WAREHOUSE_ID_FIELD_NUMBER: _ClassVar[int]
    REQUEST_ID_FIELD_NUMBER: _ClassVar[int]
    REPLACED_FIELD_NUMBER: _ClassVar[int]
    SUMMARY_FIELD_NUMBER: _ClassVar[int]
    warehouse_id: str
    request_id: str
    replaced: bool
    summary: WarehouseSummary
    def __init__(self, warehouse_id: _Optional[str] = ..., request_id: _Optional[str] = ..., replaced: _Optional[bool] = ..., summary: _Optional[_Union[WarehouseSummary, _Mapping]] = ...) -> None: ...

class ReportEventsRequest(_message.Message):
    __slots__ = ("warehouse_id", "request_id", "events")
    WAREHOUSE_ID_FIELD_NUMBER: _ClassVar[int]
    REQUEST_ID_FIELD_NUMBER: _ClassVar[int]
    EVENTS_FIELD_NUMBER: _ClassVar[int]
    warehouse_id: str
    request_id: str
    events: _containers.RepeatedCompositeFieldContainer[Event]
    def __init__(self, warehouse_id: _Optional[str] = ..., request_id: _Optional[str] = ..., events: _Optional[_Iterable[_Union[Event, _Mapping]]] = ...) -> None: ...

class ReportEventsResponse(_message.Message):
    __slots__ = ("warehouse_id", "request_id", "applied", "summary")
    WAREHOUSE_ID_FIELD_NUMBER: _ClassVar[int]
    REQUEST_ID_FIELD_NUMBER: _ClassVar[int]
    APPLIED_FIELD_NUMBER: _ClassVar[int]
    SUMMARY_FIELD_NUMBER: _ClassVar[int]
    warehouse_id: str
    request_id: str
    applied: int
    summary: WarehouseSummary
    def __init__(self, warehouse_id: _Optional[str] = ..., request_id: _Optional[str] = ..., applied: _Optional[int] = ..., summary: _Optional[_Union[WarehouseSummary, _Mapping]] = ...) -> None: ...

class AssignRequest(_message.Message):
    __slots__ = ("warehouse_id", "request_id", "events", "now_s", "deadline_ms")
    WAREHOUSE_ID_FIELD_NUMBER: _ClassVar[int]
    REQUEST_ID_FIELD_NUMBER: _ClassVar[int]
    EVENTS_FIELD_NUMBER: _ClassVar[int]
    NOW_S_FIELD_NUMBER: _ClassVar[int]
    DEADLINE_MS_FIELD_NUMBER: _ClassVar[int]
    warehouse_id: str
    request_id: str
    events: _containers.RepeatedCompositeFieldContainer[Event]
    now_s: float
    deadline_ms: float
    def __init__(self, warehouse_id: _Optional[str] = ..., request_id: _Optional[str] = ..., events: _Optional[_Iterable[_Union[Event, _Mapping]]] = ..., now_s: _Optional[float] = ..., deadline_ms: _Optional[float] = ...) -> None: ...

class AssignResponse(_message.Message):
    __slots__ = ("warehouse_id", "request_id", "epoch", "now_s", "decision", "policy", "fallback_reason", "timing_ms")
    class TimingMsEntry(_message.Message):
        __slots__ = ("key", "value")
        KEY_FIELD_NUMBER: _ClassVar[int]
        VALUE_FIELD_NUMBER: _ClassVar[int]
        key: str
        value: float
        def __init__(self, key: _Optional[str] = ..., value: _Optional[float] = ...) -> None: ...
    WAREHOUSE_ID_FIELD_NUMBER: _ClassVar[int]
    REQUEST_ID_FIELD_NUMBER: _ClassVar[int]
    EPOCH_FIELD_NUMBER: _ClassVar[int]
    NOW_S_FIELD_NUMBER: _ClassVar[int]
    DECISION_FIELD_NUMBER: _ClassVar[int]
    POLICY_FIELD_NUMBER: _ClassVar[int]
    FALLBACK_REASON_FIELD_NUMBER: _ClassVar[int]
    TIMING_MS_FIELD_NUMBER: _ClassVar[int]
    warehouse_id: str
    request_id: str
    epoch: int
    now_s: float
    decision: Decision
    policy: PolicyParts
    fallback_reason: FallbackReason
    timing_ms: _containers.ScalarMap[str, float]
    def __init__(self, warehouse_id: _Optional[str] = ..., request_id: _Optional[str] = ..., epoch: _Optional[int] = ..., now_s: _Optional[float] = ..., decision: _Optional[_Union[Decision, _Mapping]] = ..., policy: _Optional[_Union[PolicyParts, _Mapping]] = ..., fallback_reason: _Optional[_Union[FallbackReason, str]] = ..., timing_ms: _Optional[_Mapping[str, float]] = ...) -> None: ...

class GetWarehouseRequest(_message.Message):
    __slots__ = ("warehouse_id",)
    WAREHOUSE_ID_FIELD_NUMBER: _ClassVar[int]
    warehouse_id: str
    def __init__(self, warehouse_id: _Optional[str] = ...) -> None: ...

class WarehouseSummary(_message.Message):
    __slots__ = ("warehouse_id", "name", "system", "now_s", "order_book_closed", "orders", "totes", "robots", "events_applied", "decisions", "policy")
    class OrdersEntry(_message.Message):
        __slots__ = ("key", "value")
        KEY_FIELD_NUMBER: _ClassVar[int]
        VALUE_FIELD_NUMBER: _ClassVar[int]
        key: str
        value: int
        def __init__(self, key: _Optional[str] = ..., value: _Optional[int] = ...) -> None: ...
    class TotesEntry(_message.Message):
        __slots__ = ("key", "value")
        KEY_FIELD_NUMBER: _ClassVar[int]
        VALUE_FIELD_NUMBER: _ClassVar[int]
        key: str
        value: int
        def __init__(self, key: _Optional[str] = ..., value: _Optional[int] = ...) -> None: ...
    class RobotsEntry(_message.Message):
        __slots__ = ("key", "value")
        KEY_FIELD_NUMBER: _ClassVar[int]
        VALUE_FIELD_NUMBER: _ClassVar[int]
        key: str
        value: int
        def __init__(self, key: _Optional[str] = ..., value: _Optional[int] = ...) -> None: ...
    WAREHOUSE_ID_FIELD_NUMBER: _ClassVar[int]
    NAME_FIELD_NUMBER: _ClassVar[int]
    SYSTEM_FIELD_NUMBER: _ClassVar[int]
    NOW_S_FIELD_NUMBER: _ClassVar[int]
    ORDER_BOOK_CLOSED_FIELD_NUMBER: _ClassVar[int]
    ORDERS_FIELD_NUMBER: _ClassVar[int]
    TOTES_FIELD_NUMBER: _ClassVar[int]
    ROBOTS_FIELD_NUMBER: _ClassVar[int]
    EVENTS_APPLIED_FIELD_NUMBER: _ClassVar[int]
    DECISIONS_FIELD_NUMBER: _ClassVar[int]
    POLICY_FIELD_NUMBER: _ClassVar[int]
    warehouse_id: str
    name: str
    system: System
    now_s: float
    order_book_closed: bool
    orders: _containers.ScalarMap[str, int]
    totes: _containers.ScalarMap[str, int]
    robots: _containers.ScalarMap[str, int]
    events_applied: int
    decisions: int
    policy: str
    def __init__(self, warehouse_id: _Optional[str] = ..., name: _Optional[str] = ..., system: _Optional[_Union[System, str]] = ..., now_s: _Optional[float] = ..., order_book_closed: _Optional[bool] = ..., orders: _Optional[_Mapping[str, int]] = ..., totes: _Optional[_Mapping[str, int]] = ..., robots: _Optional[_Mapping[str, int]] = ..., events_applied: _Optional[int] = ..., decisions: _Optional[int] = ..., policy: _Optional[str] = ...) -> None: ...
