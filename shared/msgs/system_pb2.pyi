from shared.msgs import header_pb2 as _header_pb2
from google.protobuf.internal import containers as _containers
from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class EventType(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    EVENT_INFO: _ClassVar[EventType]
    EVENT_CONTACT: _ClassVar[EventType]
    EVENT_FALL: _ClassVar[EventType]
    EVENT_COLLISION: _ClassVar[EventType]
    EVENT_GOAL_REACHED: _ClassVar[EventType]
    EVENT_FAULT: _ClassVar[EventType]
    EVENT_MODE_CHANGE: _ClassVar[EventType]
    EVENT_PEER_LOST: _ClassVar[EventType]
    EVENT_PEER_JOINED: _ClassVar[EventType]
EVENT_INFO: EventType
EVENT_CONTACT: EventType
EVENT_FALL: EventType
EVENT_COLLISION: EventType
EVENT_GOAL_REACHED: EventType
EVENT_FAULT: EventType
EVENT_MODE_CHANGE: EventType
EVENT_PEER_LOST: EventType
EVENT_PEER_JOINED: EventType

class LoopStats(_message.Message):
    __slots__ = ("nominal_period_us", "runtime_p50_us", "runtime_p99_us", "runtime_max_us", "period_p50_us", "period_p99_us", "period_max_us", "cycles", "missed_deadlines", "overruns", "slow", "window_cycles")
    NOMINAL_PERIOD_US_FIELD_NUMBER: _ClassVar[int]
    RUNTIME_P50_US_FIELD_NUMBER: _ClassVar[int]
    RUNTIME_P99_US_FIELD_NUMBER: _ClassVar[int]
    RUNTIME_MAX_US_FIELD_NUMBER: _ClassVar[int]
    PERIOD_P50_US_FIELD_NUMBER: _ClassVar[int]
    PERIOD_P99_US_FIELD_NUMBER: _ClassVar[int]
    PERIOD_MAX_US_FIELD_NUMBER: _ClassVar[int]
    CYCLES_FIELD_NUMBER: _ClassVar[int]
    MISSED_DEADLINES_FIELD_NUMBER: _ClassVar[int]
    OVERRUNS_FIELD_NUMBER: _ClassVar[int]
    SLOW_FIELD_NUMBER: _ClassVar[int]
    WINDOW_CYCLES_FIELD_NUMBER: _ClassVar[int]
    nominal_period_us: float
    runtime_p50_us: float
    runtime_p99_us: float
    runtime_max_us: float
    period_p50_us: float
    period_p99_us: float
    period_max_us: float
    cycles: int
    missed_deadlines: int
    overruns: int
    slow: bool
    window_cycles: int
    def __init__(self, nominal_period_us: _Optional[float] = ..., runtime_p50_us: _Optional[float] = ..., runtime_p99_us: _Optional[float] = ..., runtime_max_us: _Optional[float] = ..., period_p50_us: _Optional[float] = ..., period_p99_us: _Optional[float] = ..., period_max_us: _Optional[float] = ..., cycles: _Optional[int] = ..., missed_deadlines: _Optional[int] = ..., overruns: _Optional[int] = ..., slow: _Optional[bool] = ..., window_cycles: _Optional[int] = ...) -> None: ...

class Counter(_message.Message):
    __slots__ = ("name", "value")
    NAME_FIELD_NUMBER: _ClassVar[int]
    VALUE_FIELD_NUMBER: _ClassVar[int]
    name: str
    value: int
    def __init__(self, name: _Optional[str] = ..., value: _Optional[int] = ...) -> None: ...

class Latency(_message.Message):
    __slots__ = ("name", "count", "p50_us", "p90_us", "p99_us", "max_us", "window")
    NAME_FIELD_NUMBER: _ClassVar[int]
    COUNT_FIELD_NUMBER: _ClassVar[int]
    P50_US_FIELD_NUMBER: _ClassVar[int]
    P90_US_FIELD_NUMBER: _ClassVar[int]
    P99_US_FIELD_NUMBER: _ClassVar[int]
    MAX_US_FIELD_NUMBER: _ClassVar[int]
    WINDOW_FIELD_NUMBER: _ClassVar[int]
    name: str
    count: int
    p50_us: float
    p90_us: float
    p99_us: float
    max_us: float
    window: int
    def __init__(self, name: _Optional[str] = ..., count: _Optional[int] = ..., p50_us: _Optional[float] = ..., p90_us: _Optional[float] = ..., p99_us: _Optional[float] = ..., max_us: _Optional[float] = ..., window: _Optional[int] = ...) -> None: ...

class Diagnostics(_message.Message):
    __slots__ = ("header", "service", "state", "loop", "counters", "realtime_scheduling", "rss_mb", "pid", "latencies")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    SERVICE_FIELD_NUMBER: _ClassVar[int]
    STATE_FIELD_NUMBER: _ClassVar[int]
    LOOP_FIELD_NUMBER: _ClassVar[int]
    COUNTERS_FIELD_NUMBER: _ClassVar[int]
    REALTIME_SCHEDULING_FIELD_NUMBER: _ClassVar[int]
    RSS_MB_FIELD_NUMBER: _ClassVar[int]
    PID_FIELD_NUMBER: _ClassVar[int]
    LATENCIES_FIELD_NUMBER: _ClassVar[int]
    header: _header_pb2.Header
    service: str
    state: str
    loop: LoopStats
    counters: _containers.RepeatedCompositeFieldContainer[Counter]
    realtime_scheduling: bool
    rss_mb: float
    pid: int
    latencies: _containers.RepeatedCompositeFieldContainer[Latency]
    def __init__(self, header: _Optional[_Union[_header_pb2.Header, _Mapping]] = ..., service: _Optional[str] = ..., state: _Optional[str] = ..., loop: _Optional[_Union[LoopStats, _Mapping]] = ..., counters: _Optional[_Iterable[_Union[Counter, _Mapping]]] = ..., realtime_scheduling: _Optional[bool] = ..., rss_mb: _Optional[float] = ..., pid: _Optional[int] = ..., latencies: _Optional[_Iterable[_Union[Latency, _Mapping]]] = ...) -> None: ...

class Event(_message.Message):
    __slots__ = ("header", "type", "text", "value", "subject_id")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    TYPE_FIELD_NUMBER: _ClassVar[int]
    TEXT_FIELD_NUMBER: _ClassVar[int]
    VALUE_FIELD_NUMBER: _ClassVar[int]
    SUBJECT_ID_FIELD_NUMBER: _ClassVar[int]
    header: _header_pb2.Header
    type: EventType
    text: str
    value: float
    subject_id: int
    def __init__(self, header: _Optional[_Union[_header_pb2.Header, _Mapping]] = ..., type: _Optional[_Union[EventType, str]] = ..., text: _Optional[str] = ..., value: _Optional[float] = ..., subject_id: _Optional[int] = ...) -> None: ...

class Heartbeat(_message.Message):
    __slots__ = ("header", "service", "loop_cycles", "period_s")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    SERVICE_FIELD_NUMBER: _ClassVar[int]
    LOOP_CYCLES_FIELD_NUMBER: _ClassVar[int]
    PERIOD_S_FIELD_NUMBER: _ClassVar[int]
    header: _header_pb2.Header
    service: str
    loop_cycles: int
    period_s: float
    def __init__(self, header: _Optional[_Union[_header_pb2.Header, _Mapping]] = ..., service: _Optional[str] = ..., loop_cycles: _Optional[int] = ..., period_s: _Optional[float] = ...) -> None: ...

class Clock(_message.Message):
    __slots__ = ("header", "sim_time_s", "rate")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    SIM_TIME_S_FIELD_NUMBER: _ClassVar[int]
    RATE_FIELD_NUMBER: _ClassVar[int]
    header: _header_pb2.Header
    sim_time_s: float
    rate: float
    def __init__(self, header: _Optional[_Union[_header_pb2.Header, _Mapping]] = ..., sim_time_s: _Optional[float] = ..., rate: _Optional[float] = ...) -> None: ...

class LinkOffer(_message.Message):
    __slots__ = ("header", "address", "session")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    ADDRESS_FIELD_NUMBER: _ClassVar[int]
    SESSION_FIELD_NUMBER: _ClassVar[int]
    header: _header_pb2.Header
    address: str
    session: int
    def __init__(self, header: _Optional[_Union[_header_pb2.Header, _Mapping]] = ..., address: _Optional[str] = ..., session: _Optional[int] = ...) -> None: ...

class Batch(_message.Message):
    __slots__ = ("header", "items", "stamp_ns")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    ITEMS_FIELD_NUMBER: _ClassVar[int]
    STAMP_NS_FIELD_NUMBER: _ClassVar[int]
    header: _header_pb2.Header
    items: _containers.RepeatedScalarFieldContainer[bytes]
    stamp_ns: _containers.RepeatedScalarFieldContainer[int]
    def __init__(self, header: _Optional[_Union[_header_pb2.Header, _Mapping]] = ..., items: _Optional[_Iterable[bytes]] = ..., stamp_ns: _Optional[_Iterable[int]] = ...) -> None: ...
