from google.protobuf.internal import containers as _containers
from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class SchemaVersion(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    SCHEMA_VERSION_UNSPECIFIED: _ClassVar[SchemaVersion]
    SCHEMA_VERSION_CURRENT: _ClassVar[SchemaVersion]

class Status(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    STATUS_UNSPECIFIED: _ClassVar[Status]
    STATUS_OK: _ClassVar[Status]
    STATUS_RELAXED: _ClassVar[Status]
    STATUS_INFEASIBLE: _ClassVar[Status]
    STATUS_ERROR: _ClassVar[Status]
SCHEMA_VERSION_UNSPECIFIED: SchemaVersion
SCHEMA_VERSION_CURRENT: SchemaVersion
STATUS_UNSPECIFIED: Status
STATUS_OK: Status
STATUS_RELAXED: Status
STATUS_INFEASIBLE: Status
STATUS_ERROR: Status

class Cycle(_message.Message):
    __slots__ = ("t", "index", "q", "dq", "dq_cmd", "lower", "upper", "x", "x_ref", "xdot_ref", "xdot_task", "a_rows", "b", "distances", "distance_points", "distance_obstacles", "active", "iterations", "residual", "solve_time", "status", "kinetic_energy", "base_pose", "min_clearance")
    T_FIELD_NUMBER: _ClassVar[int]
    INDEX_FIELD_NUMBER: _ClassVar[int]
    Q_FIELD_NUMBER: _ClassVar[int]
    DQ_FIELD_NUMBER: _ClassVar[int]
    DQ_CMD_FIELD_NUMBER: _ClassVar[int]
    LOWER_FIELD_NUMBER: _ClassVar[int]
    UPPER_FIELD_NUMBER: _ClassVar[int]
    X_FIELD_NUMBER: _ClassVar[int]
    X_REF_FIELD_NUMBER: _ClassVar[int]
    XDOT_REF_FIELD_NUMBER: _ClassVar[int]
    XDOT_TASK_FIELD_NUMBER: _ClassVar[int]
    A_ROWS_FIELD_NUMBER: _ClassVar[int]
    B_FIELD_NUMBER: _ClassVar[int]
    DISTANCES_FIELD_NUMBER: _ClassVar[int]
    DISTANCE_POINTS_FIELD_NUMBER: _ClassVar[int]
    DISTANCE_OBSTACLES_FIELD_NUMBER: _ClassVar[int]
    ACTIVE_FIELD_NUMBER: _ClassVar[int]
    ITERATIONS_FIELD_NUMBER: _ClassVar[int]
    RESIDUAL_FIELD_NUMBER: _ClassVar[int]
    SOLVE_TIME_FIELD_NUMBER: _ClassVar[int]
    STATUS_FIELD_NUMBER: _ClassVar[int]
    KINETIC_ENERGY_FIELD_NUMBER: _ClassVar[int]
    BASE_POSE_FIELD_NUMBER: _ClassVar[int]
    MIN_CLEARANCE_FIELD_NUMBER: _ClassVar[int]
    t: float
    index: int
    q: _containers.RepeatedScalarFieldContainer[float]
    dq: _containers.RepeatedScalarFieldContainer[float]
    dq_cmd: _containers.RepeatedScalarFieldContainer[float]
    lower: _containers.RepeatedScalarFieldContainer[float]
    upper: _containers.RepeatedScalarFieldContainer[float]
    x: _containers.RepeatedScalarFieldContainer[float]
    x_ref: _containers.RepeatedScalarFieldContainer[float]
    xdot_ref: _containers.RepeatedScalarFieldContainer[float]
    xdot_task: _containers.RepeatedScalarFieldContainer[float]
    a_rows: _containers.RepeatedScalarFieldContainer[float]
    b: _containers.RepeatedScalarFieldContainer[float]
    distances: _containers.RepeatedScalarFieldContainer[float]
    distance_points: _containers.RepeatedScalarFieldContainer[int]
    distance_obstacles: _containers.RepeatedScalarFieldContainer[int]
    active: _containers.RepeatedScalarFieldContainer[int]
    iterations: int
    residual: float
    solve_time: float
    status: Status
    kinetic_energy: float
    base_pose: _containers.RepeatedScalarFieldContainer[float]
    min_clearance: float
    def __init__(self, t: _Optional[float] = ..., index: _Optional[int] = ..., q: _Optional[_Iterable[float]] = ..., dq: _Optional[_Iterable[float]] = ..., dq_cmd: _Optional[_Iterable[float]] = ..., lower: _Optional[_Iterable[float]] = ..., upper: _Optional[_Iterable[float]] = ..., x: _Optional[_Iterable[float]] = ..., x_ref: _Optional[_Iterable[float]] = ..., xdot_ref: _Optional[_Iterable[float]] = ..., xdot_task: _Optional[_Iterable[float]] = ..., a_rows: _Optional[_Iterable[float]] = ..., b: _Optional[_Iterable[float]] = ..., distances: _Optional[_Iterable[float]] = ..., distance_points: _Optional[_Iterable[int]] = ..., distance_obstacles: _Optional[_Iterable[int]] = ..., active: _Optional[_Iterable[int]] = ..., iterations: _Optional[int] = ..., residual: _Optional[float] = ..., solve_time: _Optional[float] = ..., status: _Optional[_Union[Status, str]] = ..., kinetic_energy: _Optional[float] = ..., base_pose: _Optional[_Iterable[float]] = ..., min_clearance: _Optional[float] = ...) -> None: ...

class NameTable(_message.Message):
    __slots__ = ("robot_points", "obstacles")
    ROBOT_POINTS_FIELD_NUMBER: _ClassVar[int]
    OBSTACLES_FIELD_NUMBER: _ClassVar[int]
    robot_points: _containers.RepeatedScalarFieldContainer[str]
    obstacles: _containers.RepeatedScalarFieldContainer[str]
    def __init__(self, robot_points: _Optional[_Iterable[str]] = ..., obstacles: _Optional[_Iterable[str]] = ...) -> None: ...

class Event(_message.Message):
    __slots__ = ("t", "index", "level", "text")
    class Level(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
        __slots__ = ()
        LEVEL_UNSPECIFIED: _ClassVar[Event.Level]
        LEVEL_DEBUG: _ClassVar[Event.Level]
        LEVEL_INFO: _ClassVar[Event.Level]
        LEVEL_WARNING: _ClassVar[Event.Level]
        LEVEL_ERROR: _ClassVar[Event.Level]
    LEVEL_UNSPECIFIED: Event.Level
    LEVEL_DEBUG: Event.Level
    LEVEL_INFO: Event.Level
    LEVEL_WARNING: Event.Level
    LEVEL_ERROR: Event.Level
    T_FIELD_NUMBER: _ClassVar[int]
    INDEX_FIELD_NUMBER: _ClassVar[int]
    LEVEL_FIELD_NUMBER: _ClassVar[int]
    TEXT_FIELD_NUMBER: _ClassVar[int]
    t: float
    index: int
    level: Event.Level
    text: str
    def __init__(self, t: _Optional[float] = ..., index: _Optional[int] = ..., level: _Optional[_Union[Event.Level, str]] = ..., text: _Optional[str] = ...) -> None: ...
