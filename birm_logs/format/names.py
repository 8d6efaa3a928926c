"""Names of the birm log format in one place: topics, schemas, encodings, metadata, attachments.

Like ``mcap.well_known``: code elsewhere refers to these constants, never to string literals.
"""

from __future__ import annotations

from typing import Final

from birm_logs.format.proto import cycle_pb2
from planner.planners.cycle_record import PLAN_STATUSES, STATUSES
from planner.version import __version__

SCHEMA_VERSION: Final[int] = int(cycle_pb2.SCHEMA_VERSION_CURRENT)
"""Version of ``schemas/birm/cycle.proto``; read from the schema itself."""

VERSION: Final[str] = __version__
"""birm's version (the installed distribution's), written into every log it makes."""


class Topic:
    CYCLE: Final = "/birm/cycle"
    NAMES: Final = "/birm/names"
    EVENT: Final = "/birm/event"


class SchemaName:
    CYCLE: Final = "birm.Cycle"
    NAMES: Final = "birm.NameTable"
    EVENT: Final = "birm.Event"


class FoxgloveTopic:
    """Foxglove's well-known channels of a birm log (birm_logs.format.foxglove_run)."""

    TF: Final = "/tf"
    SCENE: Final = "/birm/scene"
    JOINT_STATES: Final = "/joint_states"
    ROBOT_DESCRIPTION: Final = "/robot_description"
    LOG: Final = "/birm/log"


STRING_SCHEMA: Final = "std_msgs.String"
"""The URDF travels as ``std_msgs.String {string data = 1}``: Foxglove has no string schema of
its own; this is ROS's std_msgs/String in protobuf (declared in foxglove_messages, one field)."""

TOPIC_SCHEMAS: Final[dict[str, str]] = {
    Topic.CYCLE: SchemaName.CYCLE,
    Topic.NAMES: SchemaName.NAMES,
    Topic.EVENT: SchemaName.EVENT,
}

MESSAGE_ENCODING: Final = "protobuf"
SCHEMA_ENCODING: Final = "protobuf"
PROFILE: Final = ""
"""MCAP profile: none is registered for protobuf."""


class Compression:
    """Chunk compressions the recorder writes (the reader also reads uncompressed chunks)."""

    LZ4: Final = "lz4"
    ZSTD: Final = "zstd"
    ALL: Final = (LZ4, ZSTD)


COMPRESSION: Final = Compression.LZ4
"""The recorder's default: lz4 decompresses ~4x faster than zstd, so a read's floor falls
below issue 18's 1 µs a cycle (0.42-0.49 against 1.22-1.29 µs, tests/benchmarks/README.md);
its files are 12-20 % larger (zstd stays selectable)."""


class Metadata:
    RUN: Final = "birm.run"
    """The run description, once per file."""


STATUS_PREFIX: Final = "status: "
"""Start of the /birm/event text a recording cut short ends with (``status: interrupted by
SIGINT after N cycles``, ``status: failed after N cycles: ...``); a log without one ended
normally, or (no summary) was cut by a crash."""
STATUS_INTERRUPTED: Final = "interrupted"


class RunKey:
    """Keys of the ``birm.run`` metadata record (all values are strings)."""

    PLANNER: Final = "planner"
    SOLVER: Final = "solver"
    EE_FRAME: Final = "ee_frame"
    DT: Final = "dt"
    LIMITS: Final = (
        "limits"  # JSON {"q_min": [...], "q_max": [...], "dq_max": [...], "ddq_max": [...]}
    )
    OBSTACLES: Final = "obstacles"  # JSON [{"name": str, "vertices": [[x, y, z], ...]}, ...]
    D_S: Final = "d_s"
    DELTA: Final = "delta"
    SCENARIO: Final = "scenario"
    SOFTWARE_VERSION: Final = "software_version"
    SCHEMA_VERSION: Final = "schema_version"
    SETTINGS: Final = "settings"  # JSON object
    START_TIME_NS: Final = "start_time_ns"  # wall clock (ns since epoch) of t = 0
    SOURCE: Final = "source"  # LogSource; absent in logs made before it existed: planner
    CHECKSUM: Final = "checksum"  # crc32 (hex) of the other keys, see birm_logs.format.run_metadata


class LogSource:
    """Values of ``birm.run`` ``source``: which fields the cycles of a log carry."""

    PLANNER: Final = "planner"
    """A planner's loop: every field of ``birm.Cycle``."""
    FIELD: Final = "field"
    """Measured data brought in by ``birm import``: ``t``, ``index``, ``q``, ``dq`` and, when
    measured, ``x_ref``/``xdot_ref`` and ``base_pose``; no planner field is written."""


LOG_SOURCES: Final = (LogSource.PLANNER, LogSource.FIELD)
MEASURED_VECTORS: Final = ("q", "dq")
"""Fields every cycle of a field log carries."""
MEASURED_OPTIONAL: Final = ("x_ref", "xdot_ref", "base_pose")
"""Fields a field log carries in every cycle or in none (a reference or a pose topic)."""


class SchemaKey:
    """Keys of the schema metadata of the cycles table (Arrow / Parquet)."""

    SCHEMA_VERSION: Final = "birm.schema_version"
    SOURCE: Final = "birm.source"
    JOINT_NAMES: Final = "birm.joint_names"
    """JSON list of the URDF's joint names, in the order of the ``_0`` … ``_{n-1}`` columns."""


class Attachment:
    URDF: Final = "robot.urdf"
    URDF_MEDIA_TYPE: Final = "application/xml"
    SCENARIO: Final = "scenario.toml"
    SCENARIO_MEDIA_TYPE: Final = "application/toml"


CHANNEL_SCHEMA_VERSION_KEY: Final = "schema_version"
"""Key in the metadata of every birm channel."""

STATUS_NAMES: Final[dict[int, str]] = dict(
    sorted(
        {
            cycle_pb2.STATUS_UNSPECIFIED: "unspecified",
            # a planner status without a `birm.Status` value fails here, at import
            **{cycle_pb2.Status.Value(f"STATUS_{s.upper()}"): s for s in STATUSES},
        }.items()
    )
)
"""``birm.Status`` value -> name: the planner's ``STATUSES`` plus ``unspecified`` (a writer
left it unset), in value order (the readers use the value as the category code)."""
STATUS_VALUES: Final[dict[str, int]] = {v: k for k, v in STATUS_NAMES.items()}

PLAN_STATUS_NAMES: Final[dict[int, str]] = dict(
    sorted(
        {
            cycle_pb2.PLAN_STATUS_UNSPECIFIED: "",  # the planner has no plan layer
            # a plan state without a `birm.PlanStatus` value fails here, at import
            **{cycle_pb2.PlanStatus.Value(f"PLAN_STATUS_{s.upper()}"): s for s in PLAN_STATUSES},
        }.items()
    )
)
PLAN_STATUS_VALUES: Final[dict[str, int]] = {v: k for k, v in PLAN_STATUS_NAMES.items() if v}
REPLAN_EVENT_PREFIX: Final = "replan "
"""/birm/event texts of re-plan events start with this, then a JSON object."""
