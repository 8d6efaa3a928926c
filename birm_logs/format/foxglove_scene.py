"""``/birm/scene`` (foxglove.SceneUpdate): the bridge and the robot's capsules once, and the
nearest robot↔bridge pair as a line coloured by its clearance against d_s.

The capsules are entities in their links' frames with ``frame_locked``, so they follow /tf and
are sent once. The nearest pair is the one the cycle records; its witness points are measured
again (exact capsule–polytope distance, ~50 µs), so a run sends it at a decimated rate
(`FoxgloveRun`).
"""

from __future__ import annotations

import numpy as np
from foxglove_schemas_protobuf.CylinderPrimitive_pb2 import CylinderPrimitive
from foxglove_schemas_protobuf.LinePrimitive_pb2 import LinePrimitive
from foxglove_schemas_protobuf.Point3_pb2 import Point3
from foxglove_schemas_protobuf.Pose_pb2 import Pose
from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from foxglove_schemas_protobuf.SpherePrimitive_pb2 import SpherePrimitive
from foxglove_schemas_protobuf.TextPrimitive_pb2 import TextPrimitive
from foxglove_schemas_protobuf.TriangleListPrimitive_pb2 import TriangleListPrimitive
from foxglove_schemas_protobuf.Vector3_pb2 import Vector3

from birm_logs.format.foxglove_messages import clearance_color, rgba, timestamp
from birm_logs.format.foxglove_robot import (
    WORLD_FRAME,
    Capsule,
    FloatArray,
    RobotFrames,
    hull_triangles,
)
from planner.geometry.polytope import ConvexPolytope
from planner.geometry.polytope_distance import capsule_polytope_distance
from planner.planners.cycle_record import CycleRecord, RunInfo
from planner.robot.frames import pose_rotation_translation

NEAREST_ID = "nearest_pair"
_BRIDGE = rgba(0.55, 0.58, 0.62, 0.6)
_ROBOT = rgba(0.95, 0.55, 0.1, 0.45)


def _point(p: FloatArray) -> Point3:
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


def nearest_pair_update(
    t_ns: int,
    robot_point: FloatArray,
    bridge_point: FloatArray,
    distance_m: float,
    d_s: float,
    label: str,
) -> bytes:
    """The line between the nearest robot and bridge points (world frame), coloured by
    ``distance_m`` against ``d_s``, with its clearance as text."""
    colour = clearance_color(distance_m, d_s)
    mid = 0.5 * (np.asarray(robot_point) + np.asarray(bridge_point))
    ent = SceneEntity(
        timestamp=timestamp(t_ns),
        frame_id=WORLD_FRAME,
        id=NEAREST_ID,
        lines=[
            LinePrimitive(
                type=LinePrimitive.LINE_STRIP,
                pose=Pose(orientation=Quaternion(w=1.0)),
                thickness=4.0,
                scale_invariant=True,
                points=[_point(robot_point), _point(bridge_point)],
                color=colour,
            )
        ],
        texts=[
            TextPrimitive(
                pose=Pose(
                    position=Vector3(x=mid[0], y=mid[1], z=mid[2]), orientation=Quaternion(w=1)
                ),
                billboard=True,
                font_size=14.0,
                scale_invariant=True,
                color=colour,
                text=f"{label} {distance_m * 1000:.0f} mm",
            )
        ],
    )
    return SceneUpdate(entities=[ent]).SerializeToString()


class NearestPair:
    """The witness points of the pair a cycle records as nearest (the smallest of its
    ``distances``), measured again for that one capsule and member (exact capsule–polytope
    distance of planner.geometry) from the logged q and base pose, in the world frame."""

    def __init__(self, info: RunInfo, frames: RobotFrames) -> None:
        self._model = frames.model
        self._shapes = {s.name: s for s in self._model.collision_shapes}
        self._members = {
            str(ob.get("name", "")): ConvexPolytope(
                str(ob.get("name", "")), np.asarray(ob["vertices"], float)
            )
            for ob in info.obstacles
            if ob.get("vertices")
        }

    def measure(self, record: CycleRecord) -> tuple[FloatArray, FloatArray, float, str] | None:
        """(capsule surface point, member point) in the world frame, the distance (m) and the
        pair's name; None when the cycle measured nothing or names a pair not in the model."""
        d = np.asarray(record.distances, float)
        if d.size == 0 or d.size != len(record.distance_points) or not np.isfinite(d).any():
            return None
        i = int(np.nanargmin(np.where(np.isfinite(d), d, np.inf)))
        shape = self._shapes.get(str(record.distance_points[i]).split("@")[0])
        member = self._members.get(str(record.distance_obstacles[i]))
        if shape is None or member is None:
            return None
        R_j, p_j = self._model.joint_placements(np.asarray(record.q, float))[shape.joint_index]
        R_b, p_b = pose_rotation_translation(np.asarray(record.base_pose, float))
        a = R_b @ (R_j @ shape.a + p_j) + p_b
        b = R_b @ (R_j @ shape.b + p_j) + p_b
        r = capsule_polytope_distance(a, b, shape.radius, member)
        return r.witness_point, r.polytope_point, r.distance, f"{shape.name}–{member.name}"
