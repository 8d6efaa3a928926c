"""The BIRM's rigid-body model: forward kinematics, the end-effector position
Jacobian J_t (m = 3, n = 5), the mass matrix M(q), kinetic energy (7a) and
inverse dynamics, all by pinocchio from the URDF that holds Tables I and II.

Frames: everything here is in the robot-base frame {0}; the simulator moves
the base in the world (bridge) frame when the platform drifts.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import cache, lru_cache
from importlib import resources

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from planner.errors import ModelError

FloatArray = NDArray[np.float64]

DEFAULT_EE_FRAME = "ee"
MAX_URDF_BYTES = 4 << 20
"""Largest URDF accepted (the built-in is 6 kB)."""
GRAVITY_M_S2 = 9.81


@cache
def default_urdf_text() -> str:
    """The embedded BIRM URDF (Tables I–II plus the documented assumptions)."""
    return resources.files("planner.robot").joinpath("urdf/birm.urdf").read_text(encoding="utf-8")


def check_urdf_text(text: str) -> None:
    """Refuse a URDF that is too large or declares a DTD: entity declarations are how an XML
    file expands without bound, and a URDF needs none."""
    if len(text) > MAX_URDF_BYTES:
        raise ModelError(f"URDF is larger than the limit of {MAX_URDF_BYTES} bytes")
    if "<!DOCTYPE" in text or "<!ENTITY" in text:
        raise ModelError("URDF declares a DTD (<!DOCTYPE/<!ENTITY), which a URDF must not")
    try:
        ET.fromstring(text)
    except ET.ParseError as exc:
        raise ModelError(f"cannot parse URDF: not well-formed XML: {exc}") from None


@lru_cache(maxsize=32)
def urdf_joints(text: str) -> tuple[tuple[str, str], ...]:
    """(name, type) of each moving joint of a URDF, in pinocchio's order, which is the order of
    q in every record and column (readers size their per-joint columns by it). Cached: every
    reader of a log asks for its URDF's joints."""
    check_urdf_text(text)
    try:
        model = pin.buildModelFromXML(text)
    except Exception as exc:  # pinocchio raises bare RuntimeError/ValueError
        raise ModelError(f"cannot parse URDF: {exc}") from exc
    if model.nq != model.nv:
        raise ModelError("only revolute/prismatic joints are supported (nq != nv)")
    types = {j.get("name"): j.get("type", "") for j in ET.fromstring(text).iter("joint")}
    names = [str(name) for name in list(model.names)[1:]]
    return tuple((name, str(types.get(name, ""))) for name in names)


@dataclass(frozen=True)
class JointLimits:
    """Per-joint limits. Units: rad, rad/s, rad/s² (m, m/s, m/s² for prismatic joint 3)."""

    q_min: FloatArray
    q_max: FloatArray
    dq_max: FloatArray
    ddq_max: FloatArray

    def as_dict(self) -> dict[str, list[float]]:
        return {
            "q_min": self.q_min.tolist(),
            "q_max": self.q_max.tolist(),
            "dq_max": self.dq_max.tolist(),
            "ddq_max": self.ddq_max.tolist(),
        }

    @classmethod
    def from_dict(cls, d: dict[str, list[float]]) -> JointLimits:
        return cls(
            *(np.asarray(d[k], dtype=float) for k in ("q_min", "q_max", "dq_max", "ddq_max"))
        )


@dataclass(frozen=True)
class CollisionShape:
    """A robot collision primitive from the URDF, in its link's joint frame.

    A capsule is the segment a→b with `radius`; a sphere has a == b.
    """

    name: str
    joint_index: int
    """Index (0-based, 0..n-1) of the joint whose frame carries this shape."""
    a: FloatArray
    b: FloatArray
    radius: float


@dataclass(frozen=True)
class SerialChain:
    """The model's joints as a serial chain of 1-DoF revolute/prismatic joints, for the compiled
    per-cycle code (planner/safety/collision_kernel.py): joint frame k = frame of `parent[k]` (−1:
    the
    base) · `place_R[k], place_p[k]` · (a rotation by q_k about `axis[k]`, or a translation
    q_k · `axis[k]` when `prismatic[k]`), axis unit, in joint k's frame."""

    parent: NDArray[np.int64]
    place_R: FloatArray
    place_p: FloatArray
    axis: FloatArray
    prismatic: NDArray[np.bool_]
    support: NDArray[np.bool_]
    """support[j, k]: joint k moves joint j's frame (k is j or one of its ancestors)."""

    @property
    def arrays(self) -> tuple[FloatArray | NDArray[np.int64] | NDArray[np.bool_], ...]:
        """(parent, place_R, place_p, axis, prismatic, support), for the compiled code."""
        return (self.parent, self.place_R, self.place_p, self.axis, self.prismatic, self.support)


