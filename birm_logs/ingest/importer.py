"""``birm import``: a ROS 2 bag or a CSV file to a field log, on the robot of a scenario or of a
URDF."""

from __future__ import annotations

from pathlib import Path

from birm_logs.errors import ImportInputError
from birm_logs.format.names import COMPRESSION
from birm_logs.ingest.csv_table import read_csv_table
from birm_logs.ingest.field_log import FieldLogSummary, write_field_log
from birm_logs.ingest.robot import FieldRobot, robot_from_scenario, robot_from_urdf
from birm_logs.ingest.ros2 import BagTopics, read_ros2_bag


def field_robot(scenario: str | None, urdf: Path | None, ee_frame: str | None) -> FieldRobot:
    """The robot of exactly one of ``scenario`` (built-in name or TOML) and ``urdf``."""
    if (scenario is None) == (urdf is None):
        raise ImportInputError(
            "name the robot with exactly one of --scenario (replayable: bridge, limits, path) "
            "and --urdf (any robot)"
        )
    if scenario is not None:
        if ee_frame is not None:
            raise ImportInputError("--ee-frame goes with --urdf (a scenario names its own)")
        return robot_from_scenario(scenario)
    assert urdf is not None
    return robot_from_urdf(urdf, ee_frame)


def import_ros2(
    bag: Path,
    out: Path,
    robot: FieldRobot,
    *,
    joint_map: dict[str, str] | None = None,
    topics: BagTopics | None = None,
    foxglove: bool = True,
    compression: str = COMPRESSION,
) -> FieldLogSummary:
    measured, settings = read_ros2_bag(
        bag, robot.joint_names, joint_map or {}, topics or BagTopics()
    )
    return write_field_log(
        out,
        robot,
        measured,
        source=bag,
        settings=settings,
        foxglove=foxglove,
        compression=compression,
    )


def import_csv(
    table: Path,
    out: Path,
    robot: FieldRobot,
    *,
    joint_map: dict[str, str] | None = None,
    foxglove: bool = True,
    compression: str = COMPRESSION,
) -> FieldLogSummary:
    measured, settings = read_csv_table(table, robot.joint_names, joint_map or {})
    return write_field_log(
        out,
        robot,
        measured,
        source=table,
        settings=settings,
        foxglove=foxglove,
        compression=compression,
    )
