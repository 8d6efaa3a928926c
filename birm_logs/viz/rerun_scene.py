"""The 3-D part of a birm recording in Rerun: entity paths along the URDF's kinematic tree, the
static bridge meshes and robot capsules, and the per-cycle joint frames relative to their parents.
Nothing here knows how many joints a robot has; it reads the logged URDF (`RobotModel`)."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import rerun as rr
from numpy.typing import NDArray
from scipy.spatial import ConvexHull, QhullError

from birm_logs.analysis.logged_model import LoggedModel
from planner.robot.model import RobotModel

FloatArray = NDArray[np.float64]

ROBOT_ROOT = "/world/robot"


def link_paths(robot: RobotModel) -> list[str]:
    """Entity path of each joint frame, nested along the kinematic tree (parent joints)."""
    model = robot.model
    children = _child_links(robot)
    paths: list[str] = []
    for j in range(1, robot.n + 1):
        parent = int(model.parents[j])
        base = ROBOT_ROOT if parent == 0 else paths[parent - 1]
        paths.append(f"{base}/{rr.escape_entity_path_part(children[j - 1])}")
    return paths


def _child_links(robot: RobotModel) -> list[str]:
    """The URDF child link of each joint (the joint's own name when the URDF does not say)."""
    root = ET.fromstring(robot.urdf_text)
    child_of: dict[str, str] = {}
    for joint in root.iter("joint"):
        child = joint.find("child")
        if child is not None and child.get("link"):
            child_of[str(joint.get("name"))] = str(child.get("link"))
    return [child_of.get(name, name) for name in robot.joint_names]


def capsule_pose(a: FloatArray, b: FloatArray) -> tuple[float, FloatArray, FloatArray]:
    """(length, translation, quaternion xyzw) placing a +z capsule on the segment a→b."""
    d = b - a
    length = float(np.linalg.norm(d))
    if length < 1e-12:
        return 0.0, a, np.array([0.0, 0.0, 0.0, 1.0])
    u = d / length
    z = np.array([0.0, 0.0, 1.0])
    c = float(z @ u)
    if c < -1.0 + 1e-12:
        return length, a, np.array([1.0, 0.0, 0.0, 0.0])
    axis = np.cross(z, u)
    q = np.array([*axis, 1.0 + c])
    return length, a, q / np.linalg.norm(q)


def log_scene(rec: rr.RecordingStream, lm: LoggedModel) -> None:
    """Bridge polytopes (convex hulls of the logged vertices) and the robot's collision
    capsules in their joint frames (once, static)."""
    for o in lm.info.obstacles:
        V = np.asarray(o["vertices"], dtype=float)
        try:
            hull = ConvexHull(V)
            tri = hull.simplices.astype(np.uint32)
        except (QhullError, ValueError):
            continue  # a degenerate member (flat, too few vertices) has no hull to draw
        rec.log(
            f"/world/bridge/{rr.escape_entity_path_part(str(o['name']))}",
            rr.Mesh3D(vertex_positions=V, triangle_indices=tri, albedo_factor=(150, 150, 160, 140)),
            static=True,
        )
    paths = link_paths(lm.robot)
    for s in lm.robot.collision_shapes:
        length, t, quat = capsule_pose(np.asarray(s.a), np.asarray(s.b))
        rec.log(
            f"{paths[s.joint_index]}/collision/{rr.escape_entity_path_part(s.name)}",
            rr.Capsules3D(
                lengths=[length],
                radii=[s.radius],
                translations=[t],
                quaternions=[rr.Quaternion(xyzw=quat)],
                colors=[(230, 159, 0, 200)],
            ),
            static=True,
        )


def relative_transforms(robot: RobotModel, H: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Joint frames relative to their parents: (N, n, 3) translations, (N, n, 3, 3) rotations,
    from the base-frame placements H (N, n, 4, 4)."""
    parents = [int(p) for p in robot.model.parents[1 : robot.n + 1]]
    rel = np.empty_like(H)
    for j, parent in enumerate(parents):
        if parent == 0:
            rel[:, j] = H[:, j]
        else:
            P = H[:, parent - 1]
            Rt = np.swapaxes(P[:, :3, :3], 1, 2)
            rel[:, j, :3, :3] = Rt @ H[:, j, :3, :3]
            rel[:, j, :3, 3] = np.einsum("nij,nj->ni", Rt, H[:, j, :3, 3] - P[:, :3, 3])
            rel[:, j, 3] = H[:, j, 3]
    return rel[:, :, :3, 3], rel[:, :, :3, :3]


def path_strip(points: list[FloatArray], max_points: int = 20000) -> FloatArray:
    """The finite points of ``points`` stacked, decimated to at most about ``max_points``."""
    P = np.vstack(points) if points else np.zeros((0, 3))
    P = P[np.isfinite(P).all(axis=1)]
    step = max(1, P.shape[0] // max_points)
    return P[::step]