@dataclass
class Kinematics:
    """The model evaluated at one configuration (robot-base frame)."""

    q: FloatArray
    x: FloatArray
    """End-effector position (m)."""
    J: FloatArray
    """End-effector position Jacobian ∂x/∂q, (3, n)."""
    M: FloatArray
    """Joint-space mass matrix (symmetric positive definite), (n, n)."""


def _rpy_matrix(rpy: tuple[float, float, float]) -> FloatArray:
    r, p, y = rpy
    return np.asarray(pin.rpy.rpyToMatrix(r, p, y))


def _floats(text: str | None, default: str) -> tuple[float, ...]:
    return tuple(float(v) for v in (text or default).split())


class RobotModel:
    """pinocchio model + data for one URDF; not thread-safe (one per planner)."""

    def __init__(self, urdf_text: str | None = None, ee_frame: str = DEFAULT_EE_FRAME) -> None:
        self.urdf_text = default_urdf_text() if urdf_text is None else urdf_text
        check_urdf_text(self.urdf_text)
        try:
            self.model = pin.buildModelFromXML(self.urdf_text)
        except Exception as exc:  # pinocchio raises bare RuntimeError/ValueError
            raise ModelError(f"cannot parse URDF: {exc}") from exc
        if self.model.nq != self.model.nv:
            raise ModelError("only revolute/prismatic joints are supported (nq != nv)")
        if not self.model.existFrame(ee_frame):
            raise ModelError(f"URDF has no frame '{ee_frame}' for the end effector")
        self.data = self.model.createData()
        self.ee_frame = ee_frame
        self.ee_frame_id = self.model.getFrameId(ee_frame)
        self.n = int(self.model.nv)
        self.joint_names = [str(name) for name in list(self.model.names)[1:]]
        self.joint_types = self._joint_types()
        self.model.gravity.linear = np.array([0.0, 0.0, -GRAVITY_M_S2])
        self.collision_shapes = self._collision_shapes()
        self._LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

    # ------------------------------------------------------------------ URDF facts
    def _joint_types(self) -> list[str]:
        root = ET.fromstring(self.urdf_text)
        types = {j.get("name"): j.get("type", "") for j in root.iter("joint")}
        return [types.get(name, "") for name in self.joint_names]

    def urdf_limits(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(q_min, q_max, dq_max) as the URDF states them."""
        return (
            np.array(self.model.lowerPositionLimit, dtype=float),
            np.array(self.model.upperPositionLimit, dtype=float),
            np.array(self.model.velocityLimit, dtype=float),
        )

    def limits(self, ddq_max: FloatArray | list[float]) -> JointLimits:
        q_min, q_max, dq_max = self.urdf_limits()
        ddq = np.asarray(ddq_max, dtype=float)
        if ddq.shape != (self.n,) or not np.all(ddq > 0):
            raise ModelError(f"ddq_max must be {self.n} positive values, got {ddq_max!r}")
        return JointLimits(q_min, q_max, dq_max, ddq)

    def _collision_shapes(self) -> list[CollisionShape]:
        root = ET.fromstring(self.urdf_text)
        link_to_joint: dict[str, int] = {}
        for joint in root.iter("joint"):
            child = joint.find("child")
            name = joint.get("name")
            if child is not None and name in self.joint_names:
                link_to_joint[str(child.get("link"))] = self.joint_names.index(name)
        shapes: list[CollisionShape] = []
        for link in root.iter("link"):
            lname = str(link.get("name"))
            for k, col in enumerate(link.findall("collision")):
                if lname not in link_to_joint:
                    continue  # fixed to the base or the ee: not moved by a joint we index
                origin = col.find("origin")
                xyz = np.array(_floats(None if origin is None else origin.get("xyz"), "0 0 0"))
                rpy = _floats(None if origin is None else origin.get("rpy"), "0 0 0")
                rot = _rpy_matrix((rpy[0], rpy[1], rpy[2]))
                geom = col.find("geometry")
                cyl = None if geom is None else geom.find("cylinder")
                sph = None if geom is None else geom.find("sphere")
                name = col.get("name") or f"{lname}_{k}"
                if cyl is not None:
                    half = 0.5 * float(cyl.get("length", "0"))
                    axis = rot[:, 2]
                    shapes.append(
                        CollisionShape(
                            name,
                            link_to_joint[lname],
                            xyz - half * axis,
                            xyz + half * axis,
                            float(cyl.get("radius", "0")),
                        )
                    )
                elif sph is not None:
                    shapes.append(
                        CollisionShape(
                            name,
                            link_to_joint[lname],
                            xyz,
                            xyz.copy(),
                            float(sph.get("radius", "0")),
                        )
                    )
                else:
                    raise ModelError(
                        f"collision '{name}' of link '{lname}': only cylinder and sphere"
                        " are supported"
                    )
        return shapes

    def serial_chain(self) -> SerialChain | None:
        """The chain for the compiled code, or None when a joint is neither a pure rotation nor
        a pure translation about one fixed axis (then the numpy/pinocchio path is used)."""
        model, data = self.model, self.model.createData()
        n = self.n
        q0 = pin.neutral(model)
        pin.computeJointJacobians(model, data, q0)
        parent = np.empty(n, dtype=np.int64)
        place_R = np.empty((n, 3, 3))
        place_p = np.empty((n, 3))
        axis = np.empty((n, 3))
        prismatic = np.zeros(n, dtype=bool)
        for k in range(1, n + 1):
            if model.joints[k].nv != 1 or model.joints[k].idx_v != k - 1:
                return None
            motion = pin.getJointJacobian(model, data, k, pin.ReferenceFrame.LOCAL)[:, k - 1]
            lin, ang = motion[:3], motion[3:]
            if np.linalg.norm(ang) < 1e-12 and abs(np.linalg.norm(lin) - 1.0) < 1e-12:
                prismatic[k - 1] = True
                axis[k - 1] = lin
            elif np.linalg.norm(lin) < 1e-12 and abs(np.linalg.norm(ang) - 1.0) < 1e-12:
                axis[k - 1] = ang
            else:
                return None
            parent[k - 1] = int(model.parents[k]) - 1
            place_R[k - 1] = model.jointPlacements[k].rotation
            place_p[k - 1] = model.jointPlacements[k].translation
        support = np.zeros((n, n), dtype=bool)
        for j in range(n):
            k = j
            while k >= 0:
                support[j, k] = True
                k = int(parent[k])
        return SerialChain(parent, place_R, place_p, axis, prismatic, support)

    # ------------------------------------------------------------------ evaluation
    def _check_q(self, q: FloatArray) -> FloatArray:
        q = np.asarray(q, dtype=float)
        if q.shape != (self.n,):
            raise ModelError(f"q must have shape ({self.n},), got {q.shape}")
        return q

    def kinematics(self, q: FloatArray) -> Kinematics:
        """FK, J_t and M(q) in one pass (what a control cycle needs)."""
        q = self._check_q(q)
        model, data = self.model, self.data
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacement(model, data, self.ee_frame_id)
        J6 = pin.getFrameJacobian(model, data, self.ee_frame_id, self._LWA)
        M = pin.crba(model, data, q).copy()  # pinocchio ≥ 3 returns the full symmetric matrix
        return Kinematics(q, data.oMf[self.ee_frame_id].translation.copy(), J6[:3].copy(), M)

    def fk(self, q: FloatArray) -> FloatArray:
        q = self._check_q(q)
        pin.framesForwardKinematics(self.model, self.data, q)
        return np.array(self.data.oMf[self.ee_frame_id].translation)

    def jacobian(self, q: FloatArray) -> FloatArray:
        return self.kinematics(q).J

    def mass_matrix(self, q: FloatArray) -> FloatArray:
        return self.kinematics(q).M

    def kinetic_energy(self, q: FloatArray, dq: FloatArray) -> float:
        """K = ½ q̇ᵀ M(q) q̇ (J), eq. (7a)."""
        M = self.mass_matrix(q)
        dq = np.asarray(dq, dtype=float)
        return float(0.5 * dq @ M @ dq)

    def inverse_dynamics(self, q: FloatArray, dq: FloatArray, ddq: FloatArray) -> FloatArray:
        """Joint torques/forces τ (N·m, N for joint 3) by RNEA, gravity along −z of the base."""
        q = self._check_q(q)
        return np.array(
            pin.rnea(self.model, self.data, q, np.asarray(dq, float), np.asarray(ddq, float))
        )

    def joint_placements(self, q: FloatArray) -> list[tuple[FloatArray, FloatArray]]:
        """(R, p) of each joint frame in the base frame (after `kinematics` or fk)."""
        pin.forwardKinematics(self.model, self.data, self._check_q(q))
        return [
            (np.array(self.data.oMi[i].rotation), np.array(self.data.oMi[i].translation))
            for i in range(1, self.n + 1)
        ]

    def point_jacobian_current(self, joint_index: int, point: FloatArray) -> FloatArray:
        """∂p/∂q (3, n) of a base-frame point rigidly attached to joint `joint_index`'s
        frame, using the joint Jacobians of the last `kinematics(q)` call."""
        Jj = pin.getJointJacobian(self.model, self.data, joint_index + 1, self._LWA)
        o = self.data.oMi[joint_index + 1].translation
        r = np.asarray(point, dtype=float) - o
        Jv, Jw = Jj[:3], Jj[3:]
        # v_p = v_o + ω × r  ⇒  J_p = J_v − [r]× J_ω
        return np.asarray(Jv + np.cross(Jw.T, r).T)

    def current_joint_placement(self, joint_index: int) -> tuple[FloatArray, FloatArray]:
        oMi = self.data.oMi[joint_index + 1]
        return np.asarray(oMi.rotation), np.asarray(oMi.translation)
