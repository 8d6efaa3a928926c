"""`birm import ros2|csv`: field data recorded by other tools into a measured-only birm log."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from cli.errors import handle_errors
from cli.files import refuse_overwrite
from cli.options import DEFAULT_COMPRESSION, CompressionOption, Foxglove, OutFile

import_app = typer.Typer(
    help="Field data (ROS 2 bags, CSV) into a measured-only birm log (source = field).",
    no_args_is_help=True,
)

Scenario = Annotated[
    str | None,
    typer.Option(
        help="The robot, limits and bridge of a built-in scenario or a TOML file "
        "(the log can then be replayed)."
    ),
]
Urdf = Annotated[
    Path | None,
    typer.Option(help="Any robot's URDF (limits from it; no obstacles, nothing to replay)."),
]
EeFrame = Annotated[
    str | None,
    typer.Option(help="End-effector frame of --urdf (default: its last link)."),
]
JointMap = Annotated[
    str | None,
    typer.Option(
        help="Recorded joint names to URDF joint names, e.g. a=joint1,b=joint2 "
        "(unlisted names must be URDF joint names)."
    ),
]


def _report(summary: object) -> None:
    from birm_logs.ingest.field_log import FieldLogSummary

    assert isinstance(summary, FieldLogSummary)
    typer.echo(
        f"wrote {summary.out} ({summary.cycles} cycles over {summary.duration_s:.3f} s, "
        f"median step {summary.dt:.6g} s, velocities {summary.velocity})"
    )


@import_app.command("ros2")
@handle_errors
def ros2(
    bag: Annotated[Path, typer.Argument(help="ROS 2 bag: its directory, or its .db3/.mcap file.")],
    output: OutFile,
    scenario: Scenario = None,
    urdf: Urdf = None,
    ee_frame: EeFrame = None,
    joint_map: JointMap = None,
    joint_topic: Annotated[
        str, typer.Option(help="sensor_msgs/msg/JointState topic.")
    ] = "/joint_states",
    pose_topic: Annotated[
        str | None,
        typer.Option(
            help="Platform pose in the world (bridge) frame: PoseStamped, Odometry, "
            "PoseWithCovarianceStamped or TFMessage (/tf, with --pose-frame)."
        ),
    ] = None,
    pose_frame: Annotated[
        str | None, typer.Option(help="Child frame of the platform on a TFMessage pose topic.")
    ] = None,
    reference_topic: Annotated[
        str | None,
        typer.Option(help="geometry_msgs/msg/PointStamped end-effector reference (world frame)."),
    ] = None,
    foxglove: Foxglove = True,
    compression: CompressionOption = DEFAULT_COMPRESSION,
) -> None:
    """A ROS 2 bag (sqlite3 or MCAP storage) to a field log; stamps from the message headers."""
    from birm_logs.ingest.importer import field_robot, import_ros2
    from birm_logs.ingest.robot import parse_joint_map
    from birm_logs.ingest.ros2 import BagTopics

    refuse_overwrite([bag, *([urdf] if urdf else [])], [output])
    robot = field_robot(scenario, urdf, ee_frame)
    topics = BagTopics(joint_topic, pose_topic, pose_frame, reference_topic)
    _report(
        import_ros2(
            bag,
            output,
            robot,
            joint_map=parse_joint_map(joint_map),
            topics=topics,
            foxglove=foxglove,
            compression=compression.value,
        )
    )


@import_app.command("csv")
@handle_errors
def csv(
    table: Annotated[
        Path,
        typer.Argument(
            help="CSV with a header: t (s), one column per joint (URDF name or q_I), "
            "optional dq_NAME / dq_I."
        ),
    ],
    output: OutFile,
    scenario: Scenario = None,
    urdf: Urdf = None,
    ee_frame: EeFrame = None,
    joint_map: JointMap = None,
    foxglove: Foxglove = True,
    compression: CompressionOption = DEFAULT_COMPRESSION,
) -> None:
    """A CSV of joint samples to a field log."""
    from birm_logs.ingest.importer import field_robot, import_csv
    from birm_logs.ingest.robot import parse_joint_map

    refuse_overwrite([table, *([urdf] if urdf else [])], [output])
    robot = field_robot(scenario, urdf, ee_frame)
    _report(
        import_csv(
            table,
            output,
            robot,
            joint_map=parse_joint_map(joint_map),
            foxglove=foxglove,
            compression=compression.value,
        )
    )
