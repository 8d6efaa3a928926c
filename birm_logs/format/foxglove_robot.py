"""The robot and the bridge of a run as Foxglove sees them: the frame tree of the URDF (for
``/tf``), the robot's collision capsules and the bridge members (for ``/birm/scene``).

Frames: ``world`` (the bridge frame) → ``platform`` (the logged base pose) → the URDF's root link
(fixed to the platform) → every URDF link by its joint, named as in the URDF, so Foxglove's URDF
layer and /tf agree. Each /tf entry is a link's pose in its parent link: it depends on its own
joint value only, so no forward kinematics is composed per cycle; a compiled loop gives the
moving joints' entries (pinocchio's own ``liMi`` is the fallback for joints that are not one
fixed axis). tests/viz/test_foxglove_channels.py composes them and compares with pinocchio.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray
from scipy.spatial import ConvexHull, QhullError

from birm_logs.format.foxglove_messages import patch, put_patched_packed
from planner.errors import ModelError
from planner.jit import njit, njit_inline
from planner.robot.chain_frames import chain_frames
from planner.robot.model import RobotModel

FloatArray = NDArray[np.float64]
WORLD_FRAME = "world"
PLATFORM_FRAME = "platform"
_IDENTITY = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)


def _quat_xyzw(R: FloatArray) -> FloatArray:
    return np.asarray(pin.Quaternion(np.asarray(R, float)).coeffs(), float)  # x, y, z, w


@njit_inline
def joint_entries(base_pose: FloatArray, q: FloatArray, chain: FloatArray, out: FloatArray) -> None:
    """out[0] = the base pose; out[1 + k] = pose (xyz, quaternion xyzw) of joint k's frame in its
    parent's: placement_k · exp(axis_k q_k). ``chain``: `pack_chain`'s vector (per joint the
    placement's quaternion xyzw, translation, rotation matrix row-major, axis, then 1.0 per
    prismatic joint). ``out`` is a flat (1 + n) * 7 vector."""
    n = q.shape[0]
    for i in range(7):
        out[i] = base_pose[i]
    p_at, r_at, a_at, k_at = 4 * n, 7 * n, 16 * n, 19 * n
    for k in range(n):
        o = 7 * (k + 1)
        ax, ay, az = chain[a_at + 3 * k], chain[a_at + 3 * k + 1], chain[a_at + 3 * k + 2]
        px, py, pz, pw = chain[4 * k], chain[4 * k + 1], chain[4 * k + 2], chain[4 * k + 3]
        if chain[k_at + k] != 0.0:
            d = q[k]
            for i in range(3):
                r = r_at + 9 * k + 3 * i
                out[o + i] = chain[p_at + 3 * k + i] + d * (
                    chain[r] * ax + chain[r + 1] * ay + chain[r + 2] * az
                )
            out[o + 3], out[o + 4], out[o + 5], out[o + 6] = px, py, pz, pw
        else:
            s = math.sin(0.5 * q[k])
            bw = math.cos(0.5 * q[k])
            bx, by, bz = ax * s, ay * s, az * s
            for i in range(3):
                out[o + i] = chain[p_at + 3 * k + i]
            out[o + 3] = pw * bx + px * bw + py * bz - pz * by
            out[o + 4] = pw * by - px * bz + py * bw + pz * bx
            out[o + 5] = pw * bz + px * by - py * bx + pz * bw
            out[o + 6] = pw * bw - px * bx - py * by - pz * bz


@njit
def tf_and_joint_states(
    t_ns: int,
    base_pose: FloatArray,
    q: FloatArray,
    dq: FloatArray,
    chain: FloatArray,
    tf_values: FloatArray,
    js_values: FloatArray,
    tf_tpl: NDArray[np.uint8],
    tf_len: NDArray[np.int64],
    tf_ts: NDArray[np.int64],
    tf_val: NDArray[np.int64],
    js_tpl: NDArray[np.uint8],
    js_len: NDArray[np.int64],
    js_ts: NDArray[np.int64],
    js_val: NDArray[np.int64],
) -> tuple[NDArray[np.uint8], NDArray[np.uint8]]:
    """A cycle's /tf and /joint_states in one compiled call (each call from Python costs more
    than its work): `joint_entries` into ``tf_values``, q and q̇ into ``js_values``, both
    messages patched (foxglove_messages.patch)."""
    n = q.shape[0]
    joint_entries(base_pose, q, chain, tf_values)
    for i in range(n):
        js_values[i] = q[i]
        js_values[n + i] = dq[i]
    tf = patch(t_ns, tf_values, tf_tpl, tf_len, tf_ts, tf_val)
    js = patch(t_ns, js_values, js_tpl, js_len, js_ts, js_val)
    return tf, js


FOX_HEAD = 6
"""`pack_layouts`'s header: /tf and /joint_states template widths, then the stamps and values
of each message."""


def pack_chain(*parts: object) -> FloatArray:
    """A serial chain's placement quaternions (n, 4), translations (n, 3), rotations (n, 3, 3),
    axes (n, 3) and prismatic flags (n) as `joint_entries`'s one float64 vector."""
    return np.concatenate([np.ravel(np.asarray(a, np.float64)) for a in parts])


