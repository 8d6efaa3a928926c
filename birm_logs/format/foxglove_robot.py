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

from birm_logs.format.foxglove_messages import patch, put_patched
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


@njit
def joint_entries(
    base_pose: FloatArray,
    q: FloatArray,
    place_q: FloatArray,
    place_p: FloatArray,
    place_R: FloatArray,
    axis: FloatArray,
    prismatic: NDArray[np.bool_],
    out: FloatArray,
) -> None:
    """out[0] = the base pose; out[1 + k] = pose (xyz, quaternion xyzw) of joint k's frame in its
    parent's: placement_k · exp(axis_k q_k)."""
    for i in range(7):
        out[0, i] = base_pose[i]
    for k in range(q.shape[0]):
        o = out[k + 1]
        ax, ay, az = axis[k, 0], axis[k, 1], axis[k, 2]
        px, py, pz, pw = place_q[k, 0], place_q[k, 1], place_q[k, 2], place_q[k, 3]
        if prismatic[k]:
            d = q[k]
            for i in range(3):
                o[i] = place_p[k, i] + d * (
                    place_R[k, i, 0] * ax + place_R[k, i, 1] * ay + place_R[k, i, 2] * az
                )
            o[3], o[4], o[5], o[6] = px, py, pz, pw
        else:
            s = math.sin(0.5 * q[k])
            bw = math.cos(0.5 * q[k])
            bx, by, bz = ax * s, ay * s, az * s
            o[0], o[1], o[2] = place_p[k, 0], place_p[k, 1], place_p[k, 2]
            o[3] = pw * bx + px * bw + py * bz - pz * by
            o[4] = pw * by - px * bz + py * bw + pz * bx
            o[5] = pw * bz + px * by - py * bx + pz * bw
            o[6] = pw * bw - px * bx - py * by - pz * bz


@njit
def tf_and_joint_states(
    t_ns: int,
    base_pose: FloatArray,
    q: FloatArray,
    dq: FloatArray,
    place_q: FloatArray,
    place_p: FloatArray,
    place_R: FloatArray,
    axis: FloatArray,
    prismatic: NDArray[np.bool_],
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
    than its work): `joint_entries` into ``tf_values`` (viewed (1 + n, 7)), q and q̇ into
    ``js_values``, both messages patched (foxglove_messages.patch)."""
    n = q.shape[0]
    joint_entries(
        base_pose, q, place_q, place_p, place_R, axis, prismatic, tf_values.reshape(n + 1, 7)
    )
    for i in range(n):
        js_values[i] = q[i]
        js_values[n + i] = dq[i]
    tf = patch(t_ns, tf_values, tf_tpl, tf_len, tf_ts, tf_val)
    js = patch(t_ns, js_values, js_tpl, js_len, js_ts, js_val)
    return tf, js


FOX_HEAD = 6
"""`pack_layouts`'s header: /tf and /joint_states template widths, then the stamps and values
of each message."""


def pack_chain(kernel_args: tuple[FloatArray, ...]) -> FloatArray:
    """`RobotFrames.kernel_args` as one float64 vector (place_q, place_p, place_R, axis,
    prismatic), for `put_tf` (one compiled argument instead of five)."""
    return np.concatenate([np.ravel(np.asarray(a, np.float64)) for a in kernel_args])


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
    n = q.shape[0]
    tf_width, n_stamps, n_values = lay[0], lay[2], lay[3]
    o = FOX_HEAD
    lens = lay[o : o + 5]
    o += 5
    ts_at = lay[o : o + 5 * n_stamps].reshape(5, n_stamps)
    o += 5 * n_stamps
    val_at = lay[o : o + 5 * n_values].reshape(5, n_values)
    values = np.empty(7 * (n + 1))
    c = 0
    place_q = chain[c : c + 4 * n].reshape(n, 4)
    c += 4 * n
    place_p = chain[c : c + 3 * n].reshape(n, 3)
    c += 3 * n
    place_R = chain[c : c + 9 * n].reshape(n, 3, 3)
    c += 9 * n
    axis = chain[c : c + 3 * n].reshape(n, 3)
    c += 3 * n
    prismatic = chain[c : c + n] != 0.0
    joint_entries(
        base_pose, q, place_q, place_p, place_R, axis, prismatic, values.reshape(n + 1, 7)
    )
    return put_patched(buf, at, t_ns, values, tpl[:, :tf_width], lens, ts_at, val_at)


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
    tf_width, js_width = lay[0], lay[1]
    o = FOX_HEAD + 5 + 5 * lay[2] + 5 * lay[3]
    n_stamps, n_values = lay[4], lay[5]
    lens = lay[o : o + 5]
    o += 5
    ts_at = lay[o : o + 5 * n_stamps].reshape(5, n_stamps)
    o += 5 * n_stamps
    val_at = lay[o : o + 5 * n_values].reshape(5, n_values)
    values = np.empty(2 * n)
    for i in range(n):
        values[i] = q[i]
        values[n + i] = dq[i]
    return put_patched(
        buf, at, t_ns, values, tpl[:, tf_width : tf_width + js_width], lens, ts_at, val_at
    )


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
            self.kernel_args = (
                np.array([_quat_xyzw(R) for R in c.place_R]).reshape(self.n, 4),
                np.ascontiguousarray(c.place_p),
                np.ascontiguousarray(c.place_R),
                np.ascontiguousarray(c.axis),
                np.ascontiguousarray(c.prismatic),
            )

    def entries(self, base_pose: FloatArray, q: FloatArray, out: FloatArray) -> None:
        """``out`` (1 + n, 7): the platform's pose, then each moving joint's entry at ``q``."""
        if self.chain is not None:
            joint_entries(base_pose, q, *self.kernel_args, out)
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
