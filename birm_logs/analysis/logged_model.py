"""What a log carries once, ready for computation: the robot (the log's URDF and end-effector
frame), the logged joint limits, the obstacle polytopes and Δt (`LoggedModel`), and the cycle
columns the analysis reads (`NEEDED_COLUMNS`, names as `birm_logs.read_cycles`)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from planner.geometry.polytope import ConvexPolytope, PolytopeSet
from planner.planners.cycle_record import RunInfo
from planner.robot.model import JointLimits, RobotModel

FloatArray = NDArray[np.float64]


def cols(prefix: str, n: int) -> list[str]:
    """``prefix_0`` … ``prefix_{n-1}``: the one joint-indexing convention of columns and keys."""
    return [f"{prefix}_{i}" for i in range(n)]


JOINT_PREFIXES = ("q", "dq")
XREF_COLS = cols("x_ref", 3)
POSE_COLS = cols("base_pose", 7)
SCALAR_COLUMNS = ("t", "index", "status", "iterations", "solve_time", "min_clearance")


def needed_columns(n: int) -> tuple[str, ...]:
    """The columns the analysis reads for a robot of n joints (a reader may load only these)."""
    return (
        *SCALAR_COLUMNS[:2],
        *cols("q", n),
        *cols("dq", n),
        *XREF_COLS,
        *POSE_COLS,
        *SCALAR_COLUMNS[2:],
    )


NEEDED_COLUMNS: tuple[str, ...] = needed_columns(1)
"""The columns the analysis reads, naming each per-joint family once (``q_0``, ``dq_0``):
`iter_log_chunks` widens a family to the log's joint count, from its URDF."""


@dataclass
class LoggedModel:
    """What the log carries once, ready for computation: the robot, the limits, the bridge."""

    robot: RobotModel
    limits: JointLimits
    obstacles: PolytopeSet | None
    dt: float
    info: RunInfo
    shape_joint: NDArray[np.intp] = field(init=False)
    shape_a: FloatArray = field(init=False)
    shape_b: FloatArray = field(init=False)
    shape_radius: FloatArray = field(init=False)

    def __post_init__(self) -> None:
        shapes = self.robot.collision_shapes
        self.shape_joint = np.array([s.joint_index for s in shapes], dtype=np.intp)
        self.shape_a = np.array([s.a for s in shapes], dtype=float).reshape(-1, 3)
        self.shape_b = np.array([s.b for s in shapes], dtype=float).reshape(-1, 3)
        self.shape_radius = np.array([s.radius for s in shapes], dtype=float)

    @property
    def n(self) -> int:
        """Joints of the logged robot."""
        return self.robot.n

    @property
    def joint_names(self) -> list[str]:
        return list(self.robot.joint_names)

    @property
    def shape_names(self) -> list[str]:
        return [s.name for s in self.robot.collision_shapes]


def logged_model(info: RunInfo) -> LoggedModel:
    """Build the robot (the log's URDF and end-effector frame), limits and obstacles of a log."""
    robot = RobotModel(info.urdf, info.ee_frame)
    limits = JointLimits.from_dict(info.limits)
    polys = [
        ConvexPolytope(str(o["name"]), np.asarray(o["vertices"], dtype=float))
        for o in info.obstacles
    ]
    return LoggedModel(robot, limits, PolytopeSet(polys) if polys else None, float(info.dt), info)