def pack_layouts(
    tf: tuple[NDArray[np.uint8], NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]],
    js: tuple[NDArray[np.uint8], NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]],
) -> tuple[NDArray[np.uint8], NDArray[np.int64]]:
    """Two `PatchedMessage.layout`s as one template array (5, /tf width + /joint_states width)
    and one int64 vector [FOX_HEAD header, tf lengths, stamps, values, js lengths, ...]."""
    tpl = np.ascontiguousarray(np.concatenate([tf[0], js[0]], axis=1))
    head = [tf[0].shape[1], js[0].shape[1], tf[2].shape[1], tf[3].shape[1]]
    head += [js[2].shape[1], js[3].shape[1]]
    parts = [np.array(head, np.int64), *(np.ravel(a) for a in (*tf[1:], *js[1:]))]
    return tpl, np.ascontiguousarray(np.concatenate(parts).astype(np.int64))


@njit_inline
def put_tf(
    buf: NDArray[np.uint8],
    at: int,
    t_ns: int,
    base_pose: FloatArray,
    q: FloatArray,
    chain: FloatArray,
    tpl: NDArray[np.uint8],
    lay: NDArray[np.int64],
) -> int:
    """The /tf message of `tf_and_joint_states` at ``buf[at]`` (room for its template width),
    from `pack_chain` and `pack_layouts`'s arrays; the index after it."""
    values = np.empty(7 * (q.shape[0] + 1))
    joint_entries(base_pose, q, chain, values)
    return put_patched_packed(buf, at, t_ns, values, tpl, 0, lay, FOX_HEAD, lay[2], lay[3])


@njit_inline
def put_joint_states(
    buf: NDArray[np.uint8],
    at: int,
    t_ns: int,
    q: FloatArray,
    dq: FloatArray,
    tpl: NDArray[np.uint8],
    lay: NDArray[np.int64],
) -> int:
    """The /joint_states message of `tf_and_joint_states` at ``buf[at]``; the index after it."""
    n = q.shape[0]
    values = np.empty(2 * n)
    for i in range(n):
        values[i] = q[i]
        values[n + i] = dq[i]
    o = FOX_HEAD + 5 + 5 * lay[2] + 5 * lay[3]
    return put_patched_packed(buf, at, t_ns, values, tpl, lay[0], lay, o, lay[4], lay[5])


@dataclass(frozen=True)
class Capsule:
    name: str
    frame: str
    a: FloatArray
    b: FloatArray
    radius: float


