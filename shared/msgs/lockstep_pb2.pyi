from shared.msgs import header_pb2 as _header_pb2
from google.protobuf.internal import containers as _containers
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class LockstepMark(_message.Message):
    __slots__ = ("topic", "source", "seq")
    TOPIC_FIELD_NUMBER: _ClassVar[int]
    SOURCE_FIELD_NUMBER: _ClassVar[int]
    SEQ_FIELD_NUMBER: _ClassVar[int]
    topic: str
    source: str
    seq: int
    def __init__(self, topic: _Optional[str] = ..., source: _Optional[str] = ..., seq: _Optional[int] = ...) -> None: ...

class LockstepTick(_message.Message):
    __slots__ = ("header", "tick", "inputs")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    TICK_FIELD_NUMBER: _ClassVar[int]
    INPUTS_FIELD_NUMBER: _ClassVar[int]
    header: _header_pb2.Header
    tick: int
    inputs: _containers.RepeatedCompositeFieldContainer[LockstepMark]
    def __init__(self, header: _Optional[_Union[_header_pb2.Header, _Mapping]] = ..., tick: _Optional[int] = ..., inputs: _Optional[_Iterable[_Union[LockstepMark, _Mapping]]] = ...) -> None: ...

class LockstepDone(_message.Message):
    __slots__ = ("header", "tick", "outputs", "error")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    TICK_FIELD_NUMBER: _ClassVar[int]
    OUTPUTS_FIELD_NUMBER: _ClassVar[int]
    ERROR_FIELD_NUMBER: _ClassVar[int]
    header: _header_pb2.Header
    tick: int
    outputs: _containers.RepeatedCompositeFieldContainer[LockstepMark]
    error: str
    def __init__(self, header: _Optional[_Union[_header_pb2.Header, _Mapping]] = ..., tick: _Optional[int] = ..., outputs: _Optional[_Iterable[_Union[LockstepMark, _Mapping]]] = ..., error: _Optional[str] = ...) -> None: ...

class LockstepJoin(_message.Message):
    __slots__ = ("header", "participant", "period_ticks", "phase_ticks", "latency_ticks", "trigger", "inputs", "outputs")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    PARTICIPANT_FIELD_NUMBER: _ClassVar[int]
    PERIOD_TICKS_FIELD_NUMBER: _ClassVar[int]
    PHASE_TICKS_FIELD_NUMBER: _ClassVar[int]
    LATENCY_TICKS_FIELD_NUMBER: _ClassVar[int]
    TRIGGER_FIELD_NUMBER: _ClassVar[int]
    INPUTS_FIELD_NUMBER: _ClassVar[int]
    OUTPUTS_FIELD_NUMBER: _ClassVar[int]
    header: _header_pb2.Header
    participant: str
    period_ticks: int
    phase_ticks: int
    latency_ticks: int
    trigger: str
    inputs: _containers.RepeatedScalarFieldContainer[str]
    outputs: _containers.RepeatedScalarFieldContainer[str]
    def __init__(self, header: _Optional[_Union[_header_pb2.Header, _Mapping]] = ..., participant: _Optional[str] = ..., period_ticks: _Optional[int] = ..., phase_ticks: _Optional[int] = ..., latency_ticks: _Optional[int] = ..., trigger: _Optional[str] = ..., inputs: _Optional[_Iterable[str]] = ..., outputs: _Optional[_Iterable[str]] = ...) -> None: ...
