"""``/birm/scene`` (foxglove.SceneUpdate): the bridge and the robot's capsules once, and the
nearest robot↔bridge pair as a line coloured by its clearance against d_s.

The capsules are entities in their links' frames with ``frame_locked``, so they follow /tf and
are sent once. The nearest pair is the one the cycle records; its witness points are found
again (`NearestPair`, ~50 µs), so a run sends it at a decimated rate (`FoxgloveRun`).
"""

from __future__ import annotations

from collections.abc import Sequence
from ctypes import c_int

import numpy as np
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.CylinderPrimitive_pb2 import CylinderPrimitive
from foxglove_schemas_protobuf.LinePrimitive_pb2 import LinePrimitive
from foxglove_schemas_protobuf.Point3_pb2 import Point3
from foxglove_schemas_protobuf.Pose_pb2 import Pose
from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from foxglove_schemas_protobuf.SpherePrimitive_pb2 import SpherePrimitive
from foxglove_schemas_protobuf.TriangleListPrimitive_pb2 import TriangleListPrimitive
from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
from google.protobuf.timestamp_pb2 import Timestamp

from birm_logs.format.foxglove_messages import PatchedMessage, clearance_color, rgba, timestamp
from birm_logs.format.foxglove_robot import (
    WORLD_FRAME,
    Capsule,
    FloatArray,
    RobotFrames,
    hull_triangles,
)
from planner.planners.cycle_record import CycleRecord, RunInfo
from planner.robot.frames import pose_rotation_translation

NEAREST_ID = "nearest_pair"
_BRIDGE = rgba(0.55, 0.58, 0.62, 0.6)
_ROBOT = rgba(0.95, 0.55, 0.1, 0.45)


def _point(p: FloatArray | Sequence[float]) -> Point3:
    return Point3(x=float(p[0]), y=float(p[1]), z=float(p[2]))


def _z_to(d: FloatArray) -> Quaternion:
    """The rotation taking +z onto the unit vector ``d``."""
    z = np.array([0.0, 0.0, 1.0])
    c = float(np.dot(z, d))
    axis = np.cross(z, d)
    s = float(np.linalg.norm(axis))
    if s < 1e-12:
        return Quaternion(w=1.0) if c > 0 else Quaternion(x=1.0, w=0.0)
    axis /= s
    half = 0.5 * np.arctan2(s, c)
    return Quaternion(
        x=float(axis[0] * np.sin(half)),
        y=float(axis[1] * np.sin(half)),
        z=float(axis[2] * np.sin(half)),
        w=float(np.cos(half)),
    )


def capsule_entity(c: Capsule, t_ns: int) -> SceneEntity:
    ent = SceneEntity(
        timestamp=timestamp(t_ns), frame_id=c.frame, id=f"capsule/{c.name}", frame_locked=True
    )
    d = np.asarray(c.b, float) - np.asarray(c.a, float)
    length = float(np.linalg.norm(d))
    diameter = 2.0 * c.radius
    for end in (c.a, c.b) if length > 0 else (c.a,):
        ent.spheres.append(
            SpherePrimitive(
                pose=Pose(
                    position=Vector3(x=end[0], y=end[1], z=end[2]), orientation=Quaternion(w=1)
                ),
                size=Vector3(x=diameter, y=diameter, z=diameter),
                color=_ROBOT,
            )
        )
    if length > 0:
        mid = 0.5 * (np.asarray(c.a) + np.asarray(c.b))
        ent.cylinders.append(
            CylinderPrimitive(
                pose=Pose(
                    position=Vector3(x=mid[0], y=mid[1], z=mid[2]), orientation=_z_to(d / length)
                ),
                size=Vector3(x=diameter, y=diameter, z=length),
                bottom_scale=1.0,
                top_scale=1.0,
                color=_ROBOT,
            )
        )
    return ent


def bridge_entity(name: str, vertices: object, t_ns: int) -> SceneEntity:
    tris = hull_triangles(vertices)
    return SceneEntity(
        timestamp=timestamp(t_ns),
        frame_id=WORLD_FRAME,
        id=f"bridge/{name}",
        triangles=[
            TriangleListPrimitive(
                pose=Pose(orientation=Quaternion(w=1.0)),
                points=[_point(p) for p in tris.reshape(-1, 3)],
                color=_BRIDGE,
            )
        ],
    )


def static_scene(info: RunInfo, capsules: list[Capsule], t_ns: int) -> bytes:
    """The bridge members (world frame) and the robot's capsules (their links' frames)."""
    entities = [
        bridge_entity(str(ob.get("name", f"member{i}")), ob.get("vertices", []), t_ns)
        for i, ob in enumerate(info.obstacles)
    ]
    entities += [capsule_entity(c, t_ns) for c in capsules]
    return SceneUpdate(entities=entities).SerializeToString()