class RobotFrames:
    """The /tf tree of one URDF: ``edges`` (parent, child) in order; ``fixed`` the entries that
    never change (index → pose); the others, world → platform and one per moving joint in
    pinocchio's joint order, come from `entries(base_pose, q, out)`."""

    def __init__(self, urdf: str, ee_frame: str = "ee") -> None:
        self.model = RobotModel(urdf, ee_frame=ee_frame)
        m = self.model
        root = ET.fromstring(urdf)
        joints = {j.get("name"): j for j in root.iter("joint")}
        found = [j.find("child") for j in joints.values()]
        children = {str(c.get("link")) for c in found if c is not None}
        roots = [str(lk.get("name")) for lk in root.iter("link") if lk.get("name") not in children]
        self.root_link = roots[0] if roots else "base_link"
        self.joint_names = list(m.joint_names)
        self.n = m.n
        child_of = {}
        for name in self.joint_names:
            el = joints.get(name)
            child = el.find("child") if el is not None else None
            child_of[name] = str(child.get("link")) if child is not None else name
        self.joint_links = [child_of[n] for n in self.joint_names]
        edges: list[tuple[str, str]] = [
            (WORLD_FRAME, PLATFORM_FRAME),
            (PLATFORM_FRAME, self.root_link),
        ]
        fixed: dict[int, tuple[float, ...]] = {1: _IDENTITY}
        for k in range(1, self.n + 1):
            parent = int(m.model.parents[k])
            plink = self.root_link if parent == 0 else self.joint_links[parent - 1]
            edges.append((plink, self.joint_links[k - 1]))
        for el in joints.values():
            if el.get("type") != "fixed":
                continue
            par, chi = el.find("parent"), el.find("child")
            if par is None or chi is None:
                continue
            origin = el.find("origin")
            xyz = _floats(None if origin is None else origin.get("xyz"))
            rpy = _floats(None if origin is None else origin.get("rpy"))
            quat = _quat_xyzw(pin.rpy.rpyToMatrix(*rpy))
            fixed[len(edges)] = tuple(xyz) + tuple(quat)
            edges.append((str(par.get("link")), str(chi.get("link"))))
        self.edges = edges
        self.fixed = fixed
        self.chain = m.serial_chain()
        if self.chain is not None:
            c = self.chain
            self.kernel_chain = pack_chain(
                np.array([_quat_xyzw(R) for R in c.place_R]).reshape(self.n, 4),
                c.place_p,
                c.place_R,
                c.axis,
                c.prismatic,
            )

    def entries(self, base_pose: FloatArray, q: FloatArray, out: FloatArray) -> None:
        """``out`` (1 + n, 7): the platform's pose, then each moving joint's entry at ``q``."""
        if self.chain is not None:
            joint_entries(base_pose, q, self.kernel_chain, out.reshape(-1))
            return
        out[0] = base_pose
        m = self.model
        pin.forwardKinematics(m.model, m.data, np.asarray(q, float))
        for k in range(1, self.n + 1):
            li = m.data.liMi[k]
            out[k, :3] = li.translation
            out[k, 3:] = _quat_xyzw(li.rotation)

    def joint_frame(self, q: FloatArray, k: int) -> tuple[FloatArray, FloatArray]:
        """(R, p) of joint k's frame in the robot-base frame at ``q``."""
        if self.chain is not None:
            c = self.chain
            R, p = chain_frames(q, c.parent, c.place_R, c.place_p, c.axis, c.prismatic)
            return R[k], p[k]
        return self.model.joint_placements(q)[k]

    def capsules(self) -> list[Capsule]:
        """The collision shapes the planner measures, each in its link's frame."""
        return [
            Capsule(s.name, self.joint_links[s.joint_index], s.a, s.b, s.radius)
            for s in self.model.collision_shapes
        ]


def robot_frames(urdf: str, ee_frame: str) -> RobotFrames | None:
    """The frame tree of ``urdf``, or None when it has no joints or pinocchio refuses it (a
    log's channels then carry the platform alone)."""
    try:
        moving = [j for j in ET.fromstring(urdf).iter("joint") if j.get("type") != "fixed"]
    except ET.ParseError:
        return None
    if not moving:  # nothing moves (pinocchio would also print an error for a link-less file)
        return None
    try:
        frames = RobotFrames(urdf, ee_frame)
    except (ModelError, ET.ParseError):
        return None
    return frames if frames.n > 0 else None


def _floats(text: str | None) -> list[float]:
    return [float(v) for v in (text or "0 0 0").split()]


def hull_triangles(vertices: object) -> FloatArray:
    """(T, 3, 3) outward triangles of the convex hull of ``vertices`` (m); flat or degenerate
    members give their points as one fan (a member of 3 points is one triangle)."""
    V = np.asarray(vertices, dtype=float).reshape(-1, 3)
    if len(V) < 3:
        return np.zeros((0, 3, 3))
    try:
        hull = ConvexHull(V)
    except (QhullError, ValueError):
        return np.array([[V[0], V[i], V[i + 1]] for i in range(1, len(V) - 1)])
    tris = V[hull.simplices]
    centre = V.mean(axis=0)
    normals = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    flip = np.einsum("ij,ij->i", normals, tris[:, 0] - centre) < 0
    tris[flip] = tris[flip][:, ::-1]
    return tris