def _nearest_line(stamp: Timestamp, values: Sequence[float]) -> SceneUpdate:
    a, b, rgba_ = values[0:3], values[3:6], values[6:10]
    return SceneUpdate(
        entities=[
            SceneEntity(
                timestamp=stamp,
                frame_id=WORLD_FRAME,
                id=NEAREST_ID,
                lines=[
                    LinePrimitive(
                        type=LinePrimitive.LINE_STRIP,
                        pose=Pose(orientation=Quaternion(w=1.0)),
                        thickness=4.0,
                        scale_invariant=True,
                        points=[_point(a), _point(b)],
                        color=Color(r=rgba_[0], g=rgba_[1], b=rgba_[2], a=rgba_[3]),
                    )
                ],
            )
        ]
    )


NEAREST_LINE = PatchedMessage(_nearest_line, 10, 1)  # type: ignore[arg-type]
"""The nearest-pair update, patched like /tf (the classes cost ~100 µs a message in a loop)."""


def nearest_pair_update(
    t_ns: int, robot_point: FloatArray, bridge_point: FloatArray, distance_m: float, d_s: float
) -> bytes:
    """The line between the nearest robot and bridge points (world frame), coloured by the
    recorded ``distance_m`` against ``d_s`` (`clearance_color`)."""
    c = clearance_color(distance_m, d_s)
    v = np.array([*robot_point, *bridge_point, c.r, c.g, c.b, c.a], np.float64)
    return NEAREST_LINE.encode(t_ns, v)


class NearestPair:
    """The witness points of the pair a cycle records as nearest (the smallest of its
    ``distances``), found again for that one capsule axis and member from the logged q and base
    pose: the closest points of a segment and a convex hull, a 1 + m variable QP (daqp, ~30 µs;
    the planner's exact distance code takes milliseconds in numpy). The colour uses the
    recorded distance."""

    def __init__(self, info: RunInfo, frames: RobotFrames) -> None:
        self._frames = frames
        self._shapes = {s.name: s for s in frames.model.collision_shapes}
        self._members: dict[str, _Hull] = {}
        for ob in info.obstacles:
            V = np.asarray(ob["vertices"], float).reshape(-1, 3)
            if len(V):
                self._members[str(ob.get("name", ""))] = _Hull(V)

    def measure(self, record: CycleRecord) -> tuple[FloatArray, FloatArray, float] | None:
        """(capsule surface point, member point) in the world frame and the recorded distance
        (m); None when the cycle measured nothing or names a pair not in the
        model."""
        d = record.distances
        if len(d) == 0 or len(d) != len(record.distance_points):
            return None
        i = int(np.argmin(d))
        shape = self._shapes.get(str(record.distance_points[i]).split("@")[0])
        hull = self._members.get(str(record.distance_obstacles[i]))
        if shape is None or hull is None or not np.isfinite(d[i]):
            return None
        R_j, p_j = self._frames.joint_frame(np.asarray(record.q, float), shape.joint_index)
        R_b, p_b = pose_rotation_translation(np.asarray(record.base_pose, float))
        R, p = R_b @ R_j, R_b @ p_j + p_b
        got = hull.closest(R @ shape.a + p, R @ shape.b + p)
        if got is None:
            return None
        on_axis, on_member = got
        gap = on_member - on_axis
        n = float(np.linalg.norm(gap))
        surface = on_axis + gap / n * min(shape.radius, n) if n > 0 else on_axis
        return surface, on_member, float(d[i])


class _Hull:
    """Closest points of a segment a–b and conv(V): min ½‖a + s (b − a) − Vᵀλ‖² over
    s ∈ [0, 1], λ ≥ 0, Σλ = 1, by daqp (a tiny ridge makes the Hessian definite); the parts
    that do not depend on the segment are built once."""

    def __init__(self, V: FloatArray) -> None:
        m = len(V)
        self.V = V
        self._H = np.zeros((m + 1, m + 1))
        self._H[1:, 1:] = V @ V.T + 1e-10 * np.eye(m)
        self._f = np.zeros(m + 1)
        self._A = np.concatenate([[0.0], np.ones(m)])[None, :]
        self._upper = np.ones(m + 2)
        self._lower = np.zeros(m + 2)
        self._lower[-1] = 1.0
        self._sense = np.zeros(m + 2, dtype=c_int)
        self._sense[-1] = 5  # daqp: an equality row

    def closest(self, a: FloatArray, b: FloatArray) -> tuple[FloatArray, FloatArray] | None:
        import daqp

        d = b - a
        H, f = self._H, self._f
        Vd = self.V @ d
        H[0, 0] = d @ d + 1e-10
        H[0, 1:] = -Vd
        H[1:, 0] = -Vd
        f[0] = d @ a
        f[1:] = -(self.V @ a)
        x, _f, flag, _info = daqp.solve(H, f, self._A, self._upper, self._lower, self._sense)
        if flag < 1:
            return None
        x = np.asarray(x, float)
        return a + x[0] * d, self.V.T @ x[1:]
